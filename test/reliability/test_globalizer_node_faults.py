"""The globalizer node under faults, in this process (rclpy): sim time without /clock (wall
timers, health WARN), /clock jumping back (reset), a future pose, the drop-ratio health
rules; and a short 5x overload through DDS whose drops are all accounted for."""
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from lsmetro_ros.io.extrinsics import (  # noqa: E402
    Calibration,
    Field,
    Station,
    write_calibration,
    write_field,
)

pytestmark = pytest.mark.ros
NS = 1_000_000_000


@pytest.fixture
def node_rig(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from rosgraph_msgs.msg import Clock

    from lsmetro_ros.nodes import _common as C
    from lsmetro_ros.nodes.globalizer import GlobalizerNode

    calib, field = tmp_path / 'c.yaml', tmp_path / 'f.yaml'
    write_calibration(calib, Calibration(np.eye(4), np.eye(6) * 1e-12, method='test'))
    write_field(field, Field({'tracker_1': Station('tracker_1', np.eye(4), np.eye(6) * 1e-12)},
                             method='test'))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = []

    def make(**params):
        over = [Parameter('calibration_file', value=str(calib)),
                Parameter('field_file', value=str(field)),
                Parameter('diagnostics_period_s', value=0.1),
                Parameter('reload_check_period_s', value=0.0)]
        over += [Parameter(k, value=v) for k, v in params.items()]
        g = GlobalizerNode(context=ctx, parameter_overrides=over)
        t = rclpy.create_node('fault_test', context=ctx)
        nodes.extend([g, t])
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(g)
        ex.add_node(t)
        rig = type('Rig', (), {})()
        rig.g, rig.t, rig.ex, rig.status = g, t, ex, []
        t.create_subscription(DiagnosticArray, '/diagnostics',
                              lambda m: rig.status.extend(s for s in m.status
                                                          if 'globalizer' in s.name), 10)
        rig.clock = t.create_publisher(Clock, '/clock', C.qos_clock(10))
        rig.pose = t.create_publisher(PoseWithCovarianceStamped, '/tracker/ics_pose',
                                      C.qos_subscriber(100))

        def spin(seconds, until=lambda: False):
            end = time.monotonic() + seconds
            while time.monotonic() < end and not until():
                ex.spin_once(timeout_sec=0.02)
            return until()
        rig.spin = spin
        spin(1.0, until=lambda: rig.clock.get_subscription_count() > 0
             and rig.pose.get_subscription_count() > 0)
        return rig

    yield make
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _clock(sec):
    from rosgraph_msgs.msg import Clock

    m = Clock()
    m.clock.sec, m.clock.nanosec = int(sec), int(round((sec % 1) * 1e9))
    return m


def test_sim_time_without_clock_still_publishes_diagnostics_warn(node_rig):
    """use_sim_time (the default) and no /clock: diagnostics come (wall timer), WARN."""
    rig = node_rig(clock_timeout_s=0.3)
    assert rig.g.get_parameter('use_sim_time').value
    assert rig.spin(5, until=lambda: any(_level(s) == 1 and 'no /clock yet' in s.message
                                         for s in rig.status)), \
        [(s.level, s.message) for s in rig.status]
    rig.status.clear()
    ok = False
    for k in range(100):                      # a running clock: OK
        rig.clock.publish(_clock(5.0 + 0.05 * k))
        if rig.spin(0.05, until=lambda: any(_level(s) == 0 for s in rig.status)):
            ok = True
            break
    assert ok, [(s.level, s.message) for s in rig.status]
    rig.status.clear()                        # ... and stops: WARN again, with how long
    assert rig.spin(5, until=lambda: any(_level(s) == 1 and 'no /clock for' in s.message
                                         for s in rig.status))


def _level(status):
    return status.level[0] if isinstance(status.level, bytes) else int(status.level)


def test_pending_cloud_expires_without_clock(node_rig):
    """A cloud waiting for its pose is dropped after max_wait_s of wall time, /clock or not."""
    from lsmetro_ros.core.cdr import FieldInfo, build_pointcloud2_cdr

    rig = node_rig(max_wait_s=0.2)
    msg, data = build_pointcloud2_cdr(stamp_ns=5 * NS, frame_id='scanner', n_points=3,
                                      point_step=12, fields=[FieldInfo('x', 0, 7),
                                                             FieldInfo('y', 4, 7),
                                                             FieldInfo('z', 8, 7)])
    data[:] = 0
    rig.g.core.add_cloud(bytes(msg), t_arrival=time.monotonic())
    assert rig.spin(3, until=lambda: rig.g.core.counters.get('dropped_no_pose', 0) == 1)


def test_a_pose_ahead_of_a_lagging_fast_clock_is_not_future(node_rig):
    """At a sim rate of ~50 the last /clock received trails valid poses by a second or two
    (the demo lost a cloud to that): the lead check extrapolates the clock at its rate and
    allows 0.5 s of wall lag; an hour ahead is still refused."""
    from lsmetro_ros.io.messages import pose_to_msg

    rig = node_rig()
    for k in range(4):                       # 1 s of sim time every 20 ms of wall time
        rig.clock.publish(_clock(100.0 + k))
        assert rig.spin(3, until=lambda k=k: rig.g.core.clock_ns == (100 + k) * NS)
        time.sleep(0.02)
    assert rig.g._clock_rate > 5, rig.g._clock_rate
    for t in (103.0, 103.8, 104.6):          # up to 1.6 s ahead of the last /clock
        rig.pose.publish(pose_to_msg(np.eye(4), np.eye(6) * 1e-10, frame_id='tracker_1',
                                     stamp_ns=int(t * NS)))
    assert rig.spin(3, until=lambda: len(rig.g.core.poses) == 3)
    c = rig.g.core.counters
    assert c.get('dropped_pose_future', 0) == 0
    rig.pose.publish(pose_to_msg(np.eye(4), np.eye(6) * 1e-10, frame_id='tracker_1',
                                 stamp_ns=3700 * NS))          # an hour ahead
    assert rig.spin(3, until=lambda: c.get('dropped_pose_future', 0) == 1)


def test_clock_jump_back_resets_and_future_pose_is_rejected(node_rig):
    from lsmetro_ros.io.messages import pose_to_msg

    rig = node_rig()
    rig.clock.publish(_clock(100.0))
    assert rig.spin(3, until=lambda: rig.g.core.clock_ns == 100 * NS)
    for t in (99.98, 99.99, 100.0):
        rig.pose.publish(pose_to_msg(np.eye(4), np.eye(6) * 1e-10, frame_id='tracker_1',
                                     stamp_ns=int(t * NS)))
    rig.pose.publish(pose_to_msg(np.eye(4), np.eye(6) * 1e-10, frame_id='tracker_1',
                                 stamp_ns=3700 * NS))          # an hour ahead of /clock
    c = rig.g.core.counters
    assert rig.spin(3, until=lambda: c.get('dropped_pose_future', 0) == 1)
    assert rig.spin(3, until=lambda: len(rig.g.core.poses) == 3)
    rig.clock.publish(_clock(20.0))                            # /clock goes back 80 s
    assert rig.spin(3, until=lambda: c.get('resets', 0) == 1)
    assert len(rig.g.core.poses) == 0
    assert rig.g.get_clock().now().nanoseconds <= 100 * NS


def test_health_rules(node_rig):
    rig = node_rig(use_sim_time=False, health_window_s=10.0, drop_warn_ratio=0.01,
                   drop_error_ratio=0.2)
    g, c = rig.g, rig.g.core.counters
    g._health_samples.clear()
    assert g.health(0.0) == (0, 'running')
    c['published'] += 99
    c['dropped_lost'] = 1
    assert g.health(1.0)[0] == 0                              # 1 % is not above 1 %
    c['dropped_lost'] += 2
    level, msg = g.health(2.0)
    assert level == 1 and '3 of 102 clouds dropped' in msg
    c['dropped_no_pose'] = 100                                # 103 of 202: ERROR
    assert g.health(3.0)[0] == 2
    c['dropped_pose_out_of_order'] = 10**6                    # poses are not clouds
    assert g.health(4.0)[0] == 2
    c['published'] += 1000                                    # clean traffic: the drops
    assert g.health(20.0)[0] == 0                             # leave the 10 s window


def test_message_lost_event_counts_drops_without_announcements(node_rig):
    """The QoS message-lost event: a drop (dds_lost) while no /scanner/info announces the
    scans, a diagnostic only once announcements count the same clouds as lost."""
    rig = node_rig(use_sim_time=False)
    g, c = rig.g, rig.g.core.counters
    event = type('Info', (), {'total_count': 3, 'total_count_change': 3})()
    g._on_message_lost(event)
    assert c['dropped_dds_lost'] == 3 and g.core.cloud_drops() == 3
    g.core.set_exposure(5 * NS, 0, t_arrival=time.monotonic())
    g._on_message_lost(event)
    assert c['dropped_dds_lost'] == 3 and c['dds_lost'] == 3


def test_health_parameters_are_range_checked(node_rig):
    rig = node_rig(use_sim_time=False)
    for name, bad in (('drop_warn_ratio', 1.5), ('health_window_s', 0.0),
                      ('clock_timeout_s', -1.0), ('max_pose_lead_s', -0.1)):
        r = rig.g.set_parameters([Parameter(name, value=bad)])[0]
        assert not r.successful and name in r.reason


def _overload_args():
    import argparse

    return argparse.Namespace(points=50_000, uncertainty='none', compute_threads=None,
                              precision='float64', timeout=40.0)


FAST = {'node_params': {'max_wait_s': 0.5}, 'idle': 1.5}    # lost counted after 1 s


def test_overload_drops_are_accounted_short(tmp_path):
    """Reduced form: one run, 40 clouds sent back to back (far beyond what the node takes:
    it must drop), every one globalized or counted."""
    from lsmetro_ros.bench import globalizer as B

    res = B._dds_run('globalizer', _overload_args(), tmp_path, B.transport_env('default'),
                     rate=1000.0, clouds=40, linger=2.0, **FAST)
    acc = B.accounting(int(res['published']), res['diagnostics'])
    assert acc['sent'] == 40 and acc['counted_drops'] > 0, acc
    assert abs(acc['unaccounted']) <= 0.01 * acc['sent'], acc


@pytest.mark.slow      # two DDS runs: about a minute on a loaded machine
def test_overload_5x_drops_are_accounted(tmp_path):
    """5x the sustainable rate through DDS (publisher -> globalizer node -> subscriber): at
    most 1 % of the clouds sent are neither globalized nor counted dropped."""
    from lsmetro_ros.bench import globalizer as B

    args, env, fast = _overload_args(), B.transport_env('default'), FAST
    (tmp_path / 'over').mkdir()
    first = B._stats(B._dds_run('globalizer', args, tmp_path, env, rate=10.0, clouds=3,
                                **fast), 50_000, 0)
    per_cloud_ms = float(first['transform_ms']) + float(first['publish_ms'])
    rate = 5 * 1000.0 / per_cloud_ms
    res = B._dds_run('globalizer', args, tmp_path / 'over', env, rate=rate, clouds=80,
                     linger=2.5, **fast)
    acc = B.accounting(int(res['published']), res['diagnostics'])
    assert acc['sent'] == 80 and acc['counted_drops'] > 0, acc     # it was an overload
    assert abs(acc['unaccounted']) <= 0.01 * acc['sent'], acc
