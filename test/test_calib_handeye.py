"""Hand-eye AX=B and AX=YB, and the i5IS sensor frames: Jacobians by finite differences,
covariances against Monte Carlo scatter, bad input by name."""

import numpy as np
import pytest
from _synth import random_pose

from lsmetro_ros.core.handeye import axyb_residual_jacobians, shah_axyb, solve_axb, solve_axyb
from lsmetro_ros.core.igps_frame import (
    frame_from_3_points,
    frame_from_4_points,
    sensor_frame,
    sensor_frame_covariance,
)
from lsmetro_ros.core.se3 import boxminus, boxplus, check_transform, invert, pose_from_xi
from lsmetro_ros.errors import DegenerateError, InputError


def _pairs(rng, n=8, X=None, Y=None):
    X = random_pose(rng, t_scale=0.1) if X is None else X
    Y = random_pose(rng, t_scale=2.0) if Y is None else Y
    A = np.array([random_pose(rng, t_scale=1.0) for _ in range(n)])
    B = np.array([invert(Y) @ a @ X for a in A])
    return A, B, X, Y


def test_axyb_jacobians_finite_differences():
    rng = np.random.default_rng(0)
    A, B, X, Y = _pairs(rng, 1)
    X = boxplus(X, rng.normal(0, 1e-2, 6))  # away from the solution: non-zero residual
    _r0, JX, JY, JA, JB = axyb_residual_jacobians(A[0], X, B[0], Y)
    h = 1e-6
    for J, which in ((JX, 'X'), (JY, 'Y'), (JA, 'A'), (JB, 'B')):
        for k in range(6):
            d = np.zeros(6)
            d[k] = h
            args = {'A': A[0], 'X': X, 'B': B[0], 'Y': Y}
            ap, am = dict(args), dict(args)
            ap[which] = boxplus(args[which], d)
            am[which] = boxplus(args[which], -d)
            rp = axyb_residual_jacobians(ap['A'], ap['X'], ap['B'], ap['Y'])[0]
            rm = axyb_residual_jacobians(am['A'], am['X'], am['B'], am['Y'])[0]
            assert np.allclose((rp - rm) / (2 * h), J[:, k], atol=1e-6), (which, k)


def test_shah_exact_on_noiseless_pairs():
    rng = np.random.default_rng(1)
    A, B, X, Y = _pairs(rng, 5)
    X1, Y1, cond = shah_axyb(A, B)
    assert np.abs(boxminus(X1, X)).max() < 1e-9 and np.abs(boxminus(Y1, Y)).max() < 1e-9
    assert cond < 1e3


def _noisy(rng, A, B, cA, cB):
    LA, LB = np.linalg.cholesky(cA), np.linalg.cholesky(cB)
    An = np.array([boxplus(a, LA @ rng.normal(size=6)) for a in A])
    Bn = np.array([boxplus(b, LB @ rng.normal(size=6)) for b in B])
    return An, Bn


def test_axyb_covariance_matches_scatter():
    rng = np.random.default_rng(2)
    A, B, X, Y = _pairs(rng, 6)
    cA = np.diag([5e-5 ** 2] * 3 + [1e-4 ** 2] * 3)
    cB = np.diag([2e-5 ** 2] * 3 + [3e-4 ** 2] * 3)
    errs, covs, vfs = [], [], []
    for _ in range(200):
        An, Bn = _noisy(rng, A, B, cA, cB)
        he = solve_axyb(An, Bn, cov_A=cA, cov_B=cB)
        errs.append(np.concatenate([boxminus(he.X, X), boxminus(he.Y, Y)]))
        covs.append(he.cov)
        vfs.append(he.variance_factor)
    E = np.array(errs)
    C = np.mean(covs, axis=0)
    ratio = np.var(E, axis=0) / np.diag(C)
    assert np.all((ratio > 0.7) & (ratio < 1.35)), ratio
    assert 0.85 < np.mean(vfs) < 1.15


