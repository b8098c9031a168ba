"""core/globalize: CDR layout, the fused transform, per-point covariance, pose buffer, gates."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lsmetro_ros.core import cloud_transform as CT
from lsmetro_ros.core import globalize as G
from lsmetro_ros.core.se3 import (
    boxplus,
    log_so3,
    make_transform,
    point_covariance_from_pose,
    q_xyzw_from_R,
    transform_points,
)
from lsmetro_ros.io.pointcloud2 import fields_from_dtype


def _cloud(n, seed=0, extra=True):
    rng = np.random.default_rng(seed)
    fmt = [('x', '<f4'), ('y', '<f4'), ('z', '<f4')]
    if extra:
        fmt += [('intensity', '<f4'), ('ring', '<u2'), ('rgb', '<u1', (3,))]
    a = np.zeros(n, dtype=fmt)
    for c in 'xyz':
        a[c] = rng.uniform(-0.3, 0.3, n)
    if extra:
        a['intensity'] = rng.uniform(0, 1, n)
        a['ring'] = rng.integers(0, 1000, n)
        a['rgb'] = rng.integers(0, 255, (n, 3))
    return a


def _cdr(a, stamp_ns=1_234_567_890_123, frame='scanner'):
    fields = [G.FieldInfo(f.name, f.offset, f.datatype, f.count)
              for f in fields_from_dtype(a.dtype)]
    msg, data = G.build_pointcloud2_cdr(stamp_ns=stamp_ns, frame_id=frame, fields=fields,
                                        n_points=a.shape[0], point_step=a.dtype.itemsize)
    data[:] = np.frombuffer(a.tobytes(), dtype=np.uint8)
    return bytes(msg)


def _T(seed=1):
    R = Rotation.random(random_state=seed).as_matrix()
    return make_transform(R, [7.0, -3.0, 1.5])


def test_cdr_matches_rclpy_both_ways():
    pytest.importorskip('rclpy')
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import PointCloud2

    from lsmetro_ros.io.messages import cloud_from_msg, cloud_to_msg

    a = _cloud(37)
    for frame in ('scanner', 's', 'abcd', 'scanner_frame_x'):
        ours = _cdr(a, frame=frame)
        theirs = serialize_message(cloud_to_msg(a, frame_id=frame, stamp_ns=1_234_567_890_123))
        h1, h2 = G.parse_pointcloud2_cdr(ours), G.parse_pointcloud2_cdr(theirs)
        assert (h1.stamp_ns, h1.frame_id, h1.width, h1.point_step, h1.data_offset) == \
            (h2.stamp_ns, h2.frame_id, h2.width, h2.point_step, h2.data_offset)
        assert h2.stamp_ns == 1_234_567_890_123 and h2.frame_id == frame
        assert [(f.name, f.offset, f.datatype, f.count) for f in h2.fields] == \
            [(f.name, f.offset, f.datatype, f.count) for f in h1.fields]
        msg = deserialize_message(ours, PointCloud2)
        assert msg.header.frame_id == frame and msg.is_dense
        np.testing.assert_array_equal(cloud_from_msg(msg), a)


def test_transform_matches_se3_and_passes_fields_through():
    a = _cloud(50_000)
    raw = _cdr(a)
    h = G.parse_pointcloud2_cdr(raw)
    G.check_cloud(h, frame_id='scanner')
    T = _T()
    for precision, tol in (('f8', 1e-12), ('f4', 2e-6)):
        tr = G.CloudTransformer(h.fields, h.point_step, precision=precision, block=4096)
        assert tr.out_step == (36 if precision == 'f8' else 24)   # packed, 4-byte multiple
        out = np.zeros(h.n_points * tr.out_step, dtype=np.uint8)
        assert tr.transform(memoryview(raw)[h.data_offset:], out, h.n_points, T)
        g = out.view(tr.output_dtype())
        ref = transform_points(T, np.stack([a['x'], a['y'], a['z']], 1).astype(np.float64))
        got = np.stack([g['x'], g['y'], g['z']], 1).astype(np.float64)
        assert np.abs(got - ref).max() <= tol * 10
        for name in ('intensity', 'ring', 'rgb'):
            np.testing.assert_array_equal(g[name], a[name])


def test_nonfinite_input_is_reported():
    a = _cloud(10_000)
    a['y'][7777] = np.nan
    raw = _cdr(a)
    h = G.parse_pointcloud2_cdr(raw)
    tr = G.CloudTransformer(h.fields, h.point_step, block=1024)
    out = np.zeros(h.n_points * tr.out_step, dtype=np.uint8)
    assert not tr.transform(memoryview(raw)[h.data_offset:], out, h.n_points, _T())


@pytest.fixture(params=['numpy', 'jit'])
def path(request):
    """The point loop under test: numpy blocks, or the compiled kernel (core/_affine_jit)."""
    from lsmetro_ros.core import _affine_jit

    if request.param == 'jit' and not _affine_jit.warm_up():
        pytest.skip(f'no compiled kernel: {_affine_jit.status()}')
    return request.param


def _transform(tr, path, *args, **kw):
    tr.use_jit = tr.use_jit and path == 'jit'
    return tr.transform(*args, **kw)


@pytest.mark.parametrize('layout', ['f4+fields', 'f4 only', 'f8+fields', 'f4 gaps'])
@pytest.mark.parametrize('precision', ['f8', 'f4'])
def test_compiled_loop_equals_numpy_loop(layout, precision, path):
    """Both point loops give the same bytes (to an ulp) for every layout and precision, and
    both report a non-finite coordinate."""
    from lsmetro_ros.core import _affine_jit

    n = 30_011
    if layout == 'f8+fields':
        rng = np.random.default_rng(3)
        a = np.zeros(n, dtype=[('x', '<f8'), ('y', '<f8'), ('z', '<f8'), ('t', '<u4')])
        for c in 'xyz':
            a[c] = rng.uniform(-0.3, 0.3, n)
        a['t'] = rng.integers(0, 2**31, n)
    elif layout == 'f4 gaps':   # two pass-through fields that are not adjacent in the output
        b = _cloud(n)
        a = np.zeros(n, dtype={'names': ['x', 'y', 'z', 'intensity', 'ring'],
                               'formats': ['<f4'] * 4 + ['<u2'],
                               'offsets': [0, 4, 8, 16, 24], 'itemsize': 28})
        for c in ('x', 'y', 'z', 'intensity', 'ring'):
            a[c] = b[c]
    else:
        a = _cloud(n, extra=layout == 'f4+fields')
    raw = _cdr(a)
    h = G.parse_pointcloud2_cdr(raw)
    outs = {}
    for which in ('numpy', path):
        tr = G.CloudTransformer(h.fields, h.point_step, precision=precision, block=4096)
        out = np.zeros(h.n_points * tr.out_step, dtype=np.uint8)
        assert _transform(tr, which, memoryview(raw)[h.data_offset:], out, h.n_points, _T(5))
        outs[which] = out.view(tr.output_dtype())
    g, ref = outs[path], outs['numpy']
    for c in 'xyz':
        np.testing.assert_array_max_ulp(g[c], ref[c], maxulp=1)
    for name in a.dtype.names:
        if name not in 'xyz':
            np.testing.assert_array_equal(g[name], a[name])
    if path == 'jit':
        assert _affine_jit.status().startswith('numba')
    a['z'][n - 1] = np.inf
    raw = _cdr(a)
    tr = G.CloudTransformer(h.fields, h.point_step, precision=precision)
    out = np.zeros(h.n_points * tr.out_step, dtype=np.uint8)
    assert not _transform(tr, path, memoryview(raw)[h.data_offset:], out, h.n_points, _T(5))


@pytest.mark.parametrize('threads', [2, 3])
def test_threaded_loop_equals_one_thread(threads):
    """The chunks shared by the caller and the helper threads give the same bytes as one
    thread; a NaN in any chunk (the last, short one included) is reported; a helper's
    exception reaches the caller."""
    from lsmetro_ros.core import _affine_jit as J

    if not J.warm_up():
        pytest.skip(f'no compiled kernel: {J.status()}')
    n, chunk = 10_007, 1000          # 11 chunks, the last one of 7 points
    a = _cloud(n, extra=True)
    raw = np.frombuffer(a.tobytes(), dtype=np.uint8)
    step = a.dtype.itemsize
    xs = [np.ndarray((n,), '<f4', raw, a.dtype.fields[c][1], (step,)) for c in 'xyz']
    src = np.ndarray((n, 1), '<u4', raw, a.dtype.fields['intensity'][1], (step, 4))
    M = _T(5)[:3]
    outs, before = {}, J.threads()
    try:
        for k in (1, threads):
            J.set_threads(k)
            buf = np.zeros(n * 28, dtype=np.uint8)
            out = np.ndarray((n, 3), '<f8', buf, 0, (28, 8))
            dst = np.ndarray((n, 1), '<u4', buf, 24, (28, 4))
            assert J.affine_into(*xs, M, out, src, dst, chunk=chunk)
            outs[k] = buf
        np.testing.assert_array_equal(outs[1], outs[threads])
        for bad in (0, 5500, n - 1):
            b = a.copy()
            b['y'][bad] = np.nan
            rb = np.frombuffer(b.tobytes(), dtype=np.uint8)
            bx = [np.ndarray((n,), '<f4', rb, a.dtype.fields[c][1], (step,)) for c in 'xyz']
            assert not J.affine_into(*bx, M, out, chunk=chunk)
        with pytest.raises(ValueError, match='helper'):
            def boom(c):
                if c == 7:
                    raise ValueError('helper chunk failed')
                return True
            J._POOL.resize(threads - 1)
            J._POOL.run(boom, 11, threads - 1)
    finally:
        J.set_threads(before)


def test_point_covariance_fields_match_se3_and_monte_carlo():
    rng = np.random.default_rng(3)
    a = _cloud(2000, extra=False)
    raw = _cdr(a)
    h = G.parse_pointcloud2_cdr(raw)
    T = _T(5)
    L = rng.normal(size=(6, 6)) * np.array([20e-6] * 3 + [30e-6] * 3)
    cov6 = L @ L.T
    cov_s = np.diag([5e-6, 8e-6, 20e-6]) ** 2
    tr = G.CloudTransformer(h.fields, h.point_step, uncertainty='covariance', block=512)
    out = np.zeros(h.n_points * tr.out_step, dtype=np.uint8)
    tr.transform(memoryview(raw)[h.data_offset:], out, h.n_points, T, cov_world_scanner=cov6,
                 cov_points_scanner=cov_s)
    g = out.view(tr.output_dtype())
    p = np.stack([a['x'], a['y'], a['z']], 1).astype(np.float64)
    C = point_covariance_from_pose(T, cov6, p, cov_s)
    for k, (i, j) in enumerate(CT._COV_ENTRIES):
        np.testing.assert_allclose(g[CT._COV_NAMES[k]], C[:, i, j], rtol=1e-5,
                                   atol=1e-7 * np.abs(C).max())
    sig = G.CloudTransformer(h.fields, h.point_step, uncertainty='sigma')
    out2 = np.zeros(h.n_points * sig.out_step, dtype=np.uint8)
    sig.transform(memoryview(raw)[h.data_offset:], out2, h.n_points, T, cov_world_scanner=cov6,
                  cov_points_scanner=cov_s)
    g2 = out2.view(sig.output_dtype())
    np.testing.assert_allclose(g2['sigma_z'], np.sqrt(C[:, 2, 2]), rtol=1e-5)
    # Monte Carlo of the pose perturbation and scanner noise for one far point
    p0 = np.array([0.3, -0.2, 0.4])
    draws = rng.multivariate_normal(np.zeros(6), cov6, size=20000)
    noise = rng.multivariate_normal(np.zeros(3), cov_s, size=20000)
    pw = np.array([transform_points(boxplus(T, d), p0 + e)
                   for d, e in zip(draws, noise, strict=True)])
    W = G.point_cov_coefficients(cov6, T[:3, :3], cov_s)
    q = T[:3, :3] @ p0
    m = np.array([1, *q, *(q * q), q[0] * q[1], q[0] * q[2], q[1] * q[2]])
    cov_pred = np.zeros((3, 3))
    for k, (i, j) in enumerate(CT._COV_ENTRIES):
        cov_pred[i, j] = cov_pred[j, i] = W[k] @ m
    np.testing.assert_allclose(np.cov(pw.T), cov_pred, rtol=0.06, atol=0.03 * cov_pred.max())


@pytest.mark.parametrize('mutate, reason', [
    (lambda h: setattr(h, 'fields', [f for f in h.fields if f.name != 'z']), 'no_xyz'),
    (lambda h: setattr(h, 'point_step', 8), 'bad_point_step'),
    (lambda h: setattr(h, 'data_nbytes', h.data_nbytes - 4), 'bad_data_length'),
    (lambda h: setattr(h, 'is_bigendian', True), 'big_endian'),
    (lambda h: setattr(h, 'frame_id', 'tracker_1'), 'wrong_frame'),
    (lambda h: setattr(h.fields[0], 'datatype', 5), 'bad_xyz_type'),
    (lambda h: setattr(h, 'row_step', 3), 'bad_row_step'),
])
def test_check_cloud_reasons(mutate, reason):
    h = G.parse_pointcloud2_cdr(_cdr(_cloud(10)))
    G.check_cloud(h, frame_id='scanner')
    mutate(h)
    with pytest.raises(G.CloudRejected, match=reason) as e:
        G.check_cloud(h, frame_id='scanner')
    assert e.value.reason == reason


def test_truncated_or_garbage_messages_are_malformed():
    raw = _cdr(_cloud(10))
    for bad in (raw[:30], b'', b'\x00\x01\x00\x00' + b'\xff' * 40, b'hello world, not CDR'):
        with pytest.raises(G.CloudRejected) as e:
            G.parse_pointcloud2_cdr(bad)
        assert e.value.reason == 'malformed'


def _pose(t_ns, T, frame='tracker_1', cov=None):
    q = q_xyzw_from_R(T[:3, :3])
    return G.check_pose(t_ns, frame, T[:3, 3], q, np.eye(6) * 1e-10 if cov is None else cov)


def test_check_pose_reasons():
    T = _T()
    q = q_xyzw_from_R(T[:3, :3])
    with pytest.raises(G.CloudRejected, match='non_unit'):
        G.check_pose(0, 'tracker_1', T[:3, 3], q * 1.01, np.eye(6))
    bad = np.eye(6)
    bad[0, 0] = -1
    with pytest.raises(G.CloudRejected, match='bad_covariance'):
        G.check_pose(0, 'tracker_1', T[:3, 3], q, bad)
    asym = np.eye(6)
    asym[0, 1] = 0.5
    with pytest.raises(G.CloudRejected, match='bad_covariance'):
        G.check_pose(0, 'tracker_1', T[:3, 3], q, asym)
    with pytest.raises(G.CloudRejected, match='nonfinite'):
        G.check_pose(0, 'tracker_1', [np.nan, 0, 0], q, np.eye(6))


def test_pose_buffer_interpolates_never_extrapolates_and_orders():
    T0 = _T(1)
    T1 = boxplus(T0, [1e-3, 0, 0, 0, 0, 2e-3])
    buf = G.PoseBuffer(max_gap_ns=100_000_000)
    buf.add(_pose(1_000_000_000, T0))
    buf.add(_pose(1_050_000_000, T1))
    with pytest.raises(G.CloudRejected, match='duplicate'):
        buf.add(_pose(1_050_000_000, T1))
    with pytest.raises(G.CloudRejected, match='out_of_order'):
        buf.add(_pose(1_010_000_000, T1))
    T, _ = buf.interpolate(1_025_000_000)
    np.testing.assert_allclose(T[:3, 3], (T0[:3, 3] + T1[:3, 3]) / 2, atol=1e-12)
    d = log_so3(T[:3, :3] @ T0[:3, :3].T)
    np.testing.assert_allclose(d, [0, 0, 1e-3], atol=1e-9)
    for t in (999_999_999, 1_050_000_001):
        with pytest.raises(G.CloudRejected, match='no_pose'):
            buf.interpolate(t)
    buf.add(_pose(1_300_000_000, T1))
    with pytest.raises(G.CloudRejected, match='pose_gap'):
        buf.interpolate(1_200_000_000)
    assert buf.ready(1_250_000_000) and not buf.ready(1_300_000_001)


def test_stability_gate():
    T0 = _T(2)
    cov = np.diag([10e-6] * 3 + [20e-6] * 3) ** 2
    buf = G.PoseBuffer(max_gap_ns=20_000_000)
    rng = np.random.default_rng(0)
    for k in range(40):   # 10 ms poses with their noise, then a 200 um move at k = 30
        shift = 200e-6 if k >= 30 else 0.0
        noise = rng.multivariate_normal(np.zeros(6), cov)
        buf.add(_pose(k * 10_000_000, boxplus(T0, noise + [shift, 0, 0, 0, 0, 0]), cov=cov))
    ok = buf.lookup(100_000_000, exposure_ns=80_000_000, max_chi2=22.46)
    assert ok.chi2 < 22.46 and ok.station == 'tracker_1' and ok.motion_m < 100e-6
    with pytest.raises(G.CloudRejected, match='unstable'):    # the move, beyond the noise
        buf.lookup(270_000_000, exposure_ns=80_000_000, max_chi2=22.46)
    with pytest.raises(G.CloudRejected, match='unstable'):    # an absolute limit
        buf.lookup(100_000_000, exposure_ns=80_000_000, max_motion_m=1e-6)
    buf.lookup(270_000_000, exposure_ns=80_000_000, max_motion_m=1e-3)   # gate off
    with pytest.raises(G.CloudRejected, match='no_pose'):   # window runs past the newest
        buf.lookup(380_000_000, exposure_ns=80_000_000)
    sparse = G.PoseBuffer(max_gap_ns=3_000_000_000)   # stop-and-scan: a pose every 2 s
    sparse.add(_pose(0, T0, cov=cov))
    sparse.add(_pose(2_000_000_000, boxplus(T0, [0, 0, 1e-3, 0, 0, 0]), cov=cov))
    with pytest.raises(G.CloudRejected, match='unstable'):   # moved between the two poses
        sparse.lookup(1_000_000_000, exposure_ns=200_000_000, max_chi2=22.46)


def test_scanner_pose_world_composes_and_refuses_unknown_station():
    T_ws = _T(3)
    T_si = _T(4)
    T_is = _T(5)
    ext = G.Extrinsics(T_is, np.eye(6) * 1e-12, {'tracker_1': (T_ws, np.eye(6) * 1e-12)})
    T, cov = G.scanner_pose_world(ext, 'tracker_1', T_si, np.eye(6) * 1e-10)
    np.testing.assert_allclose(T, T_ws @ T_si @ T_is, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    with pytest.raises(G.CloudRejected, match='pose_unknown_frame'):
        G.scanner_pose_world(ext, 'tracker_2', T_si, np.eye(6))


def test_pose_cdr_parse_and_check_pose_rotation():
    rng = np.random.default_rng(4)
    for k in range(20):
        T = make_transform(Rotation.random(random_state=k).as_matrix(), rng.normal(size=3))
        cov = np.diag(rng.uniform(1e-12, 1e-8, 6))
        raw = G.pose_with_covariance_cdr(stamp_ns=10**9 * k + 3, frame_id='tracker_2', T=T,
                                         covariance=cov)
        stamp, frame, p, q, c = G.parse_pose_cdr(raw)
        assert (stamp, frame) == (10**9 * k + 3, 'tracker_2')
        sample = G.check_pose(stamp, frame, p, q, c)
        np.testing.assert_allclose(sample.T, T, atol=1e-12)
        np.testing.assert_array_equal(sample.cov, cov)
    for bad in (b'', b'\x00\x01\x00\x00' + b'\x01' * 20, raw[:40]):
        with pytest.raises(G.CloudRejected, match='pose_malformed'):
            G.parse_pose_cdr(bad)


def test_globalizer_pipeline_waits_for_pose_and_counts_lost_clouds():
    T_ws = _T(3)
    ext = G.Extrinsics(np.eye(4), np.eye(6) * 1e-12, {'tracker_1': (T_ws, np.eye(6) * 1e-12)})
    outs, drops = [], []
    core = G.Globalizer(ext, G.GlobalizerConfig(max_pose_gap_ns=50_000_000),
                        emit=lambda gc: outs.append((gc.stamp_ns, bytes(gc.message))),
                        on_drop=lambda r, d: drops.append(r))
    a = _cloud(100, extra=False)
    T = np.eye(4)
    q = q_xyzw_from_R(T[:3, :3])
    core.add_pose(0, 'tracker_1', T[:3, 3], q, np.eye(6) * 1e-10)
    core.set_exposure(20_000_000, 10_000_000, t_arrival=0.0)     # announced, then arrives
    core.add_cloud(_cdr(a, stamp_ns=20_000_000), t_arrival=0.0)
    core.set_exposure(30_000_000, 10_000_000, t_arrival=0.0)     # announced, never arrives
    assert not outs and len(core.pending) == 1           # waits: no pose after 25 ms yet
    core.add_pose(24_000_000, 'tracker_1', T[:3, 3], q, np.eye(6) * 1e-10)
    assert not outs
    core.add_pose(26_000_000, 'tracker_1', T[:3, 3], q, np.eye(6) * 1e-10)
    assert [s for s, _ in outs] == [20_000_000]
    h, = [G.parse_pointcloud2_cdr(m) for _, m in outs]
    assert h.frame_id == 'world' and h.n_points == 100
    core.expire(0.5, 1.0)
    assert 'lost' not in drops
    core.expire(2.5, 1.0)
    assert drops == ['lost'] and core.counters['dropped_lost'] == 1
    core.add_cloud(_cdr(a, stamp_ns=40_000_000), t_arrival=3.0)   # no pose after it: waits
    core.flush()
    assert drops == ['lost', 'no_pose'] and core.counters['published'] == 1


def test_fast_so3_maps_match_se3():
    """The pose buffer's own SO(3) log/exp (axis-angle formulas) agree with core.se3's
    (scipy) over random, tiny and near-pi rotations, and so do interpolation and boxminus."""
    from lsmetro_ros.core import se3

    rng = np.random.default_rng(7)
    vecs = [rng.normal(size=3) * s for s in (1e-12, 1e-7, 1e-4, 0.3, 2.0)]
    vecs += [np.array([0.0, 0.0, 0.0]), np.array([np.pi - 1e-4, 0, 0]),
             Rotation.random(random_state=3).as_rotvec()]
    for v in vecs:
        R = se3.exp_so3(v)
        np.testing.assert_allclose(se3.exp_so3_fast(v), R, atol=1e-15)
        np.testing.assert_allclose(se3.log_so3_fast(R), se3.log_so3(R), atol=1e-12,
                                   rtol=1e-9)
    for k in range(20):
        T0, T1 = _T(k), _T(k + 100)
        T1 = T0 @ se3.pose_from_xi(rng.normal(size=6) * 10.0 ** -rng.integers(1, 6))
        a = rng.uniform()
        np.testing.assert_allclose(se3.interpolate_pose_fast(T0, T1, a),
                                   se3.interpolate_pose(T0, T1, a), atol=1e-13)
        np.testing.assert_allclose(se3.boxminus_fast(T1, T0), se3.boxminus(T1, T0), atol=1e-13)
