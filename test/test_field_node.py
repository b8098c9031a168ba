"""field_builder through real DDS: from a bag and from live measurements, latched results."""
from pathlib import Path

import numpy as np
import pytest
from _dds import spin_until

pytestmark = pytest.mark.ros

GOLDEN = Path(__file__).resolve().parents[1] / 'bags' / 'rlshs-field'


def _spin_until(ex, cond, timeout=90.0):
    assert spin_until(ex, cond, timeout), 'timed out'


def _subscribe(io, got):
    from geometry_msgs.msg import PoseArray
    from sensor_msgs.msg import PointCloud2
    from visualization_msgs.msg import MarkerArray

    from lsmetro_ros.nodes import _common as C

    latched = C.qos_subscriber(10, transient_local=True)
    for topic, typ in (('/field/gcps', PointCloud2), ('/field/stations', PoseArray),
                       ('/field/markers', MarkerArray)):
        io.create_subscription(typ, topic, lambda m, t=topic: got.setdefault(t, m), latched)


@pytest.mark.skipif(not GOLDEN.exists(), reason='golden bag not present')
def test_field_builder_from_a_bag_publishes_latched(tmp_path):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from lsmetro_ros.io.extrinsics import read_field
    from lsmetro_ros.io.messages import cloud_from_msg
    from lsmetro_ros.nodes.field_builder import FieldBuilder

    out = tmp_path / 'field.yaml'
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = FieldBuilder(context=ctx, parameter_overrides=[
            Parameter('use_sim_time', value=False), Parameter('bag', value=str(GOLDEN)),
            Parameter('field_file', value=str(out)),
            Parameter('report_file', value=str(tmp_path / 'r.json')),
            Parameter('scenario', value='rlshs-field')])
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        _spin_until(ex, lambda: node.report is not None or node.failed is not None)
        assert node.failed is None, node.failed
        # a late subscriber still gets the field (transient local)
        io = Node('field_test_io', context=ctx)
        got = {}
        _subscribe(io, got)
        ex.add_node(io)
        _spin_until(ex, lambda: len(got) == 3, timeout=30)
        arr = cloud_from_msg(got['/field/gcps'])
        fld = read_field(out)
        assert arr.size == 40 == len(fld.gcps)
        np.testing.assert_allclose(arr['x'], [fld.gcps[i][0][0] for i in sorted(fld.gcps)])
        assert len(got['/field/stations'].poses) == 4
        assert len(got['/field/markers'].markers) == 44
        assert (tmp_path / 'r.json').exists()
    finally:
        rclpy.try_shutdown(context=ctx)
        ctx.destroy()      # the participant too: no transient-local history left behind


def test_field_builder_live_builds_when_the_survey_is_complete(tmp_path):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import PointCloud2

    from lsmetro_ros.core.network_synth import make_network, to_rows
    from lsmetro_ros.io.messages import cloud_to_msg
    from lsmetro_ros.nodes import _common as C
    from lsmetro_ros.nodes.field_builder import FieldBuilder

    net = make_network(stations=3, gcps=16, seed=4)
    rows = to_rows(net)
    dt = np.dtype([(k, np.asarray(v).dtype) for k, v in rows.items()])
    arr = np.zeros(len(rows['x']), dtype=dt)
    for k, v in rows.items():
        arr[k] = v
    out = tmp_path / 'live.yaml'
    ctx = Context()
    rclpy.init(context=ctx)
    node = io = None
    try:
        node = FieldBuilder(context=ctx, parameter_overrides=[
            Parameter('use_sim_time', value=False), Parameter('field_file', value=str(out)),
            Parameter('expected_measurements', value=int(arr.size))])
        io = Node('field_live_io', context=ctx)
        pub = io.create_publisher(PointCloud2, '/tracker/measurements', C.qos_measurements())
        got = {}
        _subscribe(io, got)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(io)
        _spin_until(ex, lambda: pub.get_subscription_count() >= 1, timeout=20)
        for k in range(1, 4):
            part = arr[arr['station'] == k]
            pub.publish(cloud_to_msg(part, frame_id=f'tracker_{k}', stamp_ns=k * 10 ** 9))
        _spin_until(ex, lambda: node.report is not None or node.failed is not None)
        assert node.failed is None, node.failed
        _spin_until(ex, lambda: len(got) == 3, timeout=30)
        assert out.exists() and len(got['/field/stations'].poses) == 3
    finally:
        # destroy the publisher's participant, not only shut the context down: its
        # transient-local history otherwise lives on in this worker process and reaches a
        # later test's recorder on the same domain (3 extra /tracker/measurements)
        for n in (io, node):
            if n is not None:
                n.destroy_node()
        rclpy.try_shutdown(context=ctx)
        ctx.destroy()
