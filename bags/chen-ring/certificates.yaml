format: lsmetro-certificates
version: 1
provenance:
  method: CMM certificates of the simulated artifacts
  software: lsmetro_ros 0.1.0
  time_utc: '2026-12-14T22:33:50+00:00'
  inputs: {}
scenario: chen-ring
artifacts:
  ring:
    type: ring_gauge
    kind: 3
    certified: false
    distance_sigma_m: 0.0
    points: {}
    radii: {}
    distances: []
  references:
    type: nest_set
    kind: 0
    certified: false
    distance_sigma_m: 0.0
    points:
      '1': [0.31, 0.0, 0.025]
      '2': [0.26847, 0.155, 0.025]
      '3': [0.155, 0.26847, 0.025]
      '4': [0.0, 0.31, 0.025]
      '5': [-0.155, 0.26847, 0.025]
      '6': [-0.26847, 0.155, 0.025]
      '7': [-0.31, 0.0, 0.025]
      '8': [-0.26847, -0.155, 0.025]
      '9': [-0.155, -0.26847, 0.025]
      '10': [0.0, -0.31, 0.025]
      '11': [0.155, -0.26847, 0.025]
      '12': [0.26847, -0.155, 0.025]
    radii: {'1': 0.01905, '2': 0.01905, '3': 0.01905, '4': 0.01905, '5': 0.01905,
      '6': 0.01905, '7': 0.01905, '8': 0.01905, '9': 0.01905, '10': 0.01905, '11': 0.01905,
      '12': 0.01905}
    distances: []
rig:
  scanner: {model: 'Creaform MAXscan (handheld laser scanner, one accumulated station)',
    point_sigma_m: 2.5e-05, per_scan_strain: 0.0, per_scan_translation_m: 0.0, per_scan_rotation_rad: 0.0}
