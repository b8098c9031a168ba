"""RLSHS §3.3-3.4: virtual points, distance-constrained adjustment, three-point frame and
the weighted Bursa-Wolf correction (Jacobians by finite differences, covariances by Monte
Carlo, cross-check against the weighted registration)."""

import numpy as np
import pytest
from _synth import random_pose

from lsmetro_ros.core.registration import weighted_rigid
from lsmetro_ros.core.rlshs_calib import (
    VirtualPoint,
    bursa_wolf,
    distance_constrained_adjustment,
    distance_constraints,
    three_point_transform,
    virtual_point,
)
from lsmetro_ros.core.se3 import boxminus, transform_points
from lsmetro_ros.errors import DegenerateError

# an MNCT-like layout (Table 1 of the paper, mm -> m)
MNCT = 1e-3 * np.array([[-6.107, -17.248, -9.555], [-9.334, -6.339, -3.661],
                        [-5.467, 5.741, -9.780], [9.322, 5.707, -10.260],
                        [5.459, -6.167, -4.115], [9.504, -17.260, -10.051]])
VIRT = [VirtualPoint(0, 2, 5, 0.01), VirtualPoint(1, 3, 4, -0.008)]


def test_virtual_point_jacobian_finite_differences():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(3, 3))
    _V, J = virtual_point(*P, height=0.3)
    h = 1e-7
    for a in range(3):
        for k in range(3):
            d = np.zeros((3, 3))
            d[a, k] = h
            Vp, _ = virtual_point(*(P + d), height=0.3)
            Vm, _ = virtual_point(*(P - d), height=0.3)
            assert np.allclose((Vp - Vm) / (2 * h), J[a][:, k], atol=1e-7)


def test_constraint_jacobian_finite_differences():
    rng = np.random.default_rng(1)
    X = MNCT + rng.normal(0, 1e-4, MNCT.shape)
    pairs = [(i, j) for i in range(8) for j in range(i + 1, 8)]
    _d, A = distance_constraints(X, pairs, VIRT)
    h = 1e-8
    for c in range(X.size):
        e = np.zeros(X.size)
        e[c] = h
        dp, _ = distance_constraints(X + e.reshape(X.shape), pairs, VIRT)
        dm, _ = distance_constraints(X - e.reshape(X.shape), pairs, VIRT)
        assert np.allclose((dp - dm) / (2 * h), A[:, c], atol=1e-6)


def test_adjustment_closes_distances_and_reduces_shape_error():
    rng = np.random.default_rng(2)
    T = random_pose(rng, t_scale=4.0)
    true = transform_points(T, MNCT)
    sig = 15e-6
    cov = np.eye(3) * sig ** 2
    before, after = [], []
    for _ in range(40):
        meas = true + rng.normal(0, sig, true.shape)
        adj = distance_constrained_adjustment(meas, cov, MNCT, cov_nominal=np.eye(3) * 1e-12,
                                              virtuals=VIRT)
        assert np.abs(adj.closure_after).max() < 0.05 * np.abs(adj.closure_before).max()
        assert adj.rank == 3 * 6 - 6
        # shape error: residual after the best rigid fit to the truth
        for pts, acc in ((meas, before), (adj.points, after)):
            reg = weighted_rigid(pts, true, cov_a=cov)
            acc.append(np.sqrt(np.mean(reg.residuals_a ** 2)))
    assert np.mean(after) < 0.2 * np.mean(before)


def test_adjusted_covariance_matches_scatter():
    rng = np.random.default_rng(3)
    sig = 20e-6
    cov = np.eye(3) * sig ** 2
    errs, covs = [], []
    for _ in range(400):
        meas = MNCT + rng.normal(0, sig, MNCT.shape)
        adj = distance_constrained_adjustment(meas, cov, MNCT, cov_nominal=np.eye(3) * 1e-14)
        errs.append((adj.points - MNCT).reshape(-1))
        covs.append(adj.cov)
    ratio = np.var(errs, axis=0) / np.diag(np.mean(covs, 0))
    assert np.all((ratio > 0.75) & (ratio < 1.3)), ratio


def test_three_point_transform_exact():
    rng = np.random.default_rng(4)
    T = random_pose(rng)
    assert np.allclose(three_point_transform(MNCT, transform_points(T, MNCT)), T, atol=1e-12)


def test_bursa_wolf_matches_weighted_registration_and_scatter():
    rng = np.random.default_rng(5)
    T = random_pose(rng, t_scale=4.0)
    true_r = transform_points(T, MNCT)
    Cs = np.diag([10e-6, 10e-6, 25e-6]) ** 2
    Cr = np.diag([15e-6, 20e-6, 12e-6]) ** 2
    errs, covs = [], []
    for _ in range(300):
        ps = MNCT + rng.normal(size=MNCT.shape) * np.sqrt(np.diag(Cs))
        pr = true_r + rng.normal(size=MNCT.shape) * np.sqrt(np.diag(Cr))
        bw = bursa_wolf(ps, pr, cov_s=Cs, cov_r=Cr, with_scale=False)
        reg = weighted_rigid(ps, pr, cov_b=Cs, cov_a=Cr)
        assert np.abs(boxminus(bw.T_r_s, reg.T_a_b)).max() < 1e-9
        errs.append(boxminus(bw.T_r_s, T))
        covs.append(bw.cov_pose)
    ratio = np.var(errs, axis=0) / np.diag(np.mean(covs, 0))
    assert np.all((ratio > 0.75) & (ratio < 1.3)), ratio


def test_bursa_wolf_scale():
    rng = np.random.default_rng(6)
    T = random_pose(rng, t_scale=2.0)
    pr = 1.0002 * MNCT @ T[:3, :3].T + T[:3, 3]
    bw = bursa_wolf(MNCT, pr, cov_s=np.eye(3) * 1e-12, cov_r=np.eye(3) * 1e-12)
    assert bw.scale == pytest.approx(1.0002, abs=1e-9)
    assert np.abs(boxminus(bw.T_r_s, T)).max() < 1e-9


def test_bad_inputs():
    with pytest.raises(DegenerateError, match='collinear'):
        virtual_point([0, 0, 0], [1, 0, 0], [2, 0, 0], height=1.0)
    line = np.outer(np.arange(4.0), [1, 0, 0])
    with pytest.raises(DegenerateError, match='collinear'):
        three_point_transform(line, line)
    with pytest.raises(DegenerateError, match='>= 3'):
        bursa_wolf(line[:2], line[:2], cov_s=np.eye(3), cov_r=np.eye(3))
