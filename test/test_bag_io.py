"""io/messages.py and io/bag.py: message <-> numpy round trips, MCAP bags read two ways."""
import numpy as np
import pytest

from lsmetro_ros.core.se3 import boxplus
from lsmetro_ros.errors import FileFormatError, InputError
from lsmetro_ros.io import bag as B
from lsmetro_ros.io import messages as M

serialization = pytest.importorskip('rclpy.serialization')


def _measurement_cloud(n, rng):
    dt = np.dtype([('x', 'f8'), ('y', 'f8'), ('z', 'f8'), ('cov_xx', 'f8'),
                   ('target_id', 'u4'), ('station', 'u4'), ('kind', 'u1')])
    a = np.zeros(n, dtype=dt)
    for k in ('x', 'y', 'z', 'cov_xx'):
        a[k] = rng.normal(size=n) * 7.0
    a['target_id'] = rng.integers(0, 2**32 - 1, size=n)
    a['station'] = 3
    a['kind'] = rng.integers(0, 5, size=n)
    return a


def test_pointcloud2_float64_round_trip_exact():
    rng = np.random.default_rng(0)
    a = _measurement_cloud(17, rng)
    msg = M.cloud_to_msg(a, frame_id='tracker_3', stamp_ns=12_345_678_901)
    assert msg.header.frame_id == 'tracker_3'
    assert M.stamp_to_ns(msg.header.stamp) == 12_345_678_901
    assert msg.point_step == a.dtype.itemsize and msg.width == 17
    back = M.cloud_from_msg(msg)
    assert back.dtype.names == a.dtype.names
    for k in a.dtype.names:
        np.testing.assert_array_equal(back[k], a[k])
    # through CDR and the rosbags type store as well
    raw = serialization.serialize_message(msg)
    rb = B.typestore().deserialize_cdr(raw, M.POINTCLOUD2)
    back2 = M.cloud_from_msg(rb)
    for k in a.dtype.names:
        np.testing.assert_array_equal(back2[k], a[k])


def test_pointcloud2_padded_layout_round_trip():
    # x y z float32 at 0/4/8, intensity at 16, point_step 32 (PCL-style padding)
    dt = np.dtype({'names': ['x', 'y', 'z', 'intensity'], 'formats': ['f4'] * 4,
                   'offsets': [0, 4, 8, 16], 'itemsize': 32})
    a = np.zeros(9, dtype=dt)
    a['x'], a['y'], a['z'], a['intensity'] = np.arange(9), -np.arange(9), 0.5, 7
    msg = M.cloud_to_msg(a, frame_id='scanner', stamp_ns=0)
    assert msg.point_step == 32 and [f.offset for f in msg.fields] == [0, 4, 8, 16]
    back = M.cloud_from_msg(msg)
    assert back.dtype.itemsize == 32
    for k in dt.names:
        np.testing.assert_array_equal(back[k], a[k])


def test_pointcloud2_bad_inputs():
    with pytest.raises(InputError, match='points'):
        M.cloud_to_msg(np.zeros((3, 3)), frame_id='scanner', stamp_ns=0)
    msg = M.cloud_to_msg(_measurement_cloud(4, np.random.default_rng(1)), frame_id='a',
                         stamp_ns=0)
    msg.width = 5
    with pytest.raises(InputError, match='data'):
        M.cloud_from_msg(msg)
    with pytest.raises(InputError, match='t_ns'):
        M.ns_to_stamp(-1)


def test_pose_with_covariance_round_trip():
    rng = np.random.default_rng(2)
    for _ in range(20):
        T = boxplus(np.eye(4), rng.normal(size=6) * [3, 3, 3, 2, 2, 2])
        A = rng.normal(size=(6, 6))
        cov = A @ A.T * 1e-9
        msg = M.pose_to_msg(T, cov, frame_id='tracker_1', stamp_ns=99)
        T2, cov2 = M.pose_from_msg(msg)
        np.testing.assert_allclose(T2, T, atol=1e-12)
        np.testing.assert_array_equal(cov2, cov)
        rb = B.typestore().deserialize_cdr(serialization.serialize_message(msg), M.POSE_COV)
        T3, cov3 = M.pose_from_msg(rb)
        np.testing.assert_allclose(T3, T, atol=1e-12)
        np.testing.assert_array_equal(cov3, cov)
    with pytest.raises(InputError, match='covariance'):
        M.pose_to_msg(np.eye(4), np.eye(5), frame_id='a', stamp_ns=0)


