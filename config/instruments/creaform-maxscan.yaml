format: lsmetro-instrument
version: 1
type: structured_light_scanner
model: Creaform MAXscan (handheld laser scanner, one accumulated station)
source: >-
  Chen et al. section 2.1: crosshair laser, two cameras, resolution 0.1 mm, accuracy up to
  0.05 mm. A scanning station is modelled as one view of 0.7 x 0.5 m (assumption: the area
  swept at one station), read as 2 sigma. The scanner's own registration of its frames
  (self-positioning, below) is not part of the view: reproduce/chen.py places the points of a
  view with it (sim/selfpos.py).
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
self_positioning:
  # The MAXscan positions itself on the retro-reflective targets (RRTs) pasted on the object
  # (Chen section 2.2, Fig. 4b); sim/selfpos.py chains its frames on them.  Assumptions (the
  # paper and this file have no positioning-specific figures): one RRT in one frame is
  # observed with the scanner's 0.05 mm accuracy read as 2 sigma, isotropic; a frame sees
  # the RRTs within 0.15 m of its footprint centre (the cameras' field at the stand-off);
  # the footprint advances 10 mm between frames; at least 4 known RRTs in view.
  target_sigma_m: 2.5e-5
  view_radius_m: 0.15
  frame_step_m: 0.01
  min_targets: 4
