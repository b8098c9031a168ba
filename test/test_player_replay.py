"""player (bag -> DDS with the recorded timing, /clock, rate, offset, loop) and the offline
``lsmetro globalize``; the live path player -> globalizer gives the offline bytes."""
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from lsmetro_ros.core import globalize as G
from lsmetro_ros.core.se3 import pose_from_xi
from lsmetro_ros.io.extrinsics import (
    Calibration,
    Field,
    Station,
    write_calibration,
    write_field,
)

pytestmark = pytest.mark.ros

NS = 1_000_000_000
T0 = 5 * NS
T_WORLD_TRACKER = pose_from_xi([12.0, -1.0, 0.5, 0.0, 0.0, 0.7])
T_ICS_SCANNER = pose_from_xi([0.01, 0.02, 0.15, 0.1, -0.05, 0.02])


def _T_tracker_ics(t_ns):
    s = (t_ns - T0) / NS
    return pose_from_xi([3.0 + 0.001 * s, 1.0, 0.4, 0.0, 0.2, 0.1])


def _cloud(n, seed):
    rng = np.random.default_rng(seed)
    a = np.zeros(n, dtype=[('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('intensity', '<f4')])
    for c in 'xyz':
        a[c] = rng.uniform(-0.2, 0.2, n)
    a['intensity'] = rng.uniform(0, 1, n)
    return a


def make_bag(d):
    """A 2 s bag: poses at 100 Hz, 4 clouds (one malformed), /scanner/info, /clock."""
    from lsmetro_ros.bench.globalizer import cloud_cdr
    from lsmetro_ros.io.bag import BagWriter, typestore

    ts = typestore()
    Clock = ts.types['rosgraph_msgs/msg/Clock']
    Time = ts.types['builtin_interfaces/msg/Time']
    String = ts.types['std_msgs/msg/String']
    bag = d / 'in_bag'
    events = []
    for k in range(201):
        t = T0 + k * 10_000_000
        events.append((t, '/tracker/ics_pose', G.pose_with_covariance_cdr(
            stamp_ns=t, frame_id='tracker_1', T=_T_tracker_ics(t),
            covariance=np.eye(6) * 1e-10)))
        if k % 10 == 0:
            events.append((t, '/clock', ts.serialize_cdr(
                Clock(clock=Time(sec=t // NS, nanosec=t % NS)), 'rosgraph_msgs/msg/Clock')))
    clouds = {}
    for j, k in enumerate((45, 95, 145, 170)):
        t = T0 + k * 10_000_000
        pts = _cloud(500 + j, j)
        raw = bytearray(cloud_cdr(pts, stamp_ns=t))
        if j == 3:
            raw = bytearray(cloud_cdr(pts, stamp_ns=t, frame_id='wrong'))
        else:
            clouds[t] = pts
        events.append((t, '/scanner/points', bytes(raw)))
        events.append((t, '/scanner/info', ts.serialize_cdr(String(data=json.dumps(
            {'scan_id': j, 'stamp_ns': t, 'exposure_ns': 40_000_000})), 'std_msgs/msg/String')))
    events.sort(key=lambda e: e[0])
    with BagWriter(bag) as w:
        w.add_topic('/tracker/ics_pose', 'geometry_msgs/msg/PoseWithCovarianceStamped')
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        w.add_topic('/scanner/points', 'sensor_msgs/msg/PointCloud2')
        w.add_topic('/scanner/info', 'std_msgs/msg/String')
        for t, topic, data in events:
            w.write_raw(topic, t, data)
    calib, field = d / 'calib.yaml', d / 'field.yaml'
    write_calibration(calib, Calibration(T_ICS_SCANNER, np.eye(6) * 1e-12, method='test'))
    write_field(field, Field({'tracker_1': Station('tracker_1', T_WORLD_TRACKER,
                                                   np.eye(6) * 1e-12)}, method='test'))
    return bag, calib, field, clouds


@pytest.fixture(scope='module')
def bagset(tmp_path_factory):
    return make_bag(tmp_path_factory.mktemp('player'))


def _xyz(raw):
    h = G.parse_pointcloud2_cdr(raw)
    data = np.frombuffer(raw, dtype=np.uint8)[h.data_offset:h.data_offset + h.data_nbytes]
    return h, np.ndarray((h.n_points, 3), dtype='<f8', buffer=data, strides=(h.point_step, 8))


def test_pose_cdr_matches_rclpy():
    pytest.importorskip('rclpy')
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from rclpy.serialization import deserialize_message, serialize_message

    from lsmetro_ros.io.messages import pose_from_msg, pose_to_msg

    T = pose_from_xi([1, 2, 3, 0.1, 0.2, 0.3])
    cov = np.diag(np.arange(1, 7) * 1e-9)
    for frame in ('world', 'tracker_12', 'ab'):
        ours = G.pose_with_covariance_cdr(stamp_ns=7 * NS + 5, frame_id=frame, T=T,
                                          covariance=cov)
        theirs = serialize_message(pose_to_msg(T, cov, frame_id=frame, stamp_ns=7 * NS + 5))
        assert len(ours) == len(theirs)      # (rclpy leaves its padding bytes uninitialised)
        m = deserialize_message(ours, PoseWithCovarianceStamped)
        assert m.header.frame_id == frame and m.header.stamp.nanosec == 5
        T2, cov2 = pose_from_msg(m)
        np.testing.assert_allclose(T2, T, atol=1e-15)
        np.testing.assert_array_equal(cov2, cov)


def test_offline_globalize_writes_global_bag(bagset, tmp_path):
    from lsmetro_ros.cli import main
    from lsmetro_ros.io.bag import read_raw

    bag, calib, field, clouds = bagset
    out = tmp_path / 'out'
    assert main(['globalize', str(bag), '--calib', str(calib), '--field', str(field),
                 '--out', str(out), '--uncertainty', 'sigma', '--scanner-sigma', '1e-5']) == 0
    rep = json.loads((out / 'globalize.json').read_text())
    assert rep['counters']['published'] == 3 and rep['counters']['dropped_wrong_frame'] == 1
    got = {}
    for _topic, _, t_ns, data in read_raw(out, ['/global/points']):
        got[t_ns] = data
    assert sorted(got) == sorted(clouds)
    for t, pts in clouds.items():
        h, xyz = _xyz(got[t])
        assert h.frame_id == 'world' and [f.name for f in h.fields][:3] == ['x', 'y', 'z']
        assert 'sigma_x' in [f.name for f in h.fields]
        p = np.stack([pts['x'], pts['y'], pts['z']], 1).astype(np.float64)
        T = T_WORLD_TRACKER @ _T_tracker_ics(t) @ T_ICS_SCANNER
        np.testing.assert_allclose(xyz, p @ T[:3, :3].T + T[:3, 3], atol=1e-9)
    # a bad input names the problem
    assert main(['globalize', str(bag), '--calib', str(tmp_path / 'none.yaml'), '--field',
                 str(field), '--out', str(tmp_path / 'o2')]) == 1


def _stop(procs):
    """Stop the node processes; the cleanup of a passed test must not fail it (a node's
    own shutdown is tested in test_ros_launch and test_node_shutdown)."""
    for p in procs:
        if p is not None and p.poll() is None:
            p.terminate()
    for p in procs:
        if p is None:
            continue
        try:
            p.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.communicate()


def _run_player(bag, *params, timeout=60):
    cmd = [sys.executable, '-m', 'lsmetro_ros.nodes.player', '--ros-args',
           '-p', f'bag:={bag}', '-p', 'start_delay:=0.5',
           '-p', 'wait_for_subscribers:=["/scanner/points", "/tracker/ics_pose"]', *params]
    return subprocess.Popen(cmd, env=dict(os.environ), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


class _Listener:
    def __init__(self, topics):
        import rclpy
        from rosgraph_msgs.msg import Clock

        from lsmetro_ros.io.bag import typestore
        from lsmetro_ros.io.messages import message_class
        from lsmetro_ros.nodes import _common as C

        self.rclpy = rclpy
        rclpy.init()
        self.node = rclpy.create_node('player_test')
        self.got = {t: [] for t in topics}
        self.clock = []
        ts = typestore()
        for t, typ in topics.items():
            self.node.create_subscription(
                message_class(typ), t, lambda raw, t=t: self.got[t].append(
                    (time.monotonic(), raw)), C.qos_subscriber(5000), raw=True)
        self.node.create_subscription(Clock, '/clock', lambda m: self.clock.append(
            m.clock.sec * NS + m.clock.nanosec), C.qos_clock(5000))
        del ts

    def spin(self, seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.rclpy.spin_once(self.node, timeout_sec=0.02)
            if until is not None and until():
                return True
        return until() if until is not None else True

    def close(self):
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def _stamp(raw):
    import struct

    s, n = struct.unpack_from('<iI', raw, 4)
    return s * NS + n


def test_player_timing_rate_offset_loop(bagset):
    pytest.importorskip('rclpy')
    bag, *_ = bagset
    topics = {'/tracker/ics_pose': 'geometry_msgs/msg/PoseWithCovarianceStamped',
              '/scanner/points': 'sensor_msgs/msg/PointCloud2'}
    lis = _Listener(topics)
    procs = []
    try:
        # rate 2: the 2 s bag in ~1 s, every message, in order, /clock follows the bag time
        procs.append(_run_player(bag, '-p', 'rate:=2.0'))
        assert lis.spin(40, until=lambda: len(lis.got['/tracker/ics_pose']) >= 201)
        lis.spin(0.5)
        poses = lis.got['/tracker/ics_pose']
        stamps = [_stamp(r) for _, r in poses]
        assert stamps == sorted(stamps) and len(stamps) == 201
        span = poses[-1][0] - poses[0][0]
        assert 0.8 <= span <= 3.0, span       # 2 s of bag at rate 2 (loaded machine: slack)
        assert len(lis.got['/scanner/points']) == 4
        assert lis.clock and min(lis.clock) >= T0 and max(lis.clock) >= T0 + 19 * NS // 10
        assert procs[0].wait(timeout=30) == 0     # exits at the end
        # start offset 1.5 s, looping at rate 4: only the last 0.5 s, lap after lap
        for v in lis.got.values():
            v.clear()
        procs.append(_run_player(bag, '-p', 'rate:=4.0', '-p', 'start_offset:=1.5',
                                 '-p', 'loop:=true'))
        assert lis.spin(40, until=lambda: len(lis.got['/tracker/ics_pose']) >= 120)
        stamps = [_stamp(r) for _, r in lis.got['/tracker/ics_pose']]
        assert min(stamps) == T0 + 150 * 10_000_000
        assert stamps == sorted(stamps) and max(stamps) > T0 + 2 * NS   # shifted laps
        assert procs[1].poll() is None
    finally:
        _stop(procs)
        lis.close()


def test_live_replay_through_globalizer_equals_offline(bagset, tmp_path):
    pytest.importorskip('rclpy')
    from lsmetro_ros.cli import main
    from lsmetro_ros.io.bag import read_raw

    bag, calib, field, _clouds = bagset
    out = tmp_path / 'offline'
    assert main(['globalize', str(bag), '--calib', str(calib), '--field', str(field),
                 '--out', str(out)]) == 0
    offline = {t: d for _, _, t, d in read_raw(out, ['/global/points'])}
    lis = _Listener({'/global/points': 'sensor_msgs/msg/PointCloud2'})
    glob = subprocess.Popen(
        [sys.executable, '-m', 'lsmetro_ros.nodes.globalizer', '--ros-args',
         '-p', f'calibration_file:={calib}', '-p', f'field_file:={field}'],
        env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    player = None
    try:
        assert lis.spin(30, until=lambda: lis.node.count_publishers('/global/points') > 0)
        player = _run_player(bag, '-p', 'rate:=2.0')
        assert lis.spin(40, until=lambda: len(lis.got['/global/points']) >= 3), \
            f'got {len(lis.got["/global/points"])} clouds'
        live = {_stamp(r): r for _, r in lis.got['/global/points']}
        assert sorted(live) == sorted(offline)
        for t in live:   # the same core, byte for byte (DDS pads a message to 4 bytes)
            a, b = bytes(live[t]), bytes(offline[t])
            assert a[:len(b)] == b and not any(a[len(b):]) and len(a) - len(b) < 4
    finally:
        _stop([player, glob])
        lis.close()


def test_restamp_shifts_header_and_scanner_info():
    from lsmetro_ros.io.bag import typestore
    from lsmetro_ros.nodes.player import _restamp

    ts = typestore()
    raw = G.pose_with_covariance_cdr(stamp_ns=5 * NS, frame_id='tracker_1', T=np.eye(4),
                                     covariance=np.eye(6))
    shifted = _restamp('geometry_msgs/msg/PoseWithCovarianceStamped', raw, 3 * NS + 7)
    assert G.parse_pose_cdr(shifted)[0] == 8 * NS + 7 and shifted[12:] == raw[12:]
    info = ts.serialize_cdr(ts.types['std_msgs/msg/String'](
        data=json.dumps({'stamp_ns': 5 * NS, 'exposure_ns': 1})), 'std_msgs/msg/String')
    d = json.loads(ts.deserialize_cdr(_restamp('std_msgs/msg/String', bytes(info), NS),
                                      'std_msgs/msg/String').data)
    assert d == {'stamp_ns': 6 * NS, 'exposure_ns': 1}
