format: lsmetro-scenario
version: 1
name: chen-ring
description: >-
  The ring gauge of Chen et al. section 4 (Fig. 11-12): a setting ring of 500.125 mm bore
  (the paper's "standard length", read here as the bore diameter) lying on a table, with 12
  reference nests for 1.5 in balls on its top face (the "reference global position points"
  of Fig. 11) that the FARO Xi measures 3 times each, and retro-reflective targets (RRTs)
  pasted on the top face for the MAXscan's self-positioning. The handheld MAXscan scans the
  bore from 6 stations around the ring (each looking down at 45 deg across the bore at the
  far wall); the diameter is fitted from the bore points, scanner only (self-positioning
  around the ring) and combined (each station tied to the tracker by its reference nests).
source: Chen, Qu, Zhang, Liang (handheld scanner + laser tracker) section 4, Fig. 11-12
world_frame: world            # = tracker_1's frame
volume: {min: [0.5, -1.5, -1.5], max: [3.5, 1.5, 0.5]}
instruments:
  tracker: faro-xi-adm
  scanner: creaform-maxscan
stations:
  tracker_1: {xyz: [0.0, 0.0, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
artifacts:
  - name: ring                # ring frame: z = the bore axis (up), origin at the top face centre
    type: ring_gauge
    kind: artifact_sphere
    id_base: 200
    pose: {xyz: [2.0, 0.3, -0.6], rpy_deg: [0.0, 0.0, 0.0]}
    elements:
      # the ring: a 60 mm thick plate with the 500.125 mm bore (the bore wall is the hole's
      # cylinder, scene.PlanePatch: inner surface of radius 250.0625 mm, 60 mm high)
      - {type: plane_patch, id: 0, xyz: [0.0, 0.0, 0.0], normal: [0, 0, 1], size_m: [0.80, 0.80], thickness_m: 0.06,
         holes: [{id: 1, uv_m: [0.0, 0.0], diameter_m: 0.500125}]}
      - {type: plane_patch, id: 2, xyz: [0.0, 0.0, -0.06], normal: [0, 0, 1], size_m: [1.2, 1.2], thickness_m: 0.0}   # the table
  - name: references          # reference global position points on the ring's top face (Fig. 11)
    type: nest_set
    kind: gcp
    id_base: 0
    pose: {xyz: [2.0, 0.3, -0.6], rpy_deg: [0.0, 0.0, 0.0]}
    elements:
      - {type: nest, id: 1, xyz: [0.31000, 0.00000, 0.025], scan_ball: true}
      - {type: nest, id: 2, xyz: [0.26847, 0.15500, 0.025], scan_ball: true}
      - {type: nest, id: 3, xyz: [0.15500, 0.26847, 0.025], scan_ball: true}
      - {type: nest, id: 4, xyz: [0.00000, 0.31000, 0.025], scan_ball: true}
      - {type: nest, id: 5, xyz: [-0.15500, 0.26847, 0.025], scan_ball: true}
      - {type: nest, id: 6, xyz: [-0.26847, 0.15500, 0.025], scan_ball: true}
      - {type: nest, id: 7, xyz: [-0.31000, 0.00000, 0.025], scan_ball: true}
      - {type: nest, id: 8, xyz: [-0.26847, -0.15500, 0.025], scan_ball: true}
      - {type: nest, id: 9, xyz: [-0.15500, -0.26847, 0.025], scan_ball: true}
      - {type: nest, id: 10, xyz: [0.00000, -0.31000, 0.025], scan_ball: true}
      - {type: nest, id: 11, xyz: [0.15500, -0.26847, 0.025], scan_ball: true}
      - {type: nest, id: 12, xyz: [0.26847, -0.15500, 0.025], scan_ball: true}
options:
  ring: {artifact: ring, hole_id: 201, diameter_mm: 500.125, height_m: 0.06}
  rrt:                        # RRTs on the top face, two circles (self-positioning, Chen Fig. 4b)
    artifact: ring
    circles: [{radius_m: 0.27, spacing_m: 0.05}, {radius_m: 0.35, spacing_m: 0.05}]
  sweep:                      # the camera footprint's path: the bore wall at mid-height
    artifact: ring
    arc: {radius_m: 0.25, z_m: -0.03, deg: [0.0, 390.0]}   # once around and 30 deg over the start
    station_half_width_deg: 60.0
plan:
  survey:
    - {station: tracker_1, targets: [references], repeats: 3}
  agv_stations:
    - name: scan1
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: ring, xyz: [0.25000, 0.00000, -0.03]}, frame: artifact, direction: [-0.70711, 0.0, 0.70711], up: [0.0, 1.0, 0.0]}
    - name: scan2
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: ring, xyz: [0.12500, 0.21651, -0.03]}, frame: artifact, direction: [-0.35356, -0.61238, 0.70711], up: [-0.86603, 0.50000, 0.0]}
    - name: scan3
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: ring, xyz: [-0.12500, 0.21651, -0.03]}, frame: artifact, direction: [0.35355, -0.61238, 0.70711], up: [-0.86603, -0.50000, 0.0]}
    - name: scan4
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: ring, xyz: [-0.25000, 0.00000, -0.03]}, frame: artifact, direction: [0.70711, 0.0, 0.70711], up: [0.0, -1.0, 0.0]}
    - name: scan5
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: ring, xyz: [-0.12500, -0.21651, -0.03]}, frame: artifact, direction: [0.35356, 0.61238, 0.70711], up: [0.86603, -0.50000, 0.0]}
    - name: scan6
      carrier: handheld
      viewpoints:
        - {look_at: {artifact: ring, xyz: [0.12500, -0.21651, -0.03]}, frame: artifact, direction: [-0.35356, 0.61238, 0.70711], up: [0.86603, 0.50000, 0.0]}
