format: lsmetro-calibration
version: 1
parent_frame: ics
child_frame: scanner
T_ics_scanner:
- [0.9997669787286091, -0.020987304263449927, -0.0050518614017584776, 0.03]
- [0.020942132809846914, 0.9997416579925497, -0.008834271202704535, 0.0]
- [0.00523596383141958, 0.008726415877184503, 0.9999482158335474, -0.35]
- [0.0, 0.0, 0.0, 1.0]
covariance:
- [1.0e-18, 0.0, 0.0, 0.0, 0.0, 0.0]
- [0.0, 1.0e-18, 0.0, 0.0, 0.0, 0.0]
- [0.0, 0.0, 1.0e-18, 0.0, 0.0, 0.0]
- [0.0, 0.0, 0.0, 1.0e-18, 0.0, 0.0]
- [0.0, 0.0, 0.0, 0.0, 1.0e-18, 0.0]
- [0.0, 0.0, 0.0, 0.0, 0.0, 1.0e-18]
covariance_order: x y z rx ry rz (REP 103), parent-frame perturbation, m and rad
method: truth
residuals: {}
provenance:
  method: truth
  software: lsmetro_ros 0.1.0
  time_utc: '2026-12-14T23:10:52+00:00'
  inputs: {}
  scenario: igps-cal
  seed: 0
  bag_mcap_sha256: {igps-cal.mcap: 07e7d0ec3cdcefe6967e24ea326bf4b671778dd11bfdb56d66809e3d3d5630f4}
