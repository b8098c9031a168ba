# recorder: records topics to a rosbag2 directory with MCAP storage (raw CDR bytes).
/**:
  ros__parameters:
    use_sim_time: true
    output: bag                 # bag directory to create (must not exist)
    # topics: ['/clock']        # topics to record; unset or empty = every topic discovered
    exclude: ['/rosout', '/parameter_events']
    timestamp: header           # 'header' (header.stamp / clock value) or 'receive'
    compression: zstd           # MCAP chunk compression: zstd or none
    depth: 10000                # subscription queue depth (messages): 10x the publishers'
    discovery_period: 0.5       # s (wall), how often new topics are looked for
    flush_period_s: 1.0         # s (wall): at most this much is lost if the recorder dies
    drain_timeout_s: 10.0       # s (wall): the drain after a signal waits for announced messages
