format: lsmetro-certificates
version: 1
provenance:
  method: CMM certificates of the simulated artifacts
  software: lsmetro_ros 0.1.0
  time_utc: '2026-12-14T23:10:47+00:00'
  inputs: {}
scenario: rlshs-inspection
artifacts:
  component:
    type: workpiece
    kind: 3
    certified: false
    distance_sigma_m: 0.0
    points:
      '8301': [1.0, -0.6, -0.2686]
      '8302': [2.5, -0.6, -0.2686]
      '8303': [4.0, -0.6, -0.2686]
      '8304': [5.5, -0.6, -0.2686]
      '8305': [8.5, -0.6, -0.2686]
      '8306': [10.0, -0.6, -0.2686]
      '8307': [11.5, -0.6, -0.2686]
      '8308': [13.0, -0.6, -0.2686]
    radii: {'8301': 0.0127, '8302': 0.0127, '8303': 0.0127, '8304': 0.0127, '8305': 0.0127,
      '8306': 0.0127, '8307': 0.0127, '8308': 0.0127}
    distances: []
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
