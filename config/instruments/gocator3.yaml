format: lsmetro-instrument
version: 1
type: structured_light_scanner
model: LMI Gocator 3 series (binocular structured light, 5 Mpixel)
source: >-
  RLSHS paper section 5.1: X-Y spatial resolution 0.025 mm, depth range 87 mm, field of view
  27 mm x 45 mm, verified VDE accuracy 0.025 mm. The standoff (projection centre to the middle
  of the depth range) is not in the paper: 150 mm is an assumption. The VDE accuracy is read
  as the MPE (2 sigma) of the VDI/VDE 2634-2 quantities of the scanner alone (assumption: the
  paper names no part of the standard): the probing-form dispersion (per-point noise along
  the ray, 12.5 um) and the sphere-spacing error SD at the standard's length (0.3 x the
  measuring-volume diagonal, 30.5 mm here). SD comes from a random strain of each exposure
  (the intrinsic calibration residual; a sphere-level error the per-point noise cannot
  make), 1 sigma = 0.025 mm / (2 x 30.5 mm) = 4.1e-4; test_sim_scanner.py measures SD with
  sim.scanner.vdi2634_test (24 um at 2 sigma over 1000 placements).
coverage_k: 2
fov_m: [0.045, 0.027]       # x (long side), y at the middle of the depth range
depth_range_m: 0.087
standoff_m: 0.150
xy_spacing_m: 2.5e-5        # native (1e6+ points per view)
grid_spacing_m: 1.0e-4      # simulated default: 4x coarser than native (~120k rays per view)
accuracy:
  vde_m: 2.5e-5
  per_scan_strain: 4.1e-4   # 1 sigma of u^T E u: vde_m / (coverage_k x 0.0305 m)
outlier_fraction: 0.005     # sparse spatial discrete points (RLSHS Fig. 3)
max_incidence_deg: 75.0
exposure_s: 0.2
