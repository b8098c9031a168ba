format: lsmetro-instrument
version: 1
type: structured_light_scanner
model: LMI Gocator 3210 (binocular structured light)
source: >-
  iGPS paper (Han et al., Sensors 2024, 24, 6114) section 2.2/4.1 names the Gocator 3210; its
  figures are from the LMI data sheet (not in the paper; assumption): clearance 164 mm,
  measurement range 110 mm, field of view 71 x 98 mm (near) to 100 x 154 mm (far),
  XY resolution 0.060-0.090 mm, VDI/VDE accuracy 0.035 mm. Read as the MPE (2 sigma) of the
  VDI/VDE 2634-2 quantities of the scanner alone: the probing-form dispersion (per-point
  noise along the ray, 17.5 um) and the sphere-spacing error SD at 0.3 x the measuring-volume
  diagonal (56.4 mm), made by a random strain of each exposure (the intrinsic calibration
  residual), 1 sigma = 0.035 mm / (2 x 56.4 mm) = 3.1e-4; test_sim_scanner.py measures SD
  with sim.scanner.vdi2634_test (33 um at 2 sigma over 1000 placements).
coverage_k: 2
fov_m: [0.126, 0.0855]      # at the middle of the depth range
depth_range_m: 0.110
standoff_m: 0.219           # clearance + half the measurement range
xy_spacing_m: 7.5e-5
grid_spacing_m: 2.5e-4      # simulated default (~170k rays per view)
accuracy:
  vde_m: 3.5e-5
  per_scan_strain: 3.1e-4   # 1 sigma of u^T E u: vde_m / (coverage_k x 0.0564 m)
outlier_fraction: 0.005
max_incidence_deg: 75.0
exposure_s: 0.2
