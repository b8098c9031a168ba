"""Closed-form and covariance-weighted registration: Horn = Umeyama, Jacobian by finite
differences, covariance against Monte Carlo scatter, CRLB efficiency, bad input."""

import numpy as np
import pytest
from _synth import random_pose

from lsmetro_ros.core.registration import (
    horn,
    registration_covariance,
    registration_jacobian,
    rigid_transform,
    umeyama,
    weighted_rigid,
)
from lsmetro_ros.core.se3 import boxminus, boxplus, transform_points
from lsmetro_ros.errors import DegenerateError, InputError


@pytest.mark.parametrize('with_scale', [False, True])
def test_horn_equals_umeyama(with_scale):
    rng = np.random.default_rng(0)
    for _ in range(20):
        T = random_pose(rng)
        pb = rng.normal(size=(8, 3))
        s_true = 1.3 if with_scale else 1.0
        pa = s_true * pb @ T[:3, :3].T + T[:3, 3] + rng.normal(0, 1e-3, (8, 3))
        w = rng.uniform(0.5, 2, 8)
        s1, R1, t1 = umeyama(pb, pa, with_scale=with_scale, weights=w)
        s2, R2, t2 = horn(pb, pa, with_scale=with_scale, weights=w)
        assert np.allclose(R1, R2, atol=1e-9) and np.allclose(t1, t2, atol=1e-9)
        assert s1 == pytest.approx(s2, rel=1e-9)


def test_registration_jacobian_finite_differences():
    rng = np.random.default_rng(1)
    T = random_pose(rng)
    pb = rng.normal(size=(5, 3))
    pa = rng.normal(size=(5, 3))
    J = registration_jacobian(T, pb)
    h = 1e-6
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        rp = pa - transform_points(boxplus(T, d), pb)
        rm = pa - transform_points(boxplus(T, -d), pb)
        assert np.allclose((rp - rm) / (2 * h), J[:, :, k], atol=1e-7)


def _setup(rng, n=10):
    T = random_pose(rng, t_scale=2.0)
    pb = rng.uniform(-0.05, 0.05, (n, 3))
    # anisotropic, different per point, in both frames (tracker-like elongated ellipsoids)
    A = rng.normal(size=(n, 3, 3)) * 1e-5
    cov_a = A @ np.transpose(A, (0, 2, 1)) + np.eye(3) * 1e-12
    B = rng.normal(size=(n, 3, 3)) * 5e-6
    cov_b = B @ np.transpose(B, (0, 2, 1)) + np.eye(3) * 1e-12
    return T, pb, cov_a, cov_b


def test_weighted_covariance_matches_scatter_and_beats_unweighted():
    rng = np.random.default_rng(2)
    T, pb_true, cov_a, cov_b = _setup(rng)
    pa_true = transform_points(T, pb_true)
    La, Lb = np.linalg.cholesky(cov_a), np.linalg.cholesky(cov_b)
    ew, eu, covs = [], [], []
    for _ in range(400):
        pa = pa_true + np.einsum('nij,nj->ni', La, rng.normal(size=pa_true.shape))
        pb = pb_true + np.einsum('nij,nj->ni', Lb, rng.normal(size=pb_true.shape))
        reg = weighted_rigid(pb, pa, cov_b=cov_b, cov_a=cov_a)
        ew.append(boxminus(reg.T_a_b, T))
        eu.append(boxminus(rigid_transform(pb, pa), T))
        covs.append(reg.cov)
    ew, eu = np.array(ew), np.array(eu)
    C = np.mean(covs, axis=0)
    ratio = np.var(ew, axis=0) / np.diag(C)
    assert np.all((ratio > 0.75) & (ratio < 1.3)), ratio
    crlb = registration_covariance(T, pb_true, cov_b=cov_b, cov_a=cov_a)
    # efficiency: the weighted estimator reaches the CRLB (Mahalanobis mean ~ 6)
    m = np.mean(np.einsum('ni,ij,nj->n', ew, np.linalg.inv(crlb), ew))
    assert 6 * 0.85 < m < 6 * 1.15
    mu = np.mean(np.einsum('ni,ij,nj->n', eu, np.linalg.inv(crlb), eu))
    assert mu > m


def test_variance_factor_near_one():
    rng = np.random.default_rng(3)
    T, pb, cov_a, _ = _setup(rng, n=30)
    pa = transform_points(T, pb) + np.einsum('nij,nj->ni', np.linalg.cholesky(cov_a),
                                              rng.normal(size=pb.shape))
    reg = weighted_rigid(pb, pa, cov_a=cov_a)
    assert reg.dof == 84 and 0.6 < reg.variance_factor < 1.5


def test_collinear_points_refused():
    pb = np.outer(np.linspace(0, 1, 6), [1.0, 2.0, 3.0])
    with pytest.raises(DegenerateError, match='collinear'):
        horn(pb, pb)
    with pytest.raises(DegenerateError, match='collinear'):
        weighted_rigid(pb, pb, cov_a=np.eye(3) * 1e-10)


def test_nearly_collinear_refused_by_condition():
    rng = np.random.default_rng(4)
    pb = np.outer(np.linspace(0, 1, 6), [1.0, 2.0, 3.0]) + rng.normal(0, 1e-7, (6, 3))
    with pytest.raises(DegenerateError, match='poorly determined'):
        weighted_rigid(pb, pb, cov_a=np.eye(3) * 1e-10)


def test_too_few_points_and_shapes():
    with pytest.raises(DegenerateError, match='at least 3'):
        horn(np.eye(3)[:2], np.eye(3)[:2])
    with pytest.raises(InputError, match='points_a'):
        weighted_rigid(np.eye(3), np.eye(4)[:, :3], cov_a=np.eye(3))
    with pytest.raises(InputError, match='cov_a'):
        weighted_rigid(np.eye(3), np.eye(3))
    with pytest.raises(InputError, match='cov_b'):
        weighted_rigid(np.eye(3), np.eye(3), cov_b=np.ones((2, 3, 3)))