def test_fast_quaternion_matches_se3():
    from lsmetro_ros.core.se3 import R_from_q_xyzw, exp_so3, q_xyzw_from_R

    rng = np.random.default_rng(7)
    rots = [exp_so3(rng.normal(size=3) * s) for s in (1e-9, 0.1, 1.0, 3.0) for _ in range(50)]
    rots += [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0]),
             np.eye(3)]
    for R in rots:
        q = M.fast_q_xyzw_from_R(R)
        np.testing.assert_allclose(q, q_xyzw_from_R(R), atol=1e-12)
        np.testing.assert_allclose(M.fast_R_from_q_xyzw(*q), R_from_q_xyzw(q), atol=1e-12)
        np.testing.assert_allclose(M.fast_R_from_q_xyzw(*q), R, atol=1e-12)
    with pytest.raises(InputError, match='unit quaternion'):
        M.fast_R_from_q_xyzw(0.0, 0.0, 0.0, 1.1)


def test_payload_forms_round_trip():
    T = boxplus(np.eye(4), [1, 2, 3, 0.1, 0.2, 0.3])
    cases = [
        (M.ODOMETRY, {'frame_id': 'world', 'child_frame_id': 'agv', 'T': T,
                      'covariance': np.eye(6) * 1e-4, 'twist': np.arange(6.0)}),
        (M.STRING, {'scan_id': 3, 'stamp_ns': 10, 'viewpoint': [1, 2]}),
        (M.BOOL, {'data': True}),
        (M.CLOCK, 1_000_000_007),
    ]
    for msgtype, payload in cases:
        msg = M.payload_to_msg(msgtype, payload, stamp_ns=5)
        assert M.message_type_name(msg) == msgtype
        back = M.payload_from_msg(msgtype, msg)
        if msgtype == M.ODOMETRY:
            np.testing.assert_allclose(back['T'], T, atol=1e-12)
            np.testing.assert_array_equal(back['twist'], payload['twist'])
            assert back['child_frame_id'] == 'agv'
        else:
            assert back == payload
    with pytest.raises(InputError, match='msgtype'):
        M.payload_to_msg('std_msgs/msg/Nope', 1, stamp_ns=0)


def test_cloud_payload_forms():
    rng = np.random.default_rng(6)
    a = _measurement_cloud(6, rng)
    columns = {name: a[name].copy() for name in a.dtype.names}
    for payload in ({'frame_id': 'tracker_3', 'cloud': a}, {'frame_id': 'tracker_3', 'points': a},
                    {'frame_id': 'tracker_3', 'scan_id': 4, **columns}):
        assert M.infer_msgtype('/sim/truth/x', payload) == M.POINTCLOUD2
        msg = M.payload_to_msg(M.POINTCLOUD2, payload, stamp_ns=1)
        back = M.payload_from_msg(M.POINTCLOUD2, msg)
        assert back['frame_id'] == 'tracker_3'
        for name in a.dtype.names:
            np.testing.assert_array_equal(back[name], a[name])
            np.testing.assert_array_equal(back['cloud'][name], a[name])
    with pytest.raises(InputError, match='rows'):
        M.cloud_of_payload({'x': np.zeros(3), 'y': np.zeros(3), 'z': np.zeros(2)})
    with pytest.raises(InputError, match='columns x, y, z'):
        M.cloud_of_payload({'frame_id': 'a', 'x': np.zeros(3)})


