"""Chen's 7-parameter similarity (eq. 1-7): model derivatives by finite differences,
convergence from any start, agreement with Umeyama, covariance against scatter."""

import numpy as np
import pytest
from _synth import random_pose

from lsmetro_ros.core.registration import umeyama
from lsmetro_ros.core.similarity import chen_angles, chen_model, chen_rotation, chen_similarity
from lsmetro_ros.errors import DegenerateError


def test_angles_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        R = random_pose(rng)[:3, :3]
        assert np.allclose(chen_rotation(*chen_angles(R)), R, atol=1e-12)


def test_model_jacobian_and_hessian_finite_differences():
    rng = np.random.default_rng(1)
    X = np.r_[rng.normal(size=3), rng.uniform(-3, 3, 3), 1.2]
    p = rng.normal(size=(4, 3))
    _f, B, W = chen_model(X, p)
    h = 1e-6
    for i in range(7):
        d = np.zeros(7)
        d[i] = h
        fp, Bp, _ = chen_model(X + d, p)
        fm, Bm, _ = chen_model(X - d, p)
        assert np.allclose((fp - fm) / (2 * h), B[:, :, i], atol=1e-8)
        assert np.allclose((Bp - Bm) / (2 * h), W[:, :, :, i], atol=1e-7)


def _problem(rng, n=6, sigma=1e-5):
    T = random_pose(rng, t_scale=3.0)
    k = 1.0 + rng.normal(0, 1e-3)
    pl = rng.uniform(-0.5, 0.5, (n, 3))
    pw_true = k * pl @ T[:3, :3].T + T[:3, 3]
    return T, k, pl, pw_true


def test_converges_from_any_start_to_the_umeyama_solution():
    rng = np.random.default_rng(2)
    for trial in range(25):
        _T, _k, pl, pw = _problem(rng)
        pw = pw + rng.normal(0, 1e-5, pw.shape)
        X0 = np.r_[rng.normal(0, 5, 3), rng.uniform(-np.pi, np.pi, 3), 1.0]
        res = chen_similarity(pl, pw, X0=X0)
        s, R, t = umeyama(pl, pw, with_scale=True)
        assert np.allclose(res.R, R, atol=1e-8), trial
        assert np.allclose(res.t, t, atol=1e-8) and res.scale == pytest.approx(s, abs=1e-9)


def test_covariance_matches_scatter():
    rng = np.random.default_rng(3)
    _T, _k, pl, pw_true = _problem(rng, n=8)
    sigma = 2e-5
    Xs, covs = [], []
    for _ in range(300):
        pw = pw_true + rng.normal(0, sigma, pw_true.shape)
        P = np.broadcast_to(np.eye(3) / sigma ** 2, (8, 3, 3))
        r = chen_similarity(pl, pw, P=P, start='umeyama')
        Xs.append(r.X)
        covs.append(r.cov)
    X = np.array(Xs)
    ratio = np.var(X, axis=0) / np.diag(np.mean(covs, 0))
    assert np.all((ratio > 0.75) & (ratio < 1.3)), ratio


def test_collinear_refused():
    p = np.outer(np.arange(5.0), [1, 1, 0])
    with pytest.raises(DegenerateError, match='collinear'):
        chen_similarity(p, p)
    with pytest.raises(DegenerateError, match='at least 3'):
        chen_similarity(p[:2], p[:2])


def test_chen_sensor_fusion_eq_8_to_14():
    """Two trackers measure one point in spherical coordinates; eq. 11 propagation and the
    eq. 13-14 fusion: the fused scatter matches eq. 14 and beats each sensor (eq. 14's claim)."""
    from lsmetro_ros.core.fusion import fuse_sensor_measurements, measurement_covariance

    def cart(r, az, el):
        return np.array([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az),
                         r * np.sin(el)])

    def jac(r, az, el):
        ca, sa, ce, se = np.cos(az), np.sin(az), np.cos(el), np.sin(el)
        return np.array([[ce * ca, -r * ce * sa, -r * se * ca], [ce * sa, r * ce * ca,
                                                                 -r * se * sa],
                         [se, 0.0, r * ce]])

    rng = np.random.default_rng(5)
    theta = [np.array([5.0, 0.3, 0.1]), np.array([8.0, -1.2, 0.05])]
    offs = [np.zeros(3), cart(*theta[0]) - cart(*theta[1])]  # both see the same point
    V = [np.diag([2e-5, 4e-6, 4e-6]) ** 2, np.diag([1e-5, 8e-6, 8e-6]) ** 2]
    J = np.array([jac(*t) for t in theta])
    h = 1e-7
    for t, Jt in zip(theta, J, strict=True):
        Jn = np.stack([(cart(*(t + h * e)) - cart(*(t - h * e))) / (2 * h) for e in np.eye(3)],
                      axis=1)
        assert np.allclose(Jn, Jt, atol=1e-6)
    fused = []
    for _ in range(1000):
        pts = [cart(*(t + np.sqrt(np.diag(v)) * rng.normal(size=3))) + o
               for t, v, o in zip(theta, V, offs, strict=True)]
        x, C = fuse_sensor_measurements(np.array(pts), J, np.array(V))
        fused.append(x)
    ratio = np.var(fused, axis=0) / np.diag(C)
    assert np.all((ratio > 0.85) & (ratio < 1.18)), ratio
    Ci = measurement_covariance(J, np.array(V))
    assert np.all(np.trace(C) < np.trace(Ci, axis1=1, axis2=2))
