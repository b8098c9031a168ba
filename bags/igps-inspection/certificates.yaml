format: lsmetro-certificates
version: 1
provenance:
  method: CMM certificates of the simulated artifacts
  software: lsmetro_ros 0.1.0
  time_utc: '2026-12-14T22:25:06+00:00'
  inputs: {}
scenario: igps-inspection
artifacts:
  component:
    type: workpiece
    kind: 3
    certified: false
    distance_sigma_m: 0.0
    points:
      '8301': [-1.8, -0.3, 0.0314]
      '8302': [-0.6, -0.3, 0.0314]
      '8303': [0.6, -0.3, 0.0314]
      '8304': [1.8, -0.3, 0.0314]
    radii: {'8301': 0.0127, '8302': 0.0127, '8303': 0.0127, '8304': 0.0127}
    distances: []
rig:
  igps_receivers:
  - id: 1
    sensor: 1
    xyz: [0.0, 0.09, 0.02]
  - id: 2
    sensor: 1
    xyz: [0.0, 0.09, 0.13]
  - id: 3
    sensor: 2
    xyz: [0.0, -0.09, 0.03]
  - id: 4
    sensor: 2
    xyz: [0.08, -0.09, 0.12]
  scanner: {model: LMI Gocator 3210 (binocular structured light), point_sigma_m: 1.75e-05,
    per_scan_strain: 0.00031, per_scan_translation_m: 0.0, per_scan_rotation_rad: 0.0}
