format: lsmetro-scenario
version: 1
name: chen-lengths
description: >-
  Length standards of Chen et al. section 3: nests A..F glued to a concrete wall for 1.5 in
  balls, with the paper's standard values AB 127.7948, AC 329.9191, AD 487.4985,
  AE 1015.1636, AF 2211.4268 mm (Table 1), and reference nests (points 1, 2, 3, ... of
  Fig. 7) in two rows along the wall for the station-to-station transfer. The FARO Xi (ADM)
  tracker measures every nest 3 times; the handheld scanner (MAXscan) scans the balls from
  7 overlapping stations along the wall (AC/AD over 2 stations, AE/AF over 5 and more).
source: Chen, Qu, Zhang, Liang (handheld scanner + laser tracker) sections 2.1, 3.1-3.3, Table 1, Fig. 5-10
world_frame: world            # = tracker_1's frame
volume: {min: [-2.0, -1.0, -1.5], max: [3.0, 3.5, 1.0]}
instruments:
  tracker: faro-xi-adm
  scanner: creaform-maxscan
stations:
  tracker_1: {xyz: [0.0, 0.0, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
artifacts:
  - name: lengths             # A..F; the standard values are their certificate distances
    type: length_standard
    kind: gcp
    id_base: 0
    calibration_sigma_m: 2.0e-6
    pose: {xyz: [-1.0, 3.0, -0.2], rpy_deg: [90.0, 0.0, 0.0]}   # wall frame: x along, y up, z out
    elements:
      - {type: nest, id: 1, xyz: [0.0, 0.0, 0.025], scan_ball: true}   # A
      - {type: nest, id: 2, xyz: [0.1106735, 0.0638974, 0.025], scan_ball: true}   # B: AB = 127.7948 mm
      - {type: nest, id: 3, xyz: [0.3227096, -0.0685940, 0.025], scan_ball: true}  # C: AC = 329.9191 mm
      - {type: nest, id: 4, xyz: [0.4827542, 0.0678467, 0.025], scan_ball: true}   # D: AD = 487.4985 mm
      - {type: nest, id: 5, xyz: [1.0126907, -0.0708142, 0.025], scan_ball: true}  # E: AE = 1015.1636 mm
      - {type: nest, id: 6, xyz: [2.2100797, 0.0771777, 0.025], scan_ball: true}   # F: AF = 2211.4268 mm
  - name: references          # reference global position points (Chen Fig. 7), not certified
    type: nest_set
    kind: gcp
    id_base: 0
    pose: {xyz: [-1.0, 3.0, -0.2], rpy_deg: [90.0, 0.0, 0.0]}
    elements:
      - {type: plane_patch, id: 100, xyz: [1.1, 0.0, 0.0], normal: [0, 0, 1], size_m: [3.2, 1.0], thickness_m: 0.1}
      - {type: nest, id: 101, xyz: [0.050, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 102, xyz: [0.050, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 103, xyz: [0.200, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 104, xyz: [0.200, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 105, xyz: [0.350, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 106, xyz: [0.350, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 107, xyz: [0.500, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 108, xyz: [0.500, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 109, xyz: [0.650, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 110, xyz: [0.650, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 111, xyz: [0.800, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 112, xyz: [0.800, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 113, xyz: [0.950, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 114, xyz: [0.950, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 115, xyz: [1.100, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 116, xyz: [1.100, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 117, xyz: [1.250, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 118, xyz: [1.250, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 119, xyz: [1.400, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 120, xyz: [1.400, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 121, xyz: [1.550, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 122, xyz: [1.550, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 123, xyz: [1.700, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 124, xyz: [1.700, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 125, xyz: [1.850, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 126, xyz: [1.850, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 127, xyz: [2.000, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 128, xyz: [2.000, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 129, xyz: [2.150, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 130, xyz: [2.150, 0.200, 0.025], scan_ball: true}
      - {type: nest, id: 131, xyz: [2.300, -0.200, 0.025], scan_ball: true}
      - {type: nest, id: 132, xyz: [2.300, 0.200, 0.025], scan_ball: true}
plan:
  survey:
    - {station: tracker_1, targets: [lengths, references], repeats: 3}
  agv_stations:
    - name: scan1
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: references, xyz: [0.1, 0.0, 0.0]}, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0], offset_m: 0.025}
    - name: scan2
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: references, xyz: [0.45, 0.0, 0.0]}, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0], offset_m: 0.025}
    - name: scan3
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: references, xyz: [0.8, 0.0, 0.0]}, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0], offset_m: 0.025}
    - name: scan4
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: references, xyz: [1.15, 0.0, 0.0]}, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0], offset_m: 0.025}
    - name: scan5
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: references, xyz: [1.5, 0.0, 0.0]}, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0], offset_m: 0.025}
    - name: scan6
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: references, xyz: [1.85, 0.0, 0.0]}, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0], offset_m: 0.025}
    - name: scan7
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: references, xyz: [2.2, 0.0, 0.0]}, frame: artifact, direction: [0, 0, 1], up: [1, 0, 0], offset_m: 0.025}
options:
  rrt:                        # RRTs pasted on the wall for the MAXscan's self-positioning (Chen Fig. 4b)
    artifact: references
    grid: {x: [-0.15, 2.45], y: [-0.35, 0.35], spacing_m: 0.05}
  sweep:                      # the camera footprint's path along the wall (artifact frame)
    artifact: references
    line: {x: [-0.05, 2.30], y: 0.0}
    station_half_width_m: 0.35   # one station scanned on its own: its 0.7 m wide view
