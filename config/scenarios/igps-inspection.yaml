format: lsmetro-scenario
version: 1
extends: _igps-cell
name: igps-inspection
description: >-
  Inspection of key local features with the iGPS as the pose reference (the integrated
  measurement unit of the iGPS paper section 4 used as in its section 5): the AGV carries
  the robot along a 5.2 m component across the iGPS volume; the scanner (Gocator 3210, two
  i5IS sensors measured by the iGPS at its system rate) scans 1 in tooling balls on the
  component's skin and holes of 4-20 mm in two local measurement areas (LMAs) beyond its
  ends. No laser tracker in this step. The component is placed in the igps frame (the
  igps frame's floor is z = 0).
source: Han et al. iGPS globalization (Sensors 2024, 24, 6114) sections 4-5; RLSHS section 5.5 (the key local features)
artifacts:
  - name: component
    type: workpiece
    kind: artifact_sphere
    frame: igps
    id_base: 8000
    pose: {xyz: [5.0, 5.0, 0.8], rpy_deg: [0.0, 0.0, 0.0]}
    elements:
      # the component's skin: 4 m x 0.5 m, 0.8 m above the floor
      - {type: plane_patch, id: 200, xyz: [0.0, -0.15, 0.0], normal: [0, 0, 1], size_m: [4.0, 0.5],
         thickness_m: 0.01}
      # 1 in tooling balls on 20 mm stems along the skin
      - {type: tooling_ball, id: 301, xyz: [-1.8, -0.3, 0.0314], diameter_m: 0.0254, stem_m: 0.02}
      - {type: tooling_ball, id: 302, xyz: [-0.6, -0.3, 0.0314], diameter_m: 0.0254, stem_m: 0.02}
      - {type: tooling_ball, id: 303, xyz: [0.6, -0.3, 0.0314], diameter_m: 0.0254, stem_m: 0.02}
      - {type: tooling_ball, id: 304, xyz: [1.8, -0.3, 0.0314], diameter_m: 0.0254, stem_m: 0.02}
      # two LMAs (brackets beyond the skin's ends) with four holes each
      - {type: plane_patch, id: 100, xyz: [-2.6, -0.3, 0.05], normal: [0, 0, 1], x_axis: [1, 0, 0],
         size_m: [0.16, 0.14], thickness_m: 0.005,
         holes: [{id: 1, uv_m: [-0.040, -0.030], diameter_m: 0.020}, {id: 2, uv_m: [0.040, -0.030], diameter_m: 0.012},
                 {id: 3, uv_m: [0.040, 0.035], diameter_m: 0.008}, {id: 4, uv_m: [-0.040, 0.035], diameter_m: 0.005}]}
      - {type: plane_patch, id: 110, xyz: [2.6, -0.3, 0.05], normal: [0, 0, 1], x_axis: [1, 0, 0],
         size_m: [0.16, 0.14], thickness_m: 0.005,
         holes: [{id: 11, uv_m: [-0.040, -0.030], diameter_m: 0.016}, {id: 12, uv_m: [0.040, -0.030], diameter_m: 0.010},
                 {id: 13, uv_m: [0.040, 0.035], diameter_m: 0.006}, {id: 14, uv_m: [-0.040, 0.035], diameter_m: 0.004}]}
plan:
  survey: null
  agv_stations:
    - name: s1
      pose: {xyz: [0.124, -1.640, -1.5], rpy_deg: [0, 0, 75.0]}   # igps (2.4, 3.5), heading 90 deg
      viewpoints:
        - {look_at: 8001, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 8002, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 8003, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 8004, direction: [0, 0, 1], up: [1, 0, 0]}
    - name: s2
      pose: {xyz: [1.476, -2.003, -1.5], rpy_deg: [0, 0, 75.0]}   # igps (3.8, 3.5), heading 90 deg
      viewpoints:
        - {look_at: 8301, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 8302, direction: [0, 0, 1], up: [1, 0, 0]}
    - name: s3
      pose: {xyz: [3.795, -2.624, -1.5], rpy_deg: [0, 0, 75.0]}   # igps (6.2, 3.5), heading 90 deg
      viewpoints:
        - {look_at: 8303, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 8304, direction: [0, 0, 1], up: [1, 0, 0]}
    - name: s4
      pose: {xyz: [5.147, -2.986, -1.5], rpy_deg: [0, 0, 75.0]}   # igps (7.6, 3.5), heading 90 deg
      viewpoints:
        - {look_at: 8011, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 8012, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 8013, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 8014, direction: [0, 0, 1], up: [1, 0, 0]}
