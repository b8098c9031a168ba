format: lsmetro-scenario
version: 1
extends: _rlshs-site
name: rlshs-sse
description: >-
  Accuracy verification of RLSHS section 5.4 (VDI/VDE 2634-3 sphere spacing): the metric tool
  (carbon fibre plate, four spheres with calibrated distances D1 = 851.476 mm between S1-S2
  and D2 = 1007.418 mm between S3-S4) on a tripod at 5 positions, heights and orientations
  through the 14 m volume; the tracker stays at station 4 and follows the ICS nests; the AGV
  and robot carry the scanner; each sphere is scanned from its own viewpoint (multi-view).
  The tool is modelled as 5 copies (one per placement, each with its own CMM error draw).
source: RLSHS (Sensors 2025, 25, 7518) section 5.4, Fig. 15-16, Table 7
instruments:
  tracker: leica-at960-mr
  scanner: gocator3
  agv_robot: agv-robot
designs:
  metric_tool:                # Fig. 15: spheres on holders over a carbon fibre plate
    type: metric_tool
    kind: artifact_sphere
    calibration_sigma_m: 1.0e-6
    elements:                 # S1-S2 = 851.476 mm (D1), S3-S4 = 1007.418 mm (D2)
      - {type: ceramic_sphere, id: 1, xyz: [-0.425738, -0.100000, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: ceramic_sphere, id: 2, xyz: [0.425738, -0.100000, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: ceramic_sphere, id: 3, xyz: [-0.500000, 0.130000, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: ceramic_sphere, id: 4, xyz: [0.500000, 0.007971, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: plane_patch, id: 10, xyz: [0.0, 0.0, 0.0], normal: [0, 0, 1], size_m: [1.12, 0.36],
         thickness_m: 0.008}
artifacts:
  - {name: tool_p1, design: metric_tool, id_base: 7100, pose: {xyz: [0.0, 0.5, -0.9], rpy_deg: [0, 0, 0]}}
  - {name: tool_p2, design: metric_tool, id_base: 7200, pose: {xyz: [2.5, 1.5, 0.3], rpy_deg: [35, 0, 0]}}
  - {name: tool_p3, design: metric_tool, id_base: 7300, pose: {xyz: [6.5, 1.0, 1.0], rpy_deg: [60, 0, 20]}}
  - {name: tool_p4, design: metric_tool, id_base: 7400, pose: {xyz: [9.0, -1.5, -0.3], rpy_deg: [0, 0, 45]}}
  - {name: tool_p5, design: metric_tool, id_base: 7500, pose: {xyz: [11.0, 0.5, 1.2], rpy_deg: [70, 0, -60]}}
plan:
  tracker_station: tracker_4
  agv_stations:
    - name: p1
      pose: {xyz: [0.0, -0.7, -1.3], rpy_deg: [0, 0, 90]}
      viewpoints:
        - {look_at: 7101, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7102, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7103, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7104, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
    - name: p2
      pose: {xyz: [2.5, 0.2, -1.3], rpy_deg: [0, 0, 90]}
      viewpoints:
        - {look_at: 7201, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7202, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7203, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7204, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
    - name: p3
      pose: {xyz: [6.2, -0.2, -1.3], rpy_deg: [0, 0, 110]}
      viewpoints:
        - {look_at: 7301, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7302, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7303, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7304, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
    - name: p4
      pose: {xyz: [9.0, -2.7, -1.3], rpy_deg: [0, 0, 90]}
      viewpoints:
        - {look_at: 7401, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7402, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7403, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7404, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
    - name: p5
      pose: {xyz: [10.2, -0.3, -1.3], rpy_deg: [0, 0, 30]}
      viewpoints:
        - {look_at: 7501, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7502, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7503, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {look_at: 7504, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
