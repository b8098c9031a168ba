format: lsmetro-field
version: 1
world_frame: world
datum: station1
method: truth
covariance_order: x y z rx ry rz (REP 103), parent-frame perturbation, m and rad
stations:
  tracker_1:
    T_world_tracker_1:
    - [1.0, 0.0, 0.0, 0.0]
    - [0.0, 1.0, 0.0, 0.0]
    - [0.0, 0.0, 1.0, 0.0]
    - [0.0, 0.0, 0.0, 1.0]
    covariance:
    - [1.0e-18, 0.0, 0.0, 0.0, 0.0, 0.0]
    - [0.0, 1.0e-18, 0.0, 0.0, 0.0, 0.0]
    - [0.0, 0.0, 1.0e-18, 0.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0, 1.0e-18, 0.0, 0.0]
    - [0.0, 0.0, 0.0, 0.0, 1.0e-18, 0.0]
    - [0.0, 0.0, 0.0, 0.0, 0.0, 1.0e-18]
  igps:
    T_world_igps:
    - [0.9659258115771769, 0.258818970486798, -0.00025893073710459485, -3.1]
    - [-0.2588190411604813, 0.96592578320966, -0.00029199927107093, -4.4]
    - [0.0001745329243133368, 0.00034906583799351997, 0.9999999238456468, -1.5]
    - [0.0, 0.0, 0.0, 1.0]
    covariance:
    - [1.0e-18, 0.0, 0.0, 0.0, 0.0, 0.0]
    - [0.0, 1.0e-18, 0.0, 0.0, 0.0, 0.0]
    - [0.0, 0.0, 1.0e-18, 0.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0, 1.0e-18, 0.0, 0.0]
    - [0.0, 0.0, 0.0, 0.0, 1.0e-18, 0.0]
    - [0.0, 0.0, 0.0, 0.0, 0.0, 1.0e-18]
gcps: []
variance_factor: null
residuals: {}
provenance:
  method: truth
  software: lsmetro_ros 0.1.0
  time_utc: '2026-12-14T23:10:52+00:00'
  inputs: {}
  scenario: igps-cal
  seed: 0
  bag_mcap_sha256: {igps-cal.mcap: 07e7d0ec3cdcefe6967e24ea326bf4b671778dd11bfdb56d66809e3d3d5630f4}
