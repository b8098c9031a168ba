# sim_clock: publishes /clock (rosgraph_msgs/Clock) faster than real time.
/**:
  ros__parameters:
    rate: 10.0            # sim seconds per wall second
    period: 0.01          # s, sim time between /clock ticks
    start_time: 0.0       # s, first tick
    end_time: 0.0         # s, last tick; 0 = run forever
    autostart: true       # start at once (lsmetro simulate starts it after discovery)
    wall_timer_hz: 100.0  # Hz (wall), how often the due ticks are published
