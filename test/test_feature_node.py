"""feature_node through real DDS: world clouds with a sphere in, fused centres out."""
import time

import numpy as np
import pytest

from lsmetro_ros.core import se3
from lsmetro_ros.core.feature_map import fit_cloud_features

pytestmark = pytest.mark.ros

R_BALL = 0.00635


def sphere_cap(rng, centre, n=4000, sigma=10e-6, toward=(0, 0, 1)):
    """Points on the visible cap of a ball (world frame), with noise along the normal."""
    d = rng.normal(size=(n * 3, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = d[d @ np.asarray(toward, float) > 0.2][:n]
    return centre + d * (R_BALL + rng.normal(0, sigma, (len(d), 1)))


def test_fit_cloud_features_finds_the_sphere():
    rng = np.random.default_rng(0)
    c = np.array([4.0, -1.0, 0.8])
    fits = fit_cloud_features(sphere_cap(rng, c), sphere_radius=R_BALL, detect_holes=False)
    assert len(fits) == 1 and fits[0].kind == 'sphere'
    assert np.linalg.norm(fits[0].centre - c) < 20e-6


def test_feature_node_fuses_over_dds():
    import rclpy
    from geometry_msgs.msg import PoseWithCovarianceStamped  # noqa: F401
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import PointCloud2

    from lsmetro_ros.io.messages import cloud_from_msg, cloud_to_msg, pose_to_msg
    from lsmetro_ros.io.pointcloud2 import points_to_structured
    from lsmetro_ros.nodes import _common as C
    from lsmetro_ros.nodes.feature_node import FeatureNode

    rng = np.random.default_rng(1)
    centre = np.array([4.0, -1.0, 0.8])
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = FeatureNode(context=ctx, parameter_overrides=[
            Parameter('use_sim_time', value=False), Parameter('sphere_radius_m', value=R_BALL),
            Parameter('scanner_sigma_m', value=10e-6)])
        io = Node('feature_test_io', context=ctx)
        got = []
        io.create_subscription(PointCloud2, '/features/spheres', got.append,
                               C.qos_subscriber(10, transient_local=True))
        pub_c = io.create_publisher(PointCloud2, '/global/points', C.qos_measurements(50))
        from geometry_msgs.msg import PoseWithCovarianceStamped as PWC
        pub_p = io.create_publisher(PWC, '/global/scanner_pose', C.qos_measurements(50))
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(io)
        t0 = time.monotonic()
        while pub_c.get_subscription_count() < 1 or pub_p.get_subscription_count() < 1:
            ex.spin_once(timeout_sec=0.05)
            assert time.monotonic() - t0 < 20, 'discovery'
        T = se3.pose_from_xi([3.9, -1.0, 1.0, 0.1, 0.0, 0.2])
        cov6 = np.diag([1e-11] * 3 + [1e-11] * 3)
        for k in range(4):
            stamp = 1_000_000_000 * (k + 1)
            pub_p.publish(pose_to_msg(T, cov6, frame_id='world', stamp_ns=stamp))
            pts = sphere_cap(rng, centre)
            pub_c.publish(cloud_to_msg(points_to_structured(pts), frame_id='world',
                                       stamp_ns=stamp))
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60:
            ex.spin_once(timeout_sec=0.05)
            if got and int(cloud_from_msg(got[-1])['n_obs'][0]) == 4:
                break
        arr = cloud_from_msg(got[-1])
        assert arr.shape == (1,) and int(arr['n_obs'][0]) == 4
        c = np.array([arr['x'][0], arr['y'][0], arr['z'][0]])
        assert np.linalg.norm(c - centre) < 15e-6
        assert arr['cov_xx'][0] > 0
    finally:
        rclpy.try_shutdown(context=ctx)
        ctx.destroy()      # the participant too: no transient-local history left behind
