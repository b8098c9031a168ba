# Shared base of the iGPS cell of `lsmetro demo --scenario igps` (not a scenario by itself:
# names starting with _ are bases for `extends`). The site of igps-cal (the iGPS paper
# section 4: 4 transmitters over ~10 x 10 x 5 m, 4 monuments, the Gocator 3210 with two i5IS
# sensors on the robot, world = the frame of tracker station 1) with T_world_igps pinned
# here, because the AGV poses of igps-field / igps-inspection / igps-sse are given in world
# from igps-frame positions through this transform (the comment beside each pose).
format: lsmetro-scenario
version: 1
extends: igps-cal
name: _igps-cell
source: Han et al. iGPS globalization (Sensors 2024, 24, 6114) sections 2, 4; igps-cal
igps:
  T_world_igps: {xyz: [-3.1, -4.4, -1.5], rpy_deg: [0.02, -0.01, -15.0]}
