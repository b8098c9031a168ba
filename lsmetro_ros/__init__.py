"""lsmetro_ros: large-scale metrology on ROS 2.

Layers (DESIGN.md): ``core`` (numpy/scipy/open3d) <- ``sim`` and ``io`` <- ``nodes``
(rclpy), ``cli``.  Conventions are in ``docs/conventions.md``.
"""
__version__ = '0.1.0'
