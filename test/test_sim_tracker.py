"""Laser tracker model: error statistics match the spec it was built from; bad specs refused."""
import numpy as np
import pytest
import yaml

from lsmetro_ros.core.se3 import boxminus, make_transform, transform_points
from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.sim.scenario import config_dir, load_instrument
from lsmetro_ros.sim.tracker import ARCSEC, LaserTracker, covariances_from_rows, fit_pose

AT960 = config_dir() / 'instruments' / 'leica-at960-mr.yaml'


def _mahalanobis(err, C):
    return np.einsum('ni,nij,nj->n', err, np.linalg.inv(C), err)


@pytest.mark.parametrize('name,rc,rp,angle', [
    ('leica-at960-mr', 15e-6, 6e-6, ('arcsec', 1.7)),
    ('faro-xi-adm', 10e-6, 1.1e-6, ('transverse', 18e-6, 3e-6)),
])
def test_error_statistics_at_10_m_match_the_spec(name, rc, rp, angle):
    trk = LaserTracker(name)
    rng = np.random.default_rng(1)
    n = 20000
    d = rng.standard_normal((n, 3))
    d[:, 2] = np.abs(d[:, 2]) * 0.3
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    p = 10.0 * d                                   # points at 10 m
    rows = trk.measure(p, rng, target_id=np.arange(n))
    xyz = np.stack([rows['x'], rows['y'], rows['z']], axis=1)
    err = xyz - p
    radial = np.einsum('ij,ij->i', err, d)
    # spec read as MPE = 2 sigma
    sigma_r = (rc + rp * 10.0) / 2
    sigma_t = angle[1] * ARCSEC / 2 * 10.0 if angle[0] == 'arcsec' else \
        (angle[1] + angle[2] * 10.0) / 2
    assert radial.std() == pytest.approx(sigma_r, rel=0.03)
    transverse = err - radial[:, None] * d
    assert np.sqrt((transverse ** 2).sum(1).mean() / 2) == pytest.approx(sigma_t, rel=0.05)
    rms3d = np.sqrt((err ** 2).sum(1).mean())
    assert rms3d == pytest.approx(np.sqrt(sigma_r ** 2 + 2 * sigma_t ** 2), rel=0.05)
    assert np.allclose(rows['sigma_range'], sigma_r)
    # the propagated 3x3 covariance is right: Mahalanobis distances ~ chi-square(3)
    m = _mahalanobis(err, covariances_from_rows(rows))
    assert m.mean() == pytest.approx(3.0, rel=0.05)
    assert np.mean(m > 7.815) == pytest.approx(0.05, abs=0.01)
    assert np.all(rows['target_id'] == np.arange(n)) and rows['target_id'].dtype == np.uint32


def test_at960_3d_error_at_10m_is_tens_of_micrometres():
    trk = LaserTracker('leica-at960-mr')
    rng = np.random.default_rng(2)
    p = np.tile([[6.0, 8.0, 0.0]], (5000, 1))
    rows = trk.measure(p, rng)
    e = np.linalg.norm(np.stack([rows['x'], rows['y'], rows['z']], 1) - p, axis=1)
    # sigma_r 37.5 um, sigma_t 41.2 um: mean 3D error ~ 1.6 * 40 um
    assert 55e-6 < e.mean() < 75e-6


def test_fit_pose_covariance_matches_scatter():
    rng = np.random.default_rng(3)
    q = np.array([[-0.021582, -0.003866, 0.049539], [-0.012207, -0.016884, 0.008681],
                  [0.017069, -0.026752, -0.046045], [0.016721, 0.047503, -0.012174]])
    from lsmetro_ros.core.se3 import exp_so3
    T_true = make_transform(exp_so3([0.3, -0.2, 1.0]), [4.3, -1.4, -0.05])
    trk = LaserTracker('leica-at960-mr')
    errs, ms = [], []
    for _ in range(1500):
        rows = trk.measure(transform_points(T_true, q), rng)
        meas = np.stack([rows['x'], rows['y'], rows['z']], 1)
        T, C = fit_pose(q, meas, covariances_from_rows(rows))
        d = boxminus(T, T_true)
        errs.append(d)
        ms.append(d @ np.linalg.solve(C, d))
    assert np.mean(ms) == pytest.approx(6.0, rel=0.08)
    assert np.std(np.array(errs)[:, 0]) < 50e-6


def test_out_of_range_and_visibility():
    trk = LaserTracker('leica-at960-mr')
    ok = trk.in_range(np.array([[0.3, 0, 0], [5, 0, 0], [90, 0, 0], [0, 0, -5]]))
    assert ok.tolist() == [False, True, False, True]


def _write(tmp_path, data, name='bad.yaml'):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize('mutate,match', [
    (lambda d: d.pop('range'), r"key 'range'"),
    (lambda d: d['range'].update(mpe_const_m=-1e-6),
     r"range.mpe_const_m': expected a number >= 0"),
    (lambda d: d['range'].update(mpe_per_m='six'), r"range.mpe_per_m': expected a number"),
    (lambda d: d['angle'].pop('mpe_arcsec'), r"key 'angle': expected mpe_arcsec"),
    (lambda d: d.update(type='igps'), r"key 'type': expected a laser_tracker"),
    (lambda d: d.update(format='something'), r"key 'format'"),
    (lambda d: d.update(version=7), r"key 'version'"),
    (lambda d: d.update(source=''), r"key 'source'"),
    (lambda d: d['range'].update(mode='laser'), r"range.mode': expected one of"),
])
def test_wrong_spec_file_refused(tmp_path, mutate, match):
    data = yaml.safe_load(AT960.read_text())
    mutate(data)
    p = _write(tmp_path, data)
    with pytest.raises(FileFormatError, match=match) as e:
        LaserTracker(load_instrument(p, 'laser_tracker') if 'type' not in match
                     else str(p))
    assert str(p) in str(e.value)


def test_missing_instrument_file():
    with pytest.raises(FileFormatError, match='no such file'):
        load_instrument('no-such-tracker', 'laser_tracker')


def test_fit_pose_batch_equals_single_fits():
    from lsmetro_ros.sim.tracker import fit_pose_batch
    rng = np.random.default_rng(4)
    q = rng.normal(size=(4, 3)) * 0.1
    P = rng.normal(size=(20, 4, 3))
    A = rng.normal(size=(20, 4, 3, 3)) * 1e-5
    C = A @ np.swapaxes(A, -1, -2) + np.eye(3) * 1e-12
    Tb, Cb = fit_pose_batch(q, P, C)
    for i in range(20):
        T, Cv = fit_pose(q, P[i], C[i])
        np.testing.assert_allclose(Tb[i], T, atol=1e-12)
        np.testing.assert_allclose(Cb[i], Cv, rtol=1e-9, atol=1e-24)