def _write_sample_bag(path, rng):
    msgs = []
    for k in range(30):
        t_ns = 1_000_000 * k
        msgs.append(('/clock', t_ns, M.payload_to_msg(M.CLOCK, t_ns, stamp_ns=0)))
        if k % 3 == 0:
            msgs.append(('/tracker/measurements', t_ns,
                         M.cloud_to_msg(_measurement_cloud(5, rng), frame_id='tracker_1',
                                        stamp_ns=t_ns)))
        if k % 5 == 0:
            msgs.append(('/tracker/ics_pose', t_ns,
                         M.pose_to_msg(np.eye(4), np.eye(6) * k, frame_id='tracker_1',
                                       stamp_ns=t_ns)))
    written = []
    with B.BagWriter(path) as w:
        for topic, t_ns, msg in msgs:
            w.add_topic(topic, M.message_type_name(msg))
            raw = bytes(serialization.serialize_message(msg))
            w.write_raw(topic, t_ns, raw)
            written.append((topic, t_ns, raw))
    return written


def test_mcap_bag_read_by_rosbags_and_mcap_identical_bytes(tmp_path):
    bag_dir = tmp_path / 'bag'
    written = _write_sample_bag(bag_dir, np.random.default_rng(3))
    assert (bag_dir / 'metadata.yaml').exists()
    assert len(list(bag_dir.glob('*.mcap'))) == 1
    meta = (bag_dir / 'metadata.yaml').read_text()
    assert 'storage_identifier: mcap' in meta
    via_rosbags = [(t, ts, d) for t, _ty, ts, d in B.read_raw(bag_dir)]
    via_mcap = list(B.read_raw_mcap(bag_dir))
    key = lambda m: (m[1], m[0])  # noqa: E731  (log time, then topic)
    assert sorted(via_rosbags, key=key) == sorted(written, key=key)
    assert sorted(via_mcap, key=key) == sorted(written, key=key)
    info = B.bag_info(bag_dir)
    assert info['topics'] == {
        '/clock': {'type': M.CLOCK, 'count': 30},
        '/tracker/ics_pose': {'type': M.POSE_COV, 'count': 6},
        '/tracker/measurements': {'type': M.POINTCLOUD2, 'count': 10},
    }
    assert info['duration_ns'] == 29_000_000
    # the mcap-ros2-support decoder reads the embedded definitions
    decoded = list(B.read_messages_mcap(bag_dir, topics=['/tracker/ics_pose']))
    assert len(decoded) == 6 and decoded[1][2].header.frame_id == 'tracker_1'
    assert next(iter(decoded[2][2].pose.covariance)) == 10.0


def test_read_messages_and_payloads(tmp_path):
    bag_dir = tmp_path / 'bag'
    _write_sample_bag(bag_dir, np.random.default_rng(4))
    clouds = list(B.read_messages(bag_dir, topics=['/tracker/measurements']))
    assert len(clouds) == 10 and all(t == '/tracker/measurements' for t, _, _ in clouds)
    payloads = [p for p in B.read_payloads(bag_dir) if p[1] == '/tracker/ics_pose']
    t_ns, _, pl = payloads[1]
    assert t_ns == 5_000_000 and pl['frame_id'] == 'tracker_1'
    assert pl['child_frame_id'] == 'ics'
    np.testing.assert_array_equal(pl['covariance'], np.eye(6) * 5)


def test_bag_errors(tmp_path):
    with pytest.raises(FileFormatError, match='no such bag'):
        B.bag_info(tmp_path / 'missing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(FileFormatError, match=r'metadata\.yaml'):
        B.bag_info(tmp_path / 'empty')
    bag_dir = tmp_path / 'bag'
    _write_sample_bag(bag_dir, np.random.default_rng(5))
    with pytest.raises(FileFormatError, match='exists'):
        B.BagWriter(bag_dir).open()
    # truncate the MCAP file: the summary and footer are gone
    f = next(bag_dir.glob('*.mcap'))
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    with pytest.raises(FileFormatError, match=r'truncated|corrupt|cannot open'):
        B.bag_info(bag_dir)
    w = B.BagWriter(tmp_path / 'b2').open()
    with pytest.raises(InputError, match='Kilted'):
        w.add_topic('/x', 'foo_msgs/msg/Bar')
    with pytest.raises(InputError, match='registered'):
        w.write_raw('/y', 0, b'')
    w.close()
