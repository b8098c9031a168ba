# feature_node: sphere and hole centres from the global clouds (nodes/feature_node.py).
/**:
  ros__parameters:
    use_sim_time: true
    cloud_topic: /global/points
    pose_topic: /global/scanner_pose
    sphere_radius_m: 0.00635     # m, nominal sphere radius (0.5 in ball); 0 = no spheres
    detect_holes: true           # hole centre in a plane patch when no sphere is found
    hole_radius_max_m: 0.0135    # m, larger holes are refused (RLSHS KLFs: 1-25 mm wide)
    scanner_sigma_m: 0.0         # m, per-point noise for the fits (0: a posteriori)
    gate_m: 0.002                # m, association distance between looks at one feature
    calibration_file: ''         # with field_file: keep the shared covariance part apart
    field_file: ''
    station: ''                  # field station of the pose stream (default: the first)
    world_frame: world
    marker_scale: 50.0           # ellipsoid magnification in /features/markers
