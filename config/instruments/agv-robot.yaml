format: lsmetro-instrument
version: 1
type: agv_robot
model: industrial robot on an omnidirectional AGV (RLSHS Fig. 10)
source: >-
  Issue 2 and RLSHS section 2.1: robot repeatability about 0.03 mm and absolute accuracy about
  0.3 mm (typical 20 kg class industrial robot data sheet values; the RLSHS paper does not
  name the model). AGV placement and odometry are centimetre-class (assumption). Read as
  MPE = 2 sigma per axis.
coverage_k: 2
robot:
  model: 6-axis industrial robot
  repeatability_m: 3.0e-5
  absolute_accuracy_m: 3.0e-4
  absolute_accuracy_deg: 0.02
agv:
  placement_mpe_m: 0.01
  placement_mpe_deg: 0.5
  odometry_mpe_m: 0.02
  odometry_mpe_deg: 0.5
settling:                   # damped vibration after each move
  amplitude_m: 5.0e-5
  frequency_hz: 4.0
  time_constant_s: 0.2
rates:
  odom_hz: 5.0
  flange_hz: 10.0
  moving_hz: 2.0
