format: lsmetro-calibration
version: 1
parent_frame: ics
child_frame: scanner
T_ics_scanner:
- [0.003119599806629038, 0.0024339037036871605, -0.9999921720742654, 0.2142349]
- [0.06655671982294846, 0.9977791608181417, 0.002636149360848211, 0.11093797]
- [0.9977777664106645, -0.0665644225529245, 0.0029506790302641483, 0.00773651]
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
  time_utc: '2026-12-14T23:10:28+00:00'
  inputs: {}
  scenario: rlshs-field
  seed: 0
  bag_mcap_sha256: {rlshs-field.mcap: 4c8677a8904c0868a5fdcd5180219cb0f82e644367b80c59dee2617fc4d43f8a}
