# relay: republishes a topic's bytes unchanged (the transport's own cost, for the benchmark).
/**:
  ros__parameters:
    input_topic: /scanner/points
    output_topic: /relay/points
    msg_type: sensor_msgs/msg/PointCloud2
    depth: 10
