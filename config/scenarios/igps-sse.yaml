format: lsmetro-scenario
version: 1
extends: _igps-cell
name: igps-sse
description: >-
  Sphere spacing (VDI/VDE 2634-3 in the manner of RLSHS section 5.4) through the iGPS chain:
  the metric tool of rlshs-sse (four 1 in spheres, S1-S2 = 851.476 mm, S3-S4 = 1007.418 mm,
  CMM-calibrated) at 4 placements, heights (0.6-1.2 m) and orientations through the iGPS
  volume; the AGV and robot carry the scanner, each sphere is scanned from its own
  viewpoint in its own posture (the scanner tilted 15 deg another way for each sphere, the
  postures of igps-cal, as the paper's Experiment III varies them: a calibration error then
  does not cancel in a distance), and the i5IS sensor pose comes from the iGPS (no laser
  tracker). The tool is
  modelled as 4 copies (one per placement, each with its own CMM error draw).
source: Han et al. iGPS globalization (Sensors 2024, 24, 6114) section 5 (verification by sphere distances); RLSHS section 5.4, Table 7
designs:
  metric_tool:                # as rlshs-sse (RLSHS Fig. 15)
    type: metric_tool
    kind: artifact_sphere
    calibration_sigma_m: 1.0e-6
    elements:
      - {type: ceramic_sphere, id: 1, xyz: [-0.425738, -0.100000, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: ceramic_sphere, id: 2, xyz: [0.425738, -0.100000, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: ceramic_sphere, id: 3, xyz: [-0.500000, 0.130000, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: ceramic_sphere, id: 4, xyz: [0.500000, 0.007971, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: plane_patch, id: 10, xyz: [0.0, 0.0, 0.0], normal: [0, 0, 1], size_m: [1.12, 0.36],
         thickness_m: 0.008}
artifacts:                    # placements in the igps frame (floor z = 0)
  - {name: tool_p1, design: metric_tool, frame: igps, id_base: 7100, pose: {xyz: [3.0, 3.0, 0.8], rpy_deg: [0, 0, 0]}}
  - {name: tool_p2, design: metric_tool, frame: igps, id_base: 7200, pose: {xyz: [7.0, 3.0, 1.1], rpy_deg: [30, 0, 0]}}
  - {name: tool_p3, design: metric_tool, frame: igps, id_base: 7300, pose: {xyz: [7.0, 7.0, 0.6], rpy_deg: [0, 0, 45]}}
  - {name: tool_p4, design: metric_tool, frame: igps, id_base: 7400, pose: {xyz: [3.0, 7.0, 1.2], rpy_deg: [40, 0, -20]}}
plan:
  survey: null
  agv_stations:
    - name: p1
      pose: {xyz: [0.264, -3.438, -1.5], rpy_deg: [0, 0, 75.0]}   # igps (3.0, 1.8), heading 90 deg
      viewpoints:
        - {look_at: 7101, frame: artifact, direction: [0.26, 0, 0.966], up: [0, 1, 0]}
        - {look_at: 7102, frame: artifact, direction: [-0.26, 0, 0.966], up: [1, 1, 0]}
        - {look_at: 7103, frame: artifact, direction: [0, 0.26, 0.966], up: [1, -1, 0]}
        - {look_at: 7104, frame: artifact, direction: [0, -0.26, 0.966], up: [1, 0, 0]}
    - name: p2
      pose: {xyz: [4.127, -4.473, -1.5], rpy_deg: [0, 0, 75.0]}   # igps (7.0, 1.8), heading 90 deg
      viewpoints:
        - {look_at: 7201, frame: artifact, direction: [0.26, 0, 0.966], up: [0, 1, 0]}
        - {look_at: 7202, frame: artifact, direction: [-0.26, 0, 0.966], up: [1, 1, 0]}
        - {look_at: 7203, frame: artifact, direction: [0, 0.26, 0.966], up: [1, -1, 0]}
        - {look_at: 7204, frame: artifact, direction: [0, -0.26, 0.966], up: [1, 0, 0]}
    - name: p3
      pose: {xyz: [6.074, -0.490, -1.5], rpy_deg: [0, 0, 120.0]}   # igps (7.849, 6.151), heading 135 deg
      viewpoints:
        - {look_at: 7301, frame: artifact, direction: [0.26, 0, 0.966], up: [0, 1, 0]}
        - {look_at: 7302, frame: artifact, direction: [-0.26, 0, 0.966], up: [1, 1, 0]}
        - {look_at: 7303, frame: artifact, direction: [0, 0.26, 0.966], up: [1, -1, 0]}
        - {look_at: 7304, frame: artifact, direction: [0, -0.26, 0.966], up: [1, 0, 0]}
    - name: p4
      pose: {xyz: [0.922, 0.602, -1.5], rpy_deg: [0, 0, 55.0]}   # igps (2.59, 5.872), heading 70 deg
      viewpoints:
        - {look_at: 7401, frame: artifact, direction: [0.26, 0, 0.966], up: [0, 1, 0]}
        - {look_at: 7402, frame: artifact, direction: [-0.26, 0, 0.966], up: [1, 1, 0]}
        - {look_at: 7403, frame: artifact, direction: [0, 0.26, 0.966], up: [1, -1, 0]}
        - {look_at: 7404, frame: artifact, direction: [0, -0.26, 0.966], up: [1, 0, 0]}
