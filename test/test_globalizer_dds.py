"""The globalizer node through real DDS: good clouds out, every bad input counted, never dies.

One globalizer process per test module (start-up is the slow part); a test node in this
process publishes clouds and poses and watches /global/points and /diagnostics.
"""
import os
import subprocess
import time

import numpy as np
import pytest
from _dds import T_ICS_SCANNER, T_WORLD_TRACKER
from _dds import start_globalizer as _start
from _dds import write_files as _write_files

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip('rclpy')

from lsmetro_ros.core import globalize as G  # noqa: E402
from lsmetro_ros.core.se3 import make_transform, q_xyzw_from_R  # noqa: E402
from lsmetro_ros.io.extrinsics import Calibration, write_calibration  # noqa: E402

NS = 1_000_000_000


class Harness:
    def __init__(self):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from sensor_msgs.msg import PointCloud2

        from lsmetro_ros.nodes import _common as C

        rclpy.init()
        self.node = rclpy.create_node('globalizer_test')
        self.cloud_pub = self.node.create_publisher(PointCloud2, '/scanner/points',
                                                    C.qos_subscriber(10))
        self.pose_pub = self.node.create_publisher(PoseWithCovarianceStamped,
                                                   '/tracker/ics_pose', C.qos_subscriber(100))
        self.outputs, self.poses_out, self.diag = [], [], {}
        self.node.create_subscription(PointCloud2, '/global/points', self.outputs.append,
                                      C.qos_subscriber(10), raw=True)
        self.node.create_subscription(PoseWithCovarianceStamped, '/global/scanner_pose',
                                      self.poses_out.append, C.qos_subscriber(10))
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag,
                                      C.qos_subscriber(10))
        self.t = 100 * NS

    def _on_diag(self, msg):
        for st in msg.status:
            if 'globalizer' in st.name:
                self.diag = {kv.key: kv.value for kv in st.values}

    def spin(self, seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.02)
            if until is not None and until():
                return True
        return until() if until is not None else True

    def counter(self, key):
        return int(self.diag.get(key, 0))

    def pose(self, t_ns, *, T=None, frame='tracker_1', q=None, cov=None):
        from lsmetro_ros.io.messages import pose_to_msg

        T = make_transform(np.eye(3), [1.0, 2.0, 3.0]) if T is None else T
        msg = pose_to_msg(T, np.eye(6) * 1e-10 if cov is None else cov, frame_id=frame,
                          stamp_ns=t_ns)
        if q is not None:
            o = msg.pose.pose.orientation
            o.x, o.y, o.z, o.w = (float(v) for v in q)
        if cov is not None:
            msg.pose.covariance = np.asarray(cov, dtype=np.float64).ravel()
        self.pose_pub.publish(msg)

    def poses_around(self, t_ns):
        for dt in (-20, -10, 0, 10, 20):
            self.pose(t_ns + dt * 1_000_000)

    def cloud_msg(self, t_ns, points, *, frame='scanner'):
        from lsmetro_ros.io.messages import cloud_to_msg

        return cloud_to_msg(points, frame_id=frame, stamp_ns=t_ns)

    def next_t(self):
        self.t += NS
        return self.t

    def close(self):
        self.node.destroy_node()
        rclpy.try_shutdown()


