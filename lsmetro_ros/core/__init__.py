"""Pure numerical core: numpy/scipy (open3d for point-cloud steps). Never imports rclpy."""
