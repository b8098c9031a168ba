"""rclpy nodes, one per file, each a thin adapter around core/sim/io."""
