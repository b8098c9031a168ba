format: lsmetro-scenario
version: 1
name: igps-cal
description: >-
  Calibration of the integrated measurement unit of the iGPS paper section 4: an iGPS with 4
  transmitters in a ~10 x 10 x 5 m volume, 4 monuments carrying both an iGPS receiver and an
  SMR nest (tracker-iGPS alignment, section 4.1 step 1), a calibration board with 4 standard
  spheres of known radius, and the scanner (Gocator 3210) with two i5IS sensors (2 receivers
  each, the ICS = sensor frame of section 2.2) on the robot. The tracker measures the monuments
  and probes sphere 1 with its SMR (eq. 4); the robot scans sphere 1 from 8 positions
  (method with a tracker, AX = B) and the board with >= 3 spheres in view from 8 positions
  (method without, AX = YB), while the iGPS measures all receivers at its system rate.
  The paper's Leica ATS600 is modelled by the AT960-MR file (same SMR-mode MPE class).
source: Han et al. iGPS globalization (Sensors 2024, 24, 6114) sections 2.1-2.2, 4.1-4.2, 5.1, Table 1
world_frame: world            # = tracker_1's frame
volume: {min: [-4.0, -5.0, -1.5], max: [9.0, 7.0, 3.5]}
instruments:
  tracker: leica-at960-mr
  igps: igps-7d
  scanner: gocator3210
  agv_robot: agv-robot
stations:
  tracker_1: {xyz: [0.0, 0.0, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
igps:
  T_world_igps: {xyz: [-3.1, -4.4, -1.5], rpy_deg: [0.02, -0.01, -15.0]}
  transmitters:               # in the igps frame, spin axis = z (~vertical), at the corners
    - {id: 1, pose: {xyz: [0.0, 0.0, 2.5], rpy_deg: [0.3, 0.0, 45.0]}}
    - {id: 2, pose: {xyz: [10.0, 0.0, 2.2], rpy_deg: [0.0, 0.2, 135.0]}}
    - {id: 3, pose: {xyz: [10.0, 10.0, 2.6], rpy_deg: [-0.2, 0.0, -135.0]}}
    - {id: 4, pose: {xyz: [0.0, 10.0, 2.3], rpy_deg: [0.0, -0.3, -45.0]}}
artifacts:
  - name: monuments           # each: an iGPS receiver and a 0.5 in SMR nest at the same point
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
  - name: board               # calibration board with 4 standard spheres (known radii)
    type: sphere_board
    kind: artifact_sphere
    frame: igps
    id_base: 600
    calibration_sigma_m: 1.0e-6
    pose: {xyz: [5.5, 5.0, 0.9], rpy_deg: [0.0, 0.0, 20.0]}
    elements:
      - {type: ceramic_sphere, id: 1, xyz: [-0.035, -0.030, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: ceramic_sphere, id: 2, xyz: [0.035, -0.030, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: ceramic_sphere, id: 3, xyz: [0.035, 0.030, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: ceramic_sphere, id: 4, xyz: [-0.035, 0.025, 0.030], diameter_m: 0.0254, stem_m: 0.012}
      - {type: plane_patch, id: 10, xyz: [0.0, 0.0, 0.0], normal: [0, 0, 1], size_m: [0.20, 0.15], thickness_m: 0.01}
rig:                          # the integrated measurement unit (iGPS paper Fig. 7)
  T_ics_scanner: {xyz: [0.03, 0.0, -0.35], rpy_deg: [0.5, -0.3, 1.2]}
  T_flange_scanner: {xyz: [0.0, 0.05, 0.30], rpy_deg: [180.0, 0.0, 0.0]}
  igps_receivers:             # two i5IS sensors, two receivers each, in the ICS (m)
    - {id: 1, sensor: 1, xyz: [0.00, 0.09, 0.02]}
    - {id: 2, sensor: 1, xyz: [0.00, 0.09, 0.13]}
    - {id: 3, sensor: 2, xyz: [0.00, -0.09, 0.03]}
    - {id: 4, sensor: 2, xyz: [0.08, -0.09, 0.12]}
plan:
  survey:
    - {station: tracker_1, targets: [monuments], repeats: 3}
    - {station: tracker_1, probe: [601], probe_points: 30, smr_diameter_m: 0.0127}
  agv_stations:
    - name: board
      pose: {xyz: [3.5, -2.2, -1.5], rpy_deg: [0, 0, 90]}
      viewpoints:
        - {name: ma1, look_at: 601, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0]}
        - {name: ma2, look_at: 601, frame: artifact, direction: [0.26, 0, 0.966], up: [0, 1, 0]}
        - {name: ma3, look_at: 601, frame: artifact, direction: [-0.26, 0, 0.966], up: [1, 1, 0]}
        - {name: ma4, look_at: 601, frame: artifact, direction: [0, 0.26, 0.966], up: [1, -1, 0]}
        - {name: ma5, look_at: 601, frame: artifact, direction: [0, -0.26, 0.966], up: [1, 0, 0]}
        - {name: ma6, look_at: 601, frame: artifact, direction: [0.2, 0.2, 0.96], up: [0, 1, 0]}
        - {name: ma7, look_at: 601, frame: artifact, direction: [-0.2, 0.2, 0.96], up: [1, 1, 0]}
        - {name: ma8, look_at: 601, frame: artifact, direction: [0.2, -0.2, 0.96], up: [1, -1, 0]}
        - {name: mb1, look_at: {artifact: board, xyz: [0.0, 0.0, 0.03]}, frame: artifact, direction: [0, 0, 1], up: [0, 1, 0]}
        - {name: mb2, look_at: {artifact: board, xyz: [0.0, 0.0, 0.03]}, frame: artifact, direction: [0.26, 0, 0.966], up: [1, 1, 0]}
        - {name: mb3, look_at: {artifact: board, xyz: [0.0, 0.0, 0.03]}, frame: artifact, direction: [-0.26, 0, 0.966], up: [1, -1, 0]}
        - {name: mb4, look_at: {artifact: board, xyz: [0.0, 0.0, 0.03]}, frame: artifact, direction: [0, 0.26, 0.966], up: [1, 0, 0]}
        - {name: mb5, look_at: {artifact: board, xyz: [0.0, 0.0, 0.03]}, frame: artifact, direction: [0, -0.26, 0.966], up: [0, 1, 0]}
        - {name: mb6, look_at: {artifact: board, xyz: [0.0, 0.0, 0.03]}, frame: artifact, direction: [0.2, 0.2, 0.96], up: [1, 1, 0]}
        - {name: mb7, look_at: {artifact: board, xyz: [0.0, 0.0, 0.03]}, frame: artifact, direction: [-0.2, 0.2, 0.96], up: [1, -1, 0]}
        - {name: mb8, look_at: {artifact: board, xyz: [0.0, 0.0, 0.03]}, frame: artifact, direction: [0.2, -0.2, 0.96], up: [1, 0, 0]}
