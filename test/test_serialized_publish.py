"""nodes/_serialized: the buffer handed to rcl arrives byte for byte, from bytes, bytearray
and numpy buffers alike; the in-place take gives the same bytes as rclpy's raw take (as a
memoryview that outlives the next take); the rclpy fallback gives the same message; on
rclpy/rcl/rcutils versions other than the tested ones the nodes take the fallback, say so
in one log line, and still relay every message byte for byte."""
import numpy as np
import pytest
from _dds import spin_until as _spin_until

pytestmark = pytest.mark.ros

pytest.importorskip('rclpy')


def test_serialized_publish_arrives_byte_for_byte(monkeypatch):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import PointCloud2

    from lsmetro_ros.bench.globalizer import cloud_cdr, make_cloud
    from lsmetro_ros.nodes import _common as C
    from lsmetro_ros.nodes import _serialized as S

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = Node('serialized_publish_test', context=ctx)
        got, in_place = [], []
        node.create_subscription(PointCloud2, '/test/serialized', got.append,
                                 C.qos_subscriber(10), raw=True)
        S.take_in_place(node.create_subscription(PointCloud2, '/test/serialized',
                                                 in_place.append, C.qos_subscriber(10),
                                                 raw=True))
        pub = node.create_publisher(PointCloud2, '/test/serialized', C.qos_subscriber(10))
        ex = S.serialized_take_executor(context=ctx)
        assert isinstance(ex, SingleThreadedExecutor)
        ex.add_node(node)
        assert _spin_until(ex, lambda: pub.get_subscription_count() >= 2)
        assert S.fast_path(), S._STATE['error']
        msgs = [cloud_cdr(make_cloud(n, seed=n), stamp_ns=n * 1000 + 7) for n in (1, 5000, 70_000)]
        sent = [bytes(msgs[0]), msgs[1], np.frombuffer(msgs[2], dtype=np.uint8)]
        for m in sent:
            S.publish_serialized(pub, m)
        assert _spin_until(ex, lambda: len(got) == 3 and len(in_place) == 3)
        for m, g, v in zip(sent, got, in_place, strict=True):
            assert isinstance(g, bytes) and isinstance(v, memoryview)
            assert bytes(g) == bytes(m) == bytes(v)
        assert deserialize_message(got[1], PointCloud2).width == 5000
        # the rclpy path (LSMETRO_FAST_PUBLISH=0) gives the same bytes
        monkeypatch.setattr(S, '_STATE', {'tried': False, 'lib': None, 'alloc': None,
                                          'error': ''})
        monkeypatch.setenv('LSMETRO_FAST_PUBLISH', '0')
        assert not S.fast_path()
        S.publish_serialized(pub, msgs[1])
        assert _spin_until(ex, lambda: len(got) == 4)
        assert bytes(got[3]) == bytes(msgs[1])
    finally:
        rclpy.try_shutdown(context=ctx)
        ctx.destroy()


def test_the_tested_versions_are_the_installed_ones():
    from lsmetro_ros.nodes import _serialized as S

    got = S.installed_versions()
    assert all(got[k] in v for k, v in S.TESTED_VERSIONS.items()), got


def test_untested_versions_fall_back_to_rclpy_and_the_relay_still_works(monkeypatch, capfd):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import PointCloud2

    from lsmetro_ros.bench.globalizer import cloud_cdr, make_cloud
    from lsmetro_ros.nodes import _common as C
    from lsmetro_ros.nodes import _serialized as S
    from lsmetro_ros.nodes.relay import RelayNode

    monkeypatch.delenv('LSMETRO_FAST_PUBLISH', raising=False)
    monkeypatch.setattr(S, '_STATE', {'tried': False, 'lib': None, 'alloc': None, 'error': ''})
    monkeypatch.setattr(S, 'installed_versions',
                        lambda: {'rclpy': '99.0.0', 'rcl': '10.1.3', 'rcutils': '6.9.8'})
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        ex = S.serialized_take_executor(context=ctx)
        assert type(ex) is SingleThreadedExecutor          # rclpy's own take
        assert not S.fast_path()
        assert 'untested rclpy 99.0.0' in S._STATE['error']
        relay = RelayNode(context=ctx, parameter_overrides=[
            Parameter('input_topic', value='/fallback/in'),
            Parameter('output_topic', value='/fallback/out')])
        io = Node('fallback_io', context=ctx)
        got = []
        io.create_subscription(PointCloud2, '/fallback/out', got.append, C.qos_subscriber(10),
                               raw=True)
        pub = io.create_publisher(PointCloud2, '/fallback/in', C.qos_subscriber(10))
        ex.add_node(relay)
        ex.add_node(io)
        assert _spin_until(ex, lambda: pub.get_subscription_count() >= 1
                           and relay.pub.get_subscription_count() >= 1)
        msgs = [cloud_cdr(make_cloud(n, seed=n), stamp_ns=n + 7) for n in (3, 4000)]
        for m in msgs:
            S.publish_serialized(pub, m)
        assert _spin_until(ex, lambda: len(got) == 2)
        assert [bytes(g) for g in got] == [bytes(m) for m in msgs]
        assert relay.count == 2
    finally:
        rclpy.try_shutdown(context=ctx)
        ctx.destroy()
    lines = [ln for ln in capfd.readouterr().err.splitlines() if 'fast path off' in ln]
    assert len(lines) == 1 and 'untested rclpy 99.0.0' in lines[0], lines
