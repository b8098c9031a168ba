format: lsmetro-instrument
version: 1
type: structured_light_scanner
model: Creaform MAXscan (handheld laser scanner, one accumulated station)
source: >-
  Chen et al. section 2.1: crosshair laser, two cameras, resolution 0.1 mm, accuracy up to
  0.05 mm. A scanning station is modelled as one view of 0.7 x 0.5 m (assumption: the area
  swept at one station); the scanner's own drift within a station is not modelled. Read as
  2 sigma.
coverage_k: 2
fov_m: [0.70, 0.50]
depth_range_m: 0.30
standoff_m: 0.50
xy_spacing_m: 1.0e-4
grid_spacing_m: 1.5e-3      # simulated default (~155k rays per station)
accuracy:
  vde_m: 5.0e-5
outlier_fraction: 0.002
max_incidence_deg: 80.0
exposure_s: 1.0