def _points(n=1000, seed=0):
    rng = np.random.default_rng(seed)
    a = np.zeros(n, dtype=[('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('intensity', '<f4')])
    for c in 'xyz':
        a[c] = rng.uniform(-0.2, 0.2, n)
    a['intensity'] = np.arange(n)
    return a


@pytest.fixture(scope='module')
def running(tmp_path_factory):
    d = tmp_path_factory.mktemp('glob')
    calib, field = _write_files(d)
    proc = _start(calib, field)
    h = Harness()
    try:
        ok = h.spin(30, until=lambda: h.cloud_pub.get_subscription_count() > 0 and
                    h.node.count_publishers('/global/points') > 0 and bool(h.diag))
        if not ok:
            proc.terminate()
            pytest.fail(f'globalizer did not come up: {proc.communicate(timeout=10)}')
        yield h, proc, d, calib, field
    finally:
        h.close()
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


def _send_good(h, *, n=1000):
    t = h.next_t()
    h.poses_around(t)
    h.spin(0.1)
    pts = _points(n)
    before = len(h.outputs)
    h.cloud_pub.publish(h.cloud_msg(t, pts))
    assert h.spin(10, until=lambda: len(h.outputs) > before), 'no output for a good cloud'
    return t, pts, h.outputs[-1]


def _xyz(raw):
    hd = G.parse_pointcloud2_cdr(raw)
    data = np.frombuffer(raw, dtype=np.uint8)[hd.data_offset:hd.data_offset + hd.data_nbytes]
    a = np.ndarray((hd.n_points, 3), dtype='<f8', buffer=data, strides=(hd.point_step, 8))
    return hd, a


def test_good_cloud_is_globalized(running):
    h, proc, *_ = running
    t, pts, raw = _send_good(h)
    hd, xyz = _xyz(raw)
    assert hd.frame_id == 'world' and hd.stamp_ns == t and hd.n_points == len(pts)
    p = np.stack([pts['x'], pts['y'], pts['z']], 1).astype(np.float64)
    expected = p + T_WORLD_TRACKER[:3, 3] + [1.0, 2.0, 3.0] + T_ICS_SCANNER[:3, 3]
    np.testing.assert_allclose(xyz, expected, atol=1e-9)
    assert h.spin(5, until=lambda: any(m.header.stamp.sec == t // NS for m in h.poses_out))
    assert proc.poll() is None


def _expect_drop(h, proc, reason, publish):
    before_out = len(h.outputs)
    before = h.counter(f'dropped_{reason}')
    publish()
    assert h.spin(10, until=lambda: h.counter(f'dropped_{reason}') > before), \
        f'{reason} not counted: {h.diag}'
    h.spin(0.3)
    assert len(h.outputs) == before_out, f'{reason}: something was published'
    assert proc.poll() is None, f'globalizer died on {reason}'


def _bad_cloud_cases(h):
    from sensor_msgs.msg import PointField

    pts = _points(100)

    def mutated(fn, frame='scanner'):
        def pub():
            t = h.next_t()
            h.poses_around(t)
            msg = h.cloud_msg(t, pts, frame=frame)
            fn(msg)
            h.cloud_pub.publish(msg)
        return pub

    def no_z(m):
        m.fields = [f for f in m.fields if f.name != 'z']

    def step(m):
        m.point_step = 8
        m.row_step = 8 * m.width

    def length(m):
        m.data = bytes(m.data)[:-16]

    def big(m):
        m.is_bigendian = True

    def nan(m):
        a = np.frombuffer(bytes(m.data), dtype='<f4').copy()
        a[5] = np.nan
        m.data = a.tobytes()

    def xyz_int(m):
        m.fields = [PointField(name=f.name, offset=f.offset, datatype=5 if f.name == 'x'
                               else f.datatype, count=1) for f in m.fields]
    return [('no_xyz', mutated(no_z)), ('bad_point_step', mutated(step)),
            ('bad_data_length', mutated(length)), ('big_endian', mutated(big)),
            ('nonfinite', mutated(nan)), ('bad_xyz_type', mutated(xyz_int)),
            ('wrong_frame', mutated(lambda m: None, frame='tracker_1'))]


def test_bad_clouds_are_counted_and_nothing_published(running):
    h, proc, *_ = running
    for reason, publish in _bad_cloud_cases(h):
        _expect_drop(h, proc, reason, publish)
    _send_good(h)   # still alive and working


def test_bad_poses_are_counted(running):
    h, proc, *_ = running
    T = make_transform(np.eye(3), [1.0, 2.0, 3.0])
    q = q_xyzw_from_R(T[:3, :3])
    bad_cov = np.eye(6)
    bad_cov[2, 2] = -1e-3
    t = h.next_t()
    h.pose(t)
    h.spin(0.2)
    cases = [
        ('pose_non_unit_quaternion', lambda: h.pose(h.next_t(), q=q * 1.1)),
        ('pose_bad_covariance', lambda: h.pose(h.next_t(), cov=bad_cov)),
        ('pose_duplicate_stamp', lambda: (h.pose(h.t + 1), h.pose(h.t + 1))),
        ('pose_out_of_order', lambda: h.pose(h.t - NS // 2)),
        ('pose_unknown_frame', lambda: h.pose(h.next_t(), frame='tracker_9')),
    ]
    for reason, publish in cases:
        _expect_drop(h, proc, reason, publish)
    _send_good(h)


def test_stopped_pose_stream_publishes_nothing_stale(running):
    h, proc, *_ = running
    t = h.next_t()
    h.poses_around(t)
    h.spin(0.2)
    # a cloud after the last pose: waits max_wait_s (0.5 s) for a pose that never comes
    _expect_drop(h, proc, 'no_pose', lambda: h.cloud_pub.publish(
        h.cloud_msg(t + 100_000_000, _points(50))))
    # a cloud between poses 200 ms apart (max_pose_gap_s 0.1): gap
    t = h.next_t()
    h.pose(t)
    h.pose(t + 200_000_000)
    _expect_drop(h, proc, 'pose_gap', lambda: h.cloud_pub.publish(
        h.cloud_msg(t + 100_000_000, _points(50))))


def test_reload_on_file_replacement_and_parameter_change(running):
    h, proc, d, calib, _field = running
    _, _, raw = _send_good(h)
    z0 = _xyz(raw)[1][:, 2].copy()
    # replace the calibration file atomically with a new one: applied, whole
    new_calib = d / 'calib_new.yaml'
    write_calibration(new_calib, Calibration(make_transform(np.eye(3), [0, 0, 0.3]),
                                             np.eye(6) * 1e-12, method='test'))
    os.replace(new_calib, calib)
    before = h.counter('reloads')
    assert h.spin(10, until=lambda: h.counter('reloads') > before)
    _, _, raw = _send_good(h)
    np.testing.assert_allclose(_xyz(raw)[1][:, 2] - z0, 0.2, atol=1e-6)
    # an invalid replacement is refused; the previous extrinsics stay in force
    calib.write_text('format: lsmetro-calibration\nversion: 1\nT_ics_scanner: [[1, 2]]\n')
    before = h.counter('reload_failed')
    assert h.spin(10, until=lambda: h.counter('reload_failed') > before)
    _, _, raw = _send_good(h)
    np.testing.assert_allclose(_xyz(raw)[1][:, 2] - z0, 0.2, atol=1e-6)
    # a parameter change to a missing file is refused with the file named
    from rcl_interfaces.msg import Parameter as P
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    cli = h.node.create_client(SetParameters, '/globalizer/set_parameters')
    assert cli.wait_for_service(timeout_sec=10)
    req = SetParameters.Request(parameters=[P(name='calibration_file', value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value=str(d / 'missing.yaml')))])
    fut = cli.call_async(req)
    assert h.spin(10, until=fut.done)
    res = fut.result().results[0]
    assert not res.successful and 'missing.yaml' in res.reason and 'no such file' in res.reason
    # ... and a parameter change to a good file is applied
    good = d / 'calib_param.yaml'
    write_calibration(good, Calibration(make_transform(np.eye(3), [0, 0, 0.0]),
                                        np.eye(6) * 1e-12, method='test'))
    req.parameters[0].value.string_value = str(good)
    fut = cli.call_async(req)
    assert h.spin(10, until=fut.done) and fut.result().results[0].successful
    _, _, raw = _send_good(h)
    np.testing.assert_allclose(_xyz(raw)[1][:, 2] - z0, -0.1, atol=1e-6)
    assert proc.poll() is None


@pytest.mark.parametrize('which, problem', [('calib', 'no such file'),
                                            ('field', "key 'stations'")])
def test_refuses_to_start_naming_the_file(tmp_path, which, problem):
    calib, field = _write_files(tmp_path)
    if which == 'calib':
        calib = tmp_path / 'nope.yaml'
    else:
        field.write_text('format: lsmetro-field\nversion: 1\nstations: {}\n')
    proc = _start(calib, field)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail('the globalizer started with a bad file')
    assert proc.returncode == 1
    bad = calib if which == 'calib' else field
    assert str(bad) in err and problem in err
