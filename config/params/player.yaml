# player: replays a bag onto its topics with the recorded timing (docs/globalizer.md).
/**:
  ros__parameters:
    bag: ''                   # required: rosbag2 directory (MCAP)
    rate: 1.0                 # replay speed factor
    start_offset: 0.0         # s of bag time skipped
    loop: false               # replay forever (stamps shifted by the bag's duration per lap)
    # topics: [/scanner/points, /tracker/ics_pose]   # only these (default: every topic)
    publish_clock: true       # publish /clock with the bag time
    clock_period: 0.01        # s (wall) between /clock messages
    start_delay: 1.0          # s before the first message
    wait_timeout: 30.0        # s, waiting for the subscribers named in wait_for_subscribers
    depth: 100
    exit_on_end: true
