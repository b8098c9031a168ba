# The simulated metrology cell: sim clock and the four instrument nodes, one process each.
#   lsmetro launch config/graphs/cell.yaml [--set scenario=rlshs-mnct --set seed=3]
#   ros2 launch lsmetro_ros cell.launch.py [scenario:=rlshs-mnct seed:=3]   (full ROS 2)
# Record it from another terminal:  lsmetro run recorder --ros-args -p output:=out/cell_bag
graph: cell
parameters:                       # given to every node (the clock ignores unknown ones)
  scenario: rlshs-inspection
  seed: 0
nodes:
  - name: sim_clock
    executable: sim_clock
    parameters: [../params/sim_clock.yaml, {rate: 10.0}]
    required: true
  - name: laser_tracker
    executable: laser_tracker
    parameters: [../params/laser_tracker.yaml]
  - name: igps
    executable: igps
    parameters: [../params/igps.yaml]
  - name: scanner
    executable: scanner
    parameters: [../params/scanner.yaml, {max_points: 20000}]   # lighter clouds for a demo
  - name: agv_robot
    executable: agv_robot
    parameters: [../params/agv_robot.yaml]
