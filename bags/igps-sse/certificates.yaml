format: lsmetro-certificates
version: 1
provenance:
  method: CMM certificates of the simulated artifacts
  software: lsmetro_ros 0.1.0
  time_utc: '2026-12-14T22:25:21+00:00'
  inputs: {}
scenario: igps-sse
artifacts:
  tool_p1:
    type: metric_tool
    kind: 3
    certified: true
    distance_sigma_m: 1.0e-06
    points:
      '7101': [-0.425738, -0.1, 0.03]
      '7102': [0.425738, -0.1, 0.03]
      '7103': [-0.5, 0.13, 0.03]
      '7104': [0.5, 0.007971, 0.03]
    radii: {'7101': 0.0127, '7102': 0.0127, '7103': 0.0127, '7104': 0.0127}
    distances:
    - {a: 7101, b: 7102, distance_m: 0.851476}
    - {a: 7101, b: 7103, distance_m: 0.24169163130733343}
    - {a: 7101, b: 7104, distance_m: 0.9320131873986547}
    - {a: 7102, b: 7103, distance_m: 0.9538819867488849}
    - {a: 7102, b: 7104, distance_m: 0.1310441966856984}
    - {a: 7103, b: 7104, distance_m: 1.0074180248739846}
  tool_p2:
    type: metric_tool
    kind: 3
    certified: true
    distance_sigma_m: 1.0e-06
    points:
      '7201': [-0.425738, -0.1, 0.03]
      '7202': [0.425738, -0.1, 0.03]
      '7203': [-0.5, 0.13, 0.03]
      '7204': [0.5, 0.007971, 0.03]
    radii: {'7201': 0.0127, '7202': 0.0127, '7203': 0.0127, '7204': 0.0127}
    distances:
    - {a: 7201, b: 7202, distance_m: 0.851476}
    - {a: 7201, b: 7203, distance_m: 0.24169163130733343}
    - {a: 7201, b: 7204, distance_m: 0.9320131873986547}
    - {a: 7202, b: 7203, distance_m: 0.9538819867488849}
    - {a: 7202, b: 7204, distance_m: 0.1310441966856984}
    - {a: 7203, b: 7204, distance_m: 1.0074180248739846}
  tool_p3:
    type: metric_tool
    kind: 3
    certified: true
    distance_sigma_m: 1.0e-06
    points:
      '7301': [-0.425738, -0.1, 0.03]
      '7302': [0.425738, -0.1, 0.03]
      '7303': [-0.5, 0.13, 0.03]
      '7304': [0.5, 0.007971, 0.03]
    radii: {'7301': 0.0127, '7302': 0.0127, '7303': 0.0127, '7304': 0.0127}
    distances:
    - {a: 7301, b: 7302, distance_m: 0.851476}
    - {a: 7301, b: 7303, distance_m: 0.24169163130733343}
    - {a: 7301, b: 7304, distance_m: 0.9320131873986547}
    - {a: 7302, b: 7303, distance_m: 0.9538819867488849}
    - {a: 7302, b: 7304, distance_m: 0.1310441966856984}
    - {a: 7303, b: 7304, distance_m: 1.0074180248739846}
  tool_p4:
    type: metric_tool
    kind: 3
    certified: true
    distance_sigma_m: 1.0e-06
    points:
      '7401': [-0.425738, -0.1, 0.03]
      '7402': [0.425738, -0.1, 0.03]
      '7403': [-0.5, 0.13, 0.03]
      '7404': [0.5, 0.007971, 0.03]
    radii: {'7401': 0.0127, '7402': 0.0127, '7403': 0.0127, '7404': 0.0127}
    distances:
    - {a: 7401, b: 7402, distance_m: 0.851476}
    - {a: 7401, b: 7403, distance_m: 0.24169163130733343}
    - {a: 7401, b: 7404, distance_m: 0.9320131873986547}
    - {a: 7402, b: 7403, distance_m: 0.9538819867488849}
    - {a: 7402, b: 7404, distance_m: 0.1310441966856984}
    - {a: 7403, b: 7404, distance_m: 1.0074180248739846}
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
