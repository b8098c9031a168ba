"""The least-squares engine (core/lsq.py), once for all its users: the finite-difference
Jacobian helper against an analytic model, covariance against Monte Carlo scatter, the two
datum kinds, data snooping finding a planted blunder, robust weights, dense == sparse."""
import numpy as np
import pytest
import scipy.sparse as sp

from lsmetro_ros.core.lsq import (
    Adjustment,
    numerical_jacobian,
    snoop,
    solve,
)
from lsmetro_ros.core.se3 import boxplus, pose_from_xi, transform_points
from lsmetro_ros.errors import DegenerateError, PoorlyDetermined


def _decay(t, y, sigma):
    """y = a exp(-b t) + c: whitened residuals and Jacobian."""
    def residuals(x):
        a, b, c = x
        e = np.exp(-b * t)
        r = (y - (a * e + c)) / sigma
        J = -np.c_[e, -a * t * e, np.ones_like(t)] / sigma
        return J, r, None
    return residuals


def _add(x, d):
    return np.asarray(x, float) + d


def test_numerical_jacobian_helper_matches_analytic_models():
    t = np.linspace(0, 3, 25)
    res = _decay(t, 2 * np.exp(-0.7 * t) + 0.3, 0.01)
    x = np.array([1.9, 0.65, 0.35])
    J, _, _ = res(x)
    Jn = numerical_jacobian(lambda v: res(v)[1], x)
    np.testing.assert_allclose(Jn, J, rtol=1e-6, atol=1e-6)
    # a pose/point chain of the Adjustment, on its manifold (boxplus)
    rng = np.random.default_rng(0)
    adj = Adjustment()
    adj.add_pose('A', pose_from_xi(rng.normal(size=6)))
    adj.add_pose('B', pose_from_xi(rng.normal(size=6) * 0.3))
    adj.add_point('p', rng.normal(size=3) * 0.1)
    C = np.array([[4e-10, 1e-10, 0], [1e-10, 2e-10, 0], [0, 0, 9e-10]])
    adj.point_obs([0.1, 0.2, 0.3], C, [('A', 1), ('B', -1)], 'p')
    adj.pose_prior('B', pose_from_xi(rng.normal(size=6) * 0.3), np.eye(6) * 1e-6)
    idx, n = adj._index()
    state = (adj.poses, adj.points)
    J, _, _ = adj.whitened(state)
    Jn = numerical_jacobian(lambda s: adj.whitened(s)[1], state, n=n, h=1e-7,
                            retract=lambda s, d: adj._apply(d, idx, s))
    np.testing.assert_allclose(Jn, J, rtol=1e-4, atol=1e-2)   # whitened units (1/sigma)
    with pytest.raises(Exception, match='n'):
        numerical_jacobian(lambda s: s, state, retract=lambda s, d: s)


def test_covariance_and_variance_factor_match_monte_carlo():
    rng = np.random.default_rng(1)
    t = np.linspace(0, 3, 30)
    truth = np.array([2.0, 0.7, 0.3])
    sigma = 0.02
    errs, covs, vfs = [], [], []
    for _ in range(300):
        y = truth[0] * np.exp(-truth[1] * t) + truth[2] + rng.normal(0, sigma, t.size)
        r = solve(_decay(t, y, sigma), _add, np.array([1.5, 1.0, 0.0]))
        errs.append(r.state - truth)
        covs.append(r.cov)
        vfs.append(r.variance_factor)
    ratio = np.var(errs, axis=0) / np.diag(np.mean(covs, axis=0))
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio   # 300 trials: +-16 % at 2 sigma
    assert 0.9 < np.mean(vfs) < 1.1
    assert r.dof == 27


def _levelling(rng, n=6, blunder=None):
    """Heights h_i from height differences (relative only: a 1-dof datum defect)."""
    h = rng.normal(size=n)
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    sig = 1e-3
    d = np.array([h[j] - h[i] for i, j in pairs]) + rng.normal(0, sig, len(pairs))
    if blunder is not None:
        d[blunder] += 20 * sig
    A = np.zeros((len(pairs), n))
    for k, (i, j) in enumerate(pairs):
        A[k, i], A[k, j] = -1.0, 1.0

    def residuals(x, sparse=False):
        J = -A / sig
        return (sp.csr_matrix(J) if sparse else J), (d - A @ x) / sig, None
    return h, residuals, A


