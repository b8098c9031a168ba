# globalizer: every scanner cloud into the world frame (docs/globalizer.md).
/**:
  ros__parameters:
    use_sim_time: true
    calibration_file: ''              # required: T_ics_scanner (lsmetro calibrate)
    field_file: ''                    # required: T_world_<station> (lsmetro field build)
    cloud_topic: /scanner/points
    pose_topic: /tracker/ics_pose     # /igps/sensor_pose for the iGPS
    output_topic: /global/points
    pose_output_topic: /global/scanner_pose
    info_topic: /scanner/info
    scanner_frame: scanner
    world_frame: world
    output_precision: float64         # or float32
    uncertainty: none                 # none | sigma | covariance (per-point fields)
    scanner_sigma_m: 0.0              # m, isotropic scanner noise in the uncertainty fields
    max_pose_gap_s: 3.0               # s, bracketing poses at most this far apart
    exposure_s: 0.0                   # s, when /scanner/info does not give it
    stability_translation_m: 0.0002   # m, pose motion allowed around the exposure
    stability_rotation_rad: 0.002     # rad
    stability_chi2: 22.46             # Mahalanobis limit of that motion (0 = off)
    max_wait_s: 2.0                   # s (wall), wait for the pose after the exposure
    max_pending: 16                   # clouds waiting at most
    pose_history_s: 10.0              # s
    publish_scanner_pose: true
    diagnostics_period_s: 1.0         # s
    reload_check_period_s: 1.0        # s, file replacement check (0 = never)
    depth: 10                         # reliable keep-last depth of the cloud topics
    compute_threads: 2                # threads of the compiled point loop (0 = one per core)
    max_pose_lead_s: 1.0              # s, a pose stamped further ahead of the node's clock is rejected
    health_window_s: 10.0             # s, window of the drop ratio of the health status
    drop_warn_ratio: 0.01             # health WARN above this drop ratio over the window
    drop_error_ratio: 0.2             # health ERROR above this drop ratio over the window
    clock_timeout_s: 2.0              # s (wall), with use_sim_time: WARN when no /clock came
