"""core/verify.py: propagation with shared poses (Monte Carlo), spacing, chi-square, papers'
statistics."""
import numpy as np
import pytest

from lsmetro_ros.core import verify as vf
from lsmetro_ros.core.se3 import boxplus, exp_so3, make_transform
from lsmetro_ros.errors import InputError


def _pose(rng, scale=1.0):
    return make_transform(exp_so3(rng.normal(size=3)), scale * rng.normal(size=3))


def test_propagate_chain_matches_monte_carlo_with_shared_links():
    rng = np.random.default_rng(3)
    T_field, T_cal = _pose(rng, 5.0), _pose(rng, 0.2)
    C_field = np.diag([4e-10] * 3 + [1e-10] * 3)
    C_cal = np.diag([1e-10] * 3 + [4e-9] * 3)
    scans = [(_pose(rng, 1.0), np.diag([2e-10] * 3 + [5e-9] * 3)) for _ in range(3)]
    p_loc = rng.normal(size=(3, 3)) * 0.1
    C_loc = np.array([np.eye(3) * 1e-10] * 3)
    chains = [[vf.ChainLink('field', T_field, C_field), vf.ChainLink(f's{i}', *scans[i]),
               vf.ChainLink('cal', T_cal, C_cal)] for i in range(3)]
    pw, C = vf.propagate_chain(p_loc, C_loc, chains)
    assert np.allclose(pw[0], (T_field @ scans[0][0] @ T_cal @ np.r_[p_loc[0], 1])[:3])
    n = 4000
    samples = np.zeros((n, 9))
    Lf, Lc = np.linalg.cholesky(C_field), np.linalg.cholesky(C_cal)
    Ls = [np.linalg.cholesky(c) for _, c in scans]
    for k in range(n):
        Tf = boxplus(T_field, Lf @ rng.normal(size=6))
        Tc = boxplus(T_cal, Lc @ rng.normal(size=6))
        for i in range(3):
            Ts = boxplus(scans[i][0], Ls[i] @ rng.normal(size=6))
            q = p_loc[i] + 1e-5 * rng.normal(size=3)
            samples[k, 3 * i:3 * i + 3] = (Tf @ Ts @ Tc @ np.r_[q, 1])[:3]
    C_mc = np.cov(samples.T)
    # shared links correlate the points: the off-diagonal blocks are far from zero
    assert np.abs(C[0:3, 3:6]).max() > 0.1 * np.abs(C[0:3, 0:3]).max()
    sd = np.sqrt(np.diag(C))
    corr_err = (C_mc - C) / np.outer(sd, sd)
    assert np.abs(corr_err).max() < 0.1


def test_fuse_joint_and_distance_sigma():
    rng = np.random.default_rng(4)
    x = np.array([[0, 0, 0], [0, 0, 1e-5], [1, 0, 0]], float)
    A = rng.normal(size=(9, 9)) * 1e-5
    S = A @ A.T + np.eye(9) * 1e-10
    labels, fused, C = vf.fuse_joint(x, S, [1, 1, 2])
    assert list(labels) == [1, 2] and fused.shape == (2, 3) and C.shape == (6, 6)
    assert np.allclose(fused[1], x[2])
    L, s = vf.distance_sigma(fused[0], fused[1], C)
    assert L == pytest.approx(np.linalg.norm(fused[0] - fused[1]))
    J = np.r_[(fused[0] - fused[1]) / L, -(fused[0] - fused[1]) / L]
    assert s == pytest.approx(np.sqrt(J @ C @ J))
    with pytest.raises(InputError, match='groups'):
        vf.fuse_joint(x, S, [1, 2])


def test_sphere_spacing_statistics_and_verdict():
    cal = 0.851476
    centres = {}
    errs = [1e-5, -3e-5, 5e-5]
    for i, e in enumerate(errs):
        centres[(f'p{i}', 1)] = np.zeros(3)
        centres[(f'p{i}', 2)] = np.array([cal + e, 0, 0])
    r = vf.sphere_spacing(centres, [('D1', 1, 2, cal)], mpe_limit_m=4e-5)
    d = r.per_distance['D1']
    assert d['mpe'] == pytest.approx(5e-5) and d['me'] == pytest.approx(3e-5)
    assert d['mean'] == pytest.approx(1e-5) and d['n'] == 3
    assert not r.passed and not d['pass']
    assert vf.sphere_spacing(centres, [('D1', 1, 2, cal)], mpe_limit_m=2e-4).passed
    with pytest.raises(InputError, match='mpe_limit_m'):
        vf.sphere_spacing(centres, [('D1', 1, 2, cal)], mpe_limit_m=0)
    with pytest.raises(InputError, match='centres'):
        vf.sphere_spacing(centres, [('D9', 7, 8, 1.0)], mpe_limit_m=1e-4)


def test_chi2_detects_optimistic_and_pessimistic_sigmas():
    rng = np.random.default_rng(5)
    e = rng.normal(size=400) * 2e-5
    assert vf.chi2_test(vf.normalised_errors(e, np.full(400, 2e-5)))['passed']
    assert not vf.chi2_test(vf.normalised_errors(e, np.full(400, 1e-5)))['passed']
    assert not vf.chi2_test(vf.normalised_errors(e, np.full(400, 4e-5)))['passed']
    with pytest.raises(InputError, match='sigmas'):
        vf.normalised_errors(e, np.zeros(400))


def test_chen_budget_reproduces_eq16_with_paper_terms():
    dw = vf.tracker_adm_error(0.560)
    assert dw == pytest.approx(10.616e-6)
    b = vf.chen_error_budget(delta_w=dw, delta_s=0.05e-3, delta_R=0.0816e-3)
    assert b['total'] * 1e3 == pytest.approx(0.0963, abs=5e-5)
    with pytest.raises(InputError, match='delta_s'):
        vf.chen_error_budget(delta_w=dw, delta_s=-1.0)


def test_igps_statistics_and_cross_distances():
    a = np.eye(3)
    t = a + np.array([[3e-5, 0, 0], [0, -4e-5, 0], [0, 0, 0]])
    al = vf.alignment_errors(a, t)
    assert np.allclose(al['e3d'], [3e-5, 4e-5, 0])
    s = vf.error_statistics([-0.1, 0.2, 0.15])
    assert s['max'] == pytest.approx(0.2) and s['avg'] == pytest.approx(0.15)
    d = vf.cross_distances(np.zeros((4, 3)), np.ones((4, 3)))
    assert len(d) == 16 and d[0][0] == "A-A'" and d[-1][0] == "D-D'"
    assert d[5][1] == pytest.approx(np.sqrt(3))
    st = vf.length_statistics([1.0001, 0.9999, 1.0003], 1.0)
    assert st['max_abs_error'] == pytest.approx(3e-4) and st['n'] == 3
