format: lsmetro-certificates
version: 1
provenance:
  method: CMM certificates of the simulated artifacts
  software: lsmetro_ros 0.1.0
  time_utc: '2026-12-14T23:10:40+00:00'
  inputs: {}
scenario: rlshs-sse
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
  tool_p5:
    type: metric_tool
    kind: 3
    certified: true
    distance_sigma_m: 1.0e-06
    points:
      '7501': [-0.425738, -0.1, 0.03]
      '7502': [0.425738, -0.1, 0.03]
      '7503': [-0.5, 0.13, 0.03]
      '7504': [0.5, 0.007971, 0.03]
    radii: {'7501': 0.0127, '7502': 0.0127, '7503': 0.0127, '7504': 0.0127}
    distances:
    - {a: 7501, b: 7502, distance_m: 0.851476}
    - {a: 7501, b: 7503, distance_m: 0.24169163130733343}
    - {a: 7501, b: 7504, distance_m: 0.9320131873986547}
    - {a: 7502, b: 7503, distance_m: 0.9538819867488849}
    - {a: 7502, b: 7504, distance_m: 0.1310441966856984}
    - {a: 7503, b: 7504, distance_m: 1.0074180248739846}
rig:
  ics_nests:
    '9001': [-0.021582, -0.003866, 0.049539]
    '9002': [-0.012207, -0.016884, 0.008681]
    '9003': [0.017069, -0.026752, -0.046045]
    '9004': [0.016721, 0.047503, -0.012174]
  distance_sigma_m: 1.0e-06
  scanner: {model: 'LMI Gocator 3 series (binocular structured light, 5 Mpixel)',
    point_sigma_m: 1.25e-05, per_scan_strain: 0.00041, per_scan_translation_m: 0.0,
    per_scan_rotation_rad: 0.0}
