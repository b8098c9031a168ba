# Shared base of the RLSHS scenarios (not a scenario by itself: names starting with _ are
# bases for `extends`). The site of RLSHS section 5.3: a 14 x 6 x 3 m volume, world = the
# frame of tracker station 1 (the paper's GCS), 5 MDCC bars, 4 tracker stations; the scanner
# rig of section 5.2 (ICS nests of Table 3, T_ics_scanner after the paper's calibrated matrix).
format: lsmetro-scenario
version: 1
name: _rlshs-site
source: RLSHS (Sensors 2025, 25, 7518) sections 5.1-5.3
world_frame: world            # = tracker_1's frame (datum station1)
volume: {min: [-2.0, -3.2, -1.3], max: [12.0, 2.8, 1.7]}   # 14 x 6 x 3 m, tracker_1 head at 0
instruments:
  tracker: leica-at960-mr
stations:                     # true poses of the tracker stations in world
  tracker_1: {xyz: [0.0, 0.0, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
  tracker_2: {xyz: [9.6, -2.4, 0.05], rpy_deg: [0.012, -0.018, 151.0]}
  tracker_3: {xyz: [9.2, 2.3, -0.12], rpy_deg: [-0.015, 0.009, -138.0]}
  tracker_4: {xyz: [3.6, -2.9, 0.21], rpy_deg: [0.021, 0.006, 76.0]}
designs:
  mdcc:                       # RLSHS Fig. 9, 13: ~1000 mm carbon fibre, 8 x 1.5 in SMNs,
    type: mdcc                # four-point non-coplanar layout, CMM-calibrated (Zeiss PRISMO)
    kind: gcp
    calibration_sigma_m: 1.0e-6   # +-2 um at k = 2 on every calibrated distance (section 5.1)
    elements:                 # certificate coordinates in the bar frame (m)
      - {type: nest, id: 1, xyz: [0.000000, 0.000000, 0.000000], ball_diameter_m: 0.0381}
      - {type: nest, id: 2, xyz: [0.141237, 0.051118, 0.030412], ball_diameter_m: 0.0381}
      - {type: nest, id: 3, xyz: [0.287954, -0.040266, 0.079833], ball_diameter_m: 0.0381}
      - {type: nest, id: 4, xyz: [0.429581, 0.060742, 0.020157], ball_diameter_m: 0.0381}
      - {type: nest, id: 5, xyz: [0.571092, -0.049871, 0.070644], ball_diameter_m: 0.0381}
      - {type: nest, id: 6, xyz: [0.712466, 0.040529, 0.010288], ball_diameter_m: 0.0381}
      - {type: nest, id: 7, xyz: [0.858713, -0.060334, 0.060079], ball_diameter_m: 0.0381}
      - {type: nest, id: 8, xyz: [1.000518, 0.000376, 0.039805], ball_diameter_m: 0.0381}
artifacts:                    # 5 MDCCs through the volume; elevation difference ~3 m
  - {name: mdcc_1, design: mdcc, id_base: 1000, pose: {xyz: [1.2, 1.8, -1.22], rpy_deg: [0, 0, 172]}}
  - {name: mdcc_2, design: mdcc, id_base: 2000, pose: {xyz: [5.2, -2.5, -0.35], rpy_deg: [0, 0, -18]}}
  - {name: mdcc_3, design: mdcc, id_base: 3000, pose: {xyz: [6.3, 2.2, 0.55], rpy_deg: [0, 5, 165]}}
  - {name: mdcc_4, design: mdcc, id_base: 4000, pose: {xyz: [9.0, -0.4, 1.55], rpy_deg: [0, 8, 95]}}
  - {name: mdcc_5, design: mdcc, id_base: 5000, pose: {xyz: [3.3, -0.6, -0.9], rpy_deg: [0, -55, 40]}}
rig:                          # the scanner and its ICS nests (RLSHS section 5.2, Table 3)
  # T_ics_scanner after the paper's calibrated H_S^I (translation 214.235, 110.938, 7.737 mm);
  # the extracted text lost the matrix's signs: these give a proper rotation with the scanner
  # looking away from its nests.
  T_ics_scanner:
    orthonormalize: true      # the paper prints 5 decimals
    matrix:
      - [0.00312, 0.00243, -0.99999, 0.21423490]
      - [0.06656, 0.99777, 0.00264, 0.11093797]
      - [0.99777, -0.06656, 0.00295, 0.00773651]
      - [0.0, 0.0, 0.0, 1.0]
  T_flange_scanner: {xyz: [0.0, 0.05, 0.25], rpy_deg: [180.0, 0.0, 0.0]}
  calibration_sigma_m: 1.0e-6   # CMM calibration of the nest positions on the scanner
  id_base: 9000
  ics_nests:                  # Table 3 points relative to their centroid (m), 0.5 in SMRs
    - {id: 1, xyz: [-0.021582, -0.003866, 0.049539]}
    - {id: 2, xyz: [-0.012207, -0.016884, 0.008681]}
    - {id: 3, xyz: [0.017069, -0.026752, -0.046045]}
    - {id: 4, xyz: [0.016721, 0.047503, -0.012174]}
plan:
  timing: {start_s: 1.0, station_change_s: 60.0, agv_drive_s: 20.0, robot_move_s: 3.0,
           settle_s: 1.0, dwell_s: 6.0, scan_repeat_s: 1.5}
