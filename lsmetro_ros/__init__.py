"""lsmetro_ros: large-scale metrology on ROS 2.

Layers (docs/architecture.md, enforced by import-linter): ``core`` (numpy/scipy/open3d) <-
``io`` <- ``sim`` <- ``pipeline``/``verify``/``reproduce``/``report`` <- ``nodes`` (rclpy) <-
``bench`` <- ``cli``.  Frames, ``T_a_b``, units, covariance order and time:
``docs/conventions.md``.
"""
__version__ = '0.1.0'
