"""Transforms and pose covariance: seeded invariant loops, Jacobians, Monte Carlo."""
import numpy as np
import pytest
from _stats import assert_cov_close

from lsmetro_ros.core import se3
from lsmetro_ros.errors import InputError


def random_pose(rng, scale=2.0):
    return se3.pose_from_xi(np.concatenate([rng.normal(0, scale, 3), rng.normal(0, 1.0, 3)]))


def test_invariants_loop():
    rng = np.random.default_rng(0)
    for _ in range(100):
        T_a_b, T_b_c = random_pose(rng), random_pose(rng)
        p_c = rng.normal(size=(5, 3))
        T_a_c = T_a_b @ T_b_c
        np.testing.assert_allclose(se3.transform_points(T_a_c, p_c),
                                   se3.transform_points(T_a_b, se3.transform_points(T_b_c, p_c)),
                                   atol=1e-12)
        np.testing.assert_allclose(se3.invert(T_a_b) @ T_a_b, np.eye(4), atol=1e-12)
        q = se3.q_xyzw_from_R(T_a_b[:3, :3])
        np.testing.assert_allclose(se3.R_from_q_xyzw(q), T_a_b[:3, :3], atol=1e-12)
        d = rng.normal(0, 0.1, 6)
        np.testing.assert_allclose(se3.boxminus(se3.boxplus(T_a_b, d), T_a_b), d, atol=1e-10)


def test_interpolation_endpoints_and_midpoint():
    rng = np.random.default_rng(1)
    T0, T1 = random_pose(rng), random_pose(rng)
    np.testing.assert_allclose(se3.interpolate_pose(T0, T1, 0.0), T0, atol=1e-12)
    np.testing.assert_allclose(se3.interpolate_pose(T0, T1, 1.0), T1, atol=1e-12)
    Tm = se3.interpolate_pose(T0, T1, 0.5)
    a = se3.rotation_angle(Tm[:3, :3] @ T0[:3, :3].T)
    b = se3.rotation_angle(T1[:3, :3] @ Tm[:3, :3].T)
    assert abs(a - b) < 1e-9


def test_compose_and_invert_covariance_monte_carlo():
    rng = np.random.default_rng(2)
    T_a_b, T_b_c = random_pose(rng), random_pose(rng)
    A = rng.normal(size=(6, 6)) * 1e-3
    B = rng.normal(size=(6, 6)) * 1e-3
    cov1, cov2 = A @ A.T, B @ B.T
    T_a_c, cov = se3.compose_covariance(T_a_b, cov1, T_b_c, cov2)
    n = 4000
    d1 = rng.multivariate_normal(np.zeros(6), cov1, n)
    d2 = rng.multivariate_normal(np.zeros(6), cov2, n)
    samples = np.array([se3.boxminus(se3.boxplus(T_a_b, x) @ se3.boxplus(T_b_c, y), T_a_c)
                        for x, y in zip(d1, d2, strict=True)])
    assert_cov_close(np.cov(samples.T), cov, tol=0.1)
    T_b_a, covi = se3.invert_covariance(T_a_b, cov1)
    samples = np.array([se3.boxminus(se3.invert(se3.boxplus(T_a_b, x)), T_b_a) for x in d1])
    assert_cov_close(np.cov(samples.T), covi, tol=0.1)


def test_point_covariance_monte_carlo():
    rng = np.random.default_rng(3)
    T = random_pose(rng)
    A = rng.normal(size=(6, 6)) * 1e-3
    cov6 = A @ A.T
    p = rng.normal(size=(1, 3)) * 3
    cov = se3.point_covariance_from_pose(T, cov6, p)[0]
    d = rng.multivariate_normal(np.zeros(6), cov6, 4000)
    s = np.array([se3.transform_points(se3.boxplus(T, x), p)[0] for x in d])
    assert_cov_close(np.cov(s.T), cov, tol=0.1)


def test_bad_inputs_are_named():
    with pytest.raises(InputError, match='points: expected an \\(N, 3\\) array'):
        se3.as_points(np.zeros((4, 2)))
    with pytest.raises(InputError, match='T_world_ics: expected a 4x4 matrix'):
        se3.check_transform(np.eye(3), 'T_world_ics')
    with pytest.raises(InputError, match='q_xyzw: expected a unit quaternion'):
        se3.R_from_q_xyzw([0, 0, 0, 2.0])
    bad = np.eye(4)
    bad[0, 0] = 2
    with pytest.raises(InputError, match='proper rotation'):
        se3.check_transform(bad)
