# iGPS paper Experiments II and III (section 5.2-5.3): the calibration board at position I
# (5-6 m from the tracker) and position II (12-14 m), tracker and both positions on one
# line; the tracker probes every standard sphere with its
# SMR (eq. 4, the LT reference); the robot scans the board at each position (Experiment II:
# 16 distances A-A' ... D-D') and sphere A from 4 postures (Experiment III: E-H, E'-H').
# Same instruments, rig and transmitters as igps-cal. The line through both positions runs
# across the middle of the transmitter square (positions I and II 3-4.5 m from the nearest
# transmitter, near the monuments' square), the tracker stands on it 5.5 m before position I,
# outside the transmitter square. (An earlier layout along the square's diagonal put
# position II 0.7 m from transmitter 3, where the steep fan geometry made the unit's errors
# 0.1-0.7 mm depending on its posture.)
format: lsmetro-scenario
version: 1
extends: igps-cal
name: igps-exp2
description: >-
  iGPS paper Experiments II-III: board at 5-6 m and 12-14 m from the tracker on one line,
  SMR-probed spheres as the reference, board and sphere scanned from several postures.
source: Han et al. iGPS globalization (Sensors 2024, 24, 6114) sections 5.2-5.3, Fig. 25-29
igps:
  T_world_igps: {xyz: [3.82, -3.47, -1.5], rpy_deg: [0.0, 0.0, 0.0]}
artifacts:
  - name: monuments
    type: monuments
    kind: monument
    frame: igps
    id_base: 500
    pose: {xyz: [0.0, 0.0, 0.0]}
    elements:
      - {type: nest, id: 1, xyz: [2.0, 2.0, 0.5], ball_diameter_m: 0.0127, igps_receiver: true}
      - {type: nest, id: 2, xyz: [8.0, 2.0, 1.2], ball_diameter_m: 0.0127, igps_receiver: true}
      - {type: nest, id: 3, xyz: [8.0, 8.0, 0.4], ball_diameter_m: 0.0127, igps_receiver: true}
      - {type: nest, id: 4, xyz: [2.0, 8.0, 1.5], ball_diameter_m: 0.0127, igps_receiver: true}
  - name: board_1             # position I: 5.5 m from the tracker
    type: sphere_board
    kind: artifact_sphere
    frame: igps
    id_base: 600
    calibration_sigma_m: 1.0e-6
    pose: {xyz: [1.6, 4.4, 0.9], rpy_deg: [0.0, 0.0, 45.0]}
    elements: &board
      - {type: ceramic_sphere, id: 1, xyz: [-0.035, -0.030, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: ceramic_sphere, id: 2, xyz: [0.035, -0.030, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: ceramic_sphere, id: 3, xyz: [0.035, 0.030, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: ceramic_sphere, id: 4, xyz: [-0.035, 0.025, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: plane_patch, id: 10, xyz: [0.0, 0.0, 0.0], normal: [0, 0, 1], size_m: [0.20, 0.15], thickness_m: 0.01}
  - name: board_2             # position II: 12.6 m from the tracker
    type: sphere_board
    kind: artifact_sphere
    frame: igps
    id_base: 700
    calibration_sigma_m: 1.0e-6
    pose: {xyz: [8.6, 5.6, 0.9], rpy_deg: [0.0, 0.0, 45.0]}
    elements: *board
plan:
  survey:
    - {station: tracker_1, targets: [monuments], repeats: 3}
    - {station: tracker_1, probe: [601, 602, 603, 604, 701, 702, 703, 704], probe_points: 30,
       smr_diameter_m: 0.0127}
  agv_stations:
    - name: pos1
      pose: {xyz: [5.42, -0.67, -1.5], rpy_deg: [0, 0, 90]}
      viewpoints:
        - {name: b1, look_at: {artifact: board_1, xyz: [0.0, 0.0, 0.03]}, frame: artifact, direction: [0, 0, 1], up: [0, 1, 0]}
        - {name: b2, look_at: {artifact: board_1, xyz: [0.0, 0.0, 0.03]}, frame: artifact, direction: [0.2, 0.2, 0.96], up: [1, 1, 0]}
        - {name: pE, look_at: 601, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {name: pF, look_at: 601, frame: artifact, direction: [0.26, 0, 0.966], up: [0, 1, 0]}
        - {name: pG, look_at: 601, frame: artifact, direction: [-0.26, 0, 0.966], up: [1, 1, 0]}
        - {name: pH, look_at: 601, frame: artifact, direction: [0, 0.26, 0.966], up: [1, -1, 0]}
    - name: pos2
      pose: {xyz: [12.42, 0.53, -1.5], rpy_deg: [0, 0, 90]}
      viewpoints:
        - {name: b1, look_at: {artifact: board_2, xyz: [0.0, 0.0, 0.03]}, frame: artifact, direction: [0, 0, 1], up: [0, 1, 0]}
        - {name: b2, look_at: {artifact: board_2, xyz: [0.0, 0.0, 0.03]}, frame: artifact, direction: [0.2, 0.2, 0.96], up: [1, 1, 0]}
        - {name: pE, look_at: 701, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {name: pF, look_at: 701, frame: artifact, direction: [0.26, 0, 0.966], up: [0, 1, 0]}
        - {name: pG, look_at: 701, frame: artifact, direction: [-0.26, 0, 0.966], up: [1, 1, 0]}
        - {name: pH, look_at: 701, frame: artifact, direction: [0, 0.26, 0.966], up: [1, -1, 0]}
