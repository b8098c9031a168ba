format: lsmetro-scenario
version: 1
extends: _rlshs-site
name: rlshs-mnct
description: >-
  Extrinsic calibration of RLSHS section 5.2: the MNCT (8 nests for interchangeable 0.5 in
  SMRs / ceramic balls, CMM-calibrated) stays fixed; tracker and scanner take 3 relative
  positions; at each the scanner scans the ceramic balls repeatedly while the tracker follows
  the 4 ICS nests on the scanner, then the tracker measures the SMRs in the MNCT nests
  repeatedly. Same rig (ICS nests of Table 3, T_ics_scanner) as the other RLSHS scenarios.
source: RLSHS (Sensors 2025, 25, 7518) sections 3.1-3.2, 5.2, Tables 1-3, Fig. 11
volume: {min: [-1.0, -6.0, -1.3], max: [8.0, 3.0, 1.7]}
instruments:
  tracker: leica-at960-mr
  scanner: gocator3
  agv_robot: agv-robot
stations:                     # the 3 tracker positions of the calibration (lab)
  tracker_1: {xyz: [0.0, 0.0, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
  tracker_2: {xyz: [1.6, -4.6, 0.25], rpy_deg: [0.01, -0.02, 68.0]}
  tracker_3: {xyz: [6.8, 1.7, -0.1], rpy_deg: [-0.02, 0.01, -122.0]}
  tracker_4: null
artifacts:
  - name: mnct                # RLSHS section 5.2: carbon fibre body, 8 SMNs, 0.5 in balls;
    type: mnct                # centres 12-16 mm apart and non-coplanar as in Tables 1-2
    kind: mnct
    id_base: 6000
    calibration_sigma_m: 1.0e-6
    pose: {xyz: [4.43, -1.43, -0.20], rpy_deg: [0.0, 0.0, 30.0]}
    elements:
      - {type: nest, id: 1, xyz: [-0.0075, -0.01725, 0.000], ball_diameter_m: 0.0127, scan_ball: true}
      - {type: nest, id: 2, xyz: [0.0075, -0.01725, 0.006], ball_diameter_m: 0.0127, scan_ball: true}
      - {type: nest, id: 3, xyz: [-0.0075, -0.00575, 0.006], ball_diameter_m: 0.0127, scan_ball: true}
      - {type: nest, id: 4, xyz: [0.0075, -0.00575, 0.000], ball_diameter_m: 0.0127, scan_ball: true}
      - {type: nest, id: 5, xyz: [-0.0075, 0.00575, 0.000], ball_diameter_m: 0.0127, scan_ball: true}
      - {type: nest, id: 6, xyz: [0.0075, 0.00575, 0.006], ball_diameter_m: 0.0127, scan_ball: true}
      - {type: nest, id: 7, xyz: [-0.0075, 0.01725, 0.006], ball_diameter_m: 0.0127, scan_ball: true}
      - {type: nest, id: 8, xyz: [0.0075, 0.01725, 0.000], ball_diameter_m: 0.0127, scan_ball: true}
      - {type: plane_patch, id: 20, xyz: [0.0, 0.0, -0.0085], normal: [0, 0, 1],
         size_m: [0.07, 0.09], thickness_m: 0.004}   # the dense background (Fig. 3-4)
plan:
  agv_stations:
    - name: position1
      pose: {xyz: [3.5, -1.8, -1.3], rpy_deg: [0, 0, 20]}
      tracker_station: tracker_1
      survey: [mnct]
      survey_repeats: 5
      viewpoints:
        - {look_at: [4.43, -1.43, -0.197], direction: [0.0, 0.0, 1.0], up: [-0.5, 0.866, 0.0], scans: 5}
    - name: position2
      pose: {xyz: [4.9, -2.4, -1.3], rpy_deg: [0, 0, 100]}
      tracker_station: tracker_2
      survey: [mnct]
      survey_repeats: 5
      viewpoints:
        - {look_at: [4.43, -1.43, -0.197], direction: [0.17, -0.10, 0.98], up: [-0.5, 0.866, 0.0], scans: 5}
    - name: position3
      pose: {xyz: [5.3, -0.8, -1.3], rpy_deg: [0, 0, -150]}
      tracker_station: tracker_3
      survey: [mnct]
      survey_repeats: 5
      viewpoints:
        - {look_at: [4.43, -1.43, -0.197], direction: [-0.12, 0.15, 0.98], up: [-0.5, 0.866, 0.0], scans: 5}
