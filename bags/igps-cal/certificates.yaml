format: lsmetro-certificates
version: 1
provenance:
  method: CMM certificates of the simulated artifacts
  software: lsmetro_ros 0.1.0
  time_utc: '2026-12-14T23:10:53+00:00'
  inputs: {}
scenario: igps-cal
artifacts:
  monuments:
    type: monuments
    kind: 4
    certified: false
    distance_sigma_m: 0.0
    points:
      '501': [2.0, 2.0, 0.5]
      '502': [8.0, 2.0, 1.2]
      '503': [8.0, 8.0, 0.4]
      '504': [2.0, 8.0, 1.5]
    radii: {'501': 0.00635, '502': 0.00635, '503': 0.00635, '504': 0.00635}
    distances: []
  board:
    type: sphere_board
    kind: 3
    certified: true
    distance_sigma_m: 1.0e-06
    points:
      '601': [-0.035, -0.03, 0.03]
      '602': [0.035, -0.03, 0.03]
      '603': [0.035, 0.03, 0.03]
      '604': [-0.035, 0.025, 0.03]
    radii: {'601': 0.0127, '602': 0.0127, '603': 0.0127, '604': 0.0127}
    distances:
    - {a: 601, b: 602, distance_m: 0.07}
    - {a: 601, b: 603, distance_m: 0.09219544457292887}
    - {a: 601, b: 604, distance_m: 0.055}
    - {a: 602, b: 603, distance_m: 0.06}
    - {a: 602, b: 604, distance_m: 0.08902246907382429}
    - {a: 603, b: 604, distance_m: 0.07017834423809101}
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