def test_axb_weighted_mean():
    rng = np.random.default_rng(3)
    X = random_pose(rng, t_scale=0.1)
    A = np.array([random_pose(rng) for _ in range(10)])
    cA = np.diag([1e-5] * 3 + [1e-4] * 3) ** 2
    cB = np.diag([2e-5] * 3 + [2e-4] * 3) ** 2
    errs = []
    for _ in range(150):
        An = np.array([boxplus(a, np.linalg.cholesky(cA) @ rng.normal(size=6)) for a in A])
        Bn = np.array([boxplus(a @ X, np.linalg.cholesky(cB) @ rng.normal(size=6)) for a in A])
        he = solve_axb(An, Bn, cov_A=cA, cov_B=cB)
        errs.append(boxminus(he.X, X))
    ratio = np.var(errs, axis=0) / np.diag(he.cov)
    assert np.all((ratio > 0.7) & (ratio < 1.4)), ratio


def test_axyb_too_few_poses():
    rng = np.random.default_rng(4)
    A, B, _, _ = _pairs(rng, 2)
    with pytest.raises(DegenerateError, match='too few poses'):
        solve_axyb(A, B)


def test_axyb_rotations_about_one_axis_unobservable():
    rng = np.random.default_rng(5)
    X, Y = random_pose(rng, t_scale=0.1), random_pose(rng)
    axis = np.array([0.0, 0.0, 1.0])
    A = np.array([pose_from_xi(np.r_[rng.normal(size=3), axis * rng.uniform(-2, 2)])
                  for _ in range(8)])
    B = np.array([invert(Y) @ a @ X for a in A])
    with pytest.raises(DegenerateError, match='share one axis'):
        solve_axyb(A, B)


def test_bad_pose_array():
    with pytest.raises(InputError, match='A'):
        solve_axyb(np.eye(4), np.eye(4))


# --- sensor frames ---------------------------------------------------------------------

def test_three_point_frame():
    A, B, C = np.array([1.0, 2, 3]), np.array([1.5, 2, 3]), np.array([1.2, 2.4, 3])
    T = frame_from_3_points(A, B, C)
    check_transform(T)
    assert np.allclose(T[:3, 3], A)
    assert np.allclose(T[:3, 0], [1, 0, 0]) and np.allclose(T[:3, 2], [0, 0, 1])


def test_four_point_frame_midpoint_and_axes():
    # line AB along x at z=0, line CD along y at z=0.1
    A, B = np.array([-0.1, 0, 0]), np.array([0.1, 0, 0])
    C, D = np.array([0, -0.1, 0.1]), np.array([0, 0.1, 0.1])
    T = frame_from_4_points(A, B, C, D)
    check_transform(T)
    assert np.allclose(T[:3, 3], [0, 0, 0.05])
    assert np.allclose(T[:3, 2], [0, 0, 1]) and np.allclose(T[:3, 0], [0, 1, 0])


def test_frame_invariance_under_rigid_motion():
    rng = np.random.default_rng(6)
    P = rng.normal(0, 0.1, (4, 3))
    G = random_pose(rng)
    for m in (3, 4):
        T1 = sensor_frame(P, method=m)
        T2 = sensor_frame(P @ G[:3, :3].T + G[:3, 3], method=m)
        assert np.allclose(G @ T1, T2, atol=1e-12)


@pytest.mark.parametrize('method', [3, 4])
def test_frame_covariance_matches_scatter(method):
    rng = np.random.default_rng(7)
    P = np.array([[-0.1, 0, 0], [0.1, 0, 0.01], [0.02, -0.1, 0.12], [0, 0.1, 0.1]])
    C = np.array([np.diag([3e-5, 4e-5, 5e-5]) ** 2] * 4)
    T0 = sensor_frame(P, method=method)
    cov = sensor_frame_covariance(P, C, method=method)
    E = np.array([boxminus(sensor_frame(P + rng.normal(size=(4, 3)) * [3e-5, 4e-5, 5e-5],
                                        method=method), T0) for _ in range(600)])
    ratio = np.var(E, axis=0) / np.diag(cov)
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio


def test_collinear_and_parallel_refused():
    with pytest.raises(DegenerateError, match='collinear'):
        frame_from_3_points([0, 0, 0], [1, 0, 0], [2, 0, 1e-6])
    with pytest.raises(DegenerateError, match='parallel'):
        frame_from_4_points([0, 0, 0], [1, 0, 0], [0, 1, 1], [1, 1, 1])
    with pytest.raises(DegenerateError, match='intersect'):
        frame_from_4_points([-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0])
