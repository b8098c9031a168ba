format: lsmetro-scenario
version: 1
extends: _rlshs-site
name: rlshs-inspection
description: >-
  On-site inspection of key local features (KLFs) of RLSHS section 5.5: the AGV carries the
  robot along a 14 m component; the scanner measures holes of 1-25 mm diameter on local
  measurement areas (LMAs) placed at the hole centres of Table 8 (LMA 1, LMA 2-1, 2-2, 2-3;
  the paper's "389.528" is read as 5389.528), and 1 in tooling balls along the component; the
  tracker follows the ICS nests from station 4, then station 2 for the far end. Seven AGV
  stations, several robot viewpoints each; world = GCS (tracker_1).
source: RLSHS (Sensors 2025, 25, 7518) section 5.5, Fig. 17-18, Table 8
instruments:
  tracker: leica-at960-mr
  scanner: gocator3
  agv_robot: agv-robot
artifacts:
  - name: component
    type: workpiece
    kind: artifact_sphere
    id_base: 8000
    pose: {xyz: [0, 0, 0]}
    elements:
      # the component's skin: 13 m x 1.6 m at z = -0.3 m (world)
      - {type: plane_patch, id: 200, xyz: [7.0, 0.0, -0.3], normal: [0, 0, 1], size_m: [13.0, 1.6],
         thickness_m: 0.01}
      # LMAs: planes fitted through Table 8's four hole centres (out-of-plane < 0.3 mm)
      - {type: plane_patch, id: 100, xyz: [7.470043, -0.479766, 0.952147], normal: [-0.51172, -0.85910, 0.00929],
         x_axis: [0.28533, -0.18014, -0.94135], size_m: [0.26, 0.2], thickness_m: 0.005,
         holes: [{id: 1, uv_m: [-0.068600, -0.071299], diameter_m: 0.025}, {id: 2, uv_m: [-0.094006, 0.052575], diameter_m: 0.016},
                 {id: 3, uv_m: [0.069124, 0.069755], diameter_m: 0.01}, {id: 4, uv_m: [0.093483, -0.051031], diameter_m: 0.006}]}
      - {type: plane_patch, id: 110, xyz: [6.340551, -0.348523, 0.286296], normal: [-0.36450, -0.90094, -0.23547],
         x_axis: [-0.49766, 0.40219, -0.76849], size_m: [0.14, 0.14], thickness_m: 0.005,
         holes: [{id: 11, uv_m: [-0.038095, -0.027975], diameter_m: 0.012}, {id: 12, uv_m: [-0.030609, 0.040103], diameter_m: 0.008},
                 {id: 13, uv_m: [0.043351, 0.026074], diameter_m: 0.004}, {id: 14, uv_m: [0.025352, -0.038203], diameter_m: 0.002}]}
      - {type: plane_patch, id: 120, xyz: [5.387999, 0.130724, 0.316749], normal: [-0.34024, -0.90872, -0.24180],
         x_axis: [0.91567, -0.26167, -0.30508], size_m: [0.16, 0.15], thickness_m: 0.005,
         holes: [{id: 21, uv_m: [-0.014888, 0.040820], diameter_m: 0.02}, {id: 22, uv_m: [0.050083, 0.013043], diameter_m: 0.005},
                 {id: 23, uv_m: [0.011891, -0.043776], diameter_m: 0.003}, {id: 24, uv_m: [-0.047087, -0.010088], diameter_m: 0.001}]}
      - {type: plane_patch, id: 130, xyz: [4.387968, 0.579711, 0.328589], normal: [-0.44779, -0.86252, -0.23566],
         x_axis: [-0.31283, 0.39803, -0.86238], size_m: [0.15, 0.14], thickness_m: 0.005,
         holes: [{id: 31, uv_m: [-0.047885, -0.019672], diameter_m: 0.014}, {id: 32, uv_m: [-0.022924, 0.037987], diameter_m: 0.009},
                 {id: 33, uv_m: [0.044669, 0.021998], diameter_m: 0.006}, {id: 34, uv_m: [0.026140, -0.040314], diameter_m: 0.0015}]}
      # 1 in tooling balls on 20 mm stems along the near edge of the skin
      - {type: tooling_ball, id: 301, xyz: [1.0, -0.6, -0.2686], diameter_m: 0.0254, stem_m: 0.02}
      - {type: tooling_ball, id: 302, xyz: [2.5, -0.6, -0.2686], diameter_m: 0.0254, stem_m: 0.02}
      - {type: tooling_ball, id: 303, xyz: [4.0, -0.6, -0.2686], diameter_m: 0.0254, stem_m: 0.02}
      - {type: tooling_ball, id: 304, xyz: [5.5, -0.6, -0.2686], diameter_m: 0.0254, stem_m: 0.02}
      - {type: tooling_ball, id: 305, xyz: [8.5, -0.6, -0.2686], diameter_m: 0.0254, stem_m: 0.02}
      - {type: tooling_ball, id: 306, xyz: [10.0, -0.6, -0.2686], diameter_m: 0.0254, stem_m: 0.02}
      - {type: tooling_ball, id: 307, xyz: [11.5, -0.6, -0.2686], diameter_m: 0.0254, stem_m: 0.02}
      - {type: tooling_ball, id: 308, xyz: [13.0, -0.6, -0.2686], diameter_m: 0.0254, stem_m: 0.02}
plan:
  agv_stations:
    - name: s1
      pose: {xyz: [1.75, -1.9, -1.3], rpy_deg: [0, 0, 90]}
      tracker_station: tracker_4
      viewpoints:
        - {look_at: 8301, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 8302, direction: [0, 0, 1], up: [1, 0, 0]}
    - name: s2
      pose: {xyz: [4.2, -1.6, -1.3], rpy_deg: [0, 0, 90]}
      tracker_station: tracker_4
      viewpoints:
        - {look_at: 8031, direction: [-0.44779, -0.86252, -0.23566], up: [0, 0, 1]}
        - {look_at: 8032, direction: [-0.44779, -0.86252, -0.23566], up: [0, 0, 1]}
        - {look_at: 8033, direction: [-0.44779, -0.86252, -0.23566], up: [0, 0, 1]}
        - {look_at: 8034, direction: [-0.44779, -0.86252, -0.23566], up: [0, 0, 1]}
        - {look_at: 8303, direction: [0, 0, 1], up: [1, 0, 0]}
    - name: s3
      pose: {xyz: [5.5, -1.7, -1.3], rpy_deg: [0, 0, 90]}
      tracker_station: tracker_4
      viewpoints:
        - {look_at: 8021, direction: [-0.34024, -0.90872, -0.24180], up: [0, 0, 1]}
        - {look_at: 8022, direction: [-0.34024, -0.90872, -0.24180], up: [0, 0, 1]}
        - {look_at: 8023, direction: [-0.34024, -0.90872, -0.24180], up: [0, 0, 1]}
        - {look_at: 8024, direction: [-0.34024, -0.90872, -0.24180], up: [0, 0, 1]}
        - {look_at: 8304, direction: [0, 0, 1], up: [1, 0, 0]}
    - name: s4
      pose: {xyz: [6.5, -1.8, -1.3], rpy_deg: [0, 0, 90]}
      tracker_station: tracker_4
      viewpoints:
        - {look_at: 8011, direction: [-0.36450, -0.90094, -0.23547], up: [0, 0, 1]}
        - {look_at: 8012, direction: [-0.36450, -0.90094, -0.23547], up: [0, 0, 1]}
        - {look_at: 8013, direction: [-0.36450, -0.90094, -0.23547], up: [0, 0, 1]}
        - {look_at: 8014, direction: [-0.36450, -0.90094, -0.23547], up: [0, 0, 1]}
    - name: s5
      pose: {xyz: [7.6, -1.8, -1.3], rpy_deg: [0, 0, 90]}
      tracker_station: tracker_2
      viewpoints:
        - {look_at: 8001, direction: [-0.51172, -0.85910, 0.00929], up: [0, 0, 1]}
        - {look_at: 8002, direction: [-0.51172, -0.85910, 0.00929], up: [0, 0, 1]}
        - {look_at: 8003, direction: [-0.51172, -0.85910, 0.00929], up: [0, 0, 1]}
        - {look_at: 8004, direction: [-0.51172, -0.85910, 0.00929], up: [0, 0, 1]}
    - name: s6
      pose: {xyz: [9.25, -1.9, -1.3], rpy_deg: [0, 0, 90]}
      tracker_station: tracker_2
      viewpoints:
        - {look_at: 8305, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 8306, direction: [0, 0, 1], up: [1, 0, 0]}
    - name: s7
      pose: {xyz: [12.25, -1.9, -1.3], rpy_deg: [0, 0, 90]}
      tracker_station: tracker_2
      viewpoints:
        - {look_at: 8307, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 8308, direction: [0, 0, 1], up: [1, 0, 0]}
