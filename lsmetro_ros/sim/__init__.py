"""Seeded, deterministic simulation of the metrology cell (scene and instruments). No rclpy."""