def test_datum_fixed_and_inner_agree_on_what_is_determined():
    rng = np.random.default_rng(2)
    h, res, A = _levelling(rng)
    x0 = h + rng.normal(0, 0.01, h.size)
    with pytest.raises(PoorlyDetermined, match='poorly determined'):
        solve(res, _add, x0)
    fixed = solve(res, _add, x0, datum=('fixed', [0]))
    inner = solve(res, _add, x0, datum=('inner', np.ones((h.size, 1))))
    assert fixed.state[0] == x0[0] and np.allclose(fixed.cov[0], 0)
    # inner constraints: the minimum-norm solution keeps the start's mean height, and its
    # covariance has the defect in its null space
    assert inner.state.mean() == pytest.approx(x0.mean(), abs=1e-12)
    assert np.abs(inner.cov @ np.ones(h.size)).max() < 1e-12 * np.abs(inner.cov).max()
    # the determined quantities (differences) and their variances agree
    D = np.eye(h.size)[1:] - np.eye(h.size)[:-1]
    np.testing.assert_allclose(D @ fixed.state, D @ inner.state, atol=1e-12)
    np.testing.assert_allclose(D @ fixed.cov @ D.T, D @ inner.cov @ D.T, rtol=1e-8, atol=1e-20)
    assert fixed.dof == inner.dof == A.shape[0] - (h.size - 1)


def test_snooping_finds_a_planted_blunder_and_leaves_a_clean_set():
    rng = np.random.default_rng(3)
    h, res, _ = _levelling(rng, n=7, blunder=5)
    r = solve(res, _add, h, datum=('fixed', [0]))
    sn = snoop(r)
    assert sn.suspects()[0] == 5
    assert abs(sn.w[5]) > sn.critical
    assert sn.group_p[5] < 1e-3
    assert np.all((sn.q > 0) & (sn.q < 1))
    assert sn.q.sum() == pytest.approx(r.dof, rel=1e-9)   # redundancy numbers sum to dof
    clean = snoop(solve(_levelling(np.random.default_rng(4), n=7)[1], _add, h,
                        datum=('fixed', [0])))
    assert clean.suspects().size == 0


def test_robust_weights_downweight_the_blunder():
    rng = np.random.default_rng(5)
    h, res, _ = _levelling(rng, n=7, blunder=5)
    x0 = h + 0.01
    x0[0] = h[0]
    plain = solve(res, _add, x0, datum=('fixed', [0]))
    rob = solve(res, _add, x0, datum=('fixed', [0]), robust=1.5)
    assert rob.weights[5] < 0.2 and np.all(np.delete(rob.weights, 5) > 0.5)
    assert np.abs(rob.state - h).max() < np.abs(plain.state - h).max()


def test_dense_and_sparse_back_ends_agree():
    rng = np.random.default_rng(6)
    h, res, _ = _levelling(rng, n=8)
    x0 = h + rng.normal(0, 0.01, h.size)
    x0[0] = h[0]
    blocks = [(1, 3), (5, 2)]
    de = solve(res, _add, x0, datum=('fixed', [0]), blocks=blocks)
    spr = solve(lambda x: res(x, sparse=True), _add, x0, datum=('fixed', [0]), blocks=blocks,
                backend='sparse')
    np.testing.assert_allclose(spr.state, de.state, atol=1e-12)
    assert spr.chi2 == pytest.approx(de.chi2, rel=1e-10)
    for b in blocks:
        np.testing.assert_allclose(spr.blocks[b], de.blocks[b], rtol=1e-9)
    assert spr.cov is None


def test_adjustment_on_the_engine_refuses_too_few_observations():
    adj = Adjustment()
    adj.add_pose('A', np.eye(4))
    adj.point_obs(np.zeros(3), np.eye(3), [('A', 1)], np.zeros(3))
    with pytest.raises(DegenerateError, match='observations for 6 unknowns'):
        adj.solve()


def test_adjustment_recovers_a_pose():
    rng = np.random.default_rng(7)
    T = pose_from_xi(rng.normal(size=6))
    P = rng.normal(size=(6, 3))
    adj = Adjustment()
    adj.add_pose('T', boxplus(T, rng.normal(0, 0.01, 6)))
    C = np.eye(3) * 1e-10
    for p, y in zip(P, transform_points(T, P), strict=True):
        adj.point_obs(y + rng.normal(0, 1e-5, 3), C, [('T', 1)], p)
    r = adj.solve()
    assert r.dof == 12 and np.abs(r.poses['T'] - T).max() < 1e-4
    assert adj.last.iterations == r.iterations
