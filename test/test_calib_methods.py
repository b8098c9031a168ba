"""The calibration methods: the adjustment engine (Jacobians by finite differences,
covariance by Monte Carlo), the MNCT run of the simulated cell end to end (reduced), the
sphere identification with a symmetric target, and every bad input by name."""

import numpy as np
import pytest
from _synth import full_size, random_pose
from scipy.stats import chi2

from lsmetro_ros.core.calibration import (
    Adjustment,
    MnctData,
    MnctPosition,
    calibrate,
    calibrate_mnct,
    match_to_nominal,
    mnct_data_from_events,
)
from lsmetro_ros.core.se3 import boxminus, boxplus, invert, transform_points
from lsmetro_ros.errors import DegenerateError, InputError


def _chain_problem(rng):
    adj = Adjustment()
    A, B = random_pose(rng), random_pose(rng, t_scale=0.2)
    adj.add_pose('A', A)
    adj.add_pose('B', B)
    adj.add_point('p', rng.normal(size=3) * 0.1)
    return adj


def test_chain_jacobian_finite_differences():
    rng = np.random.default_rng(0)
    adj = _chain_problem(rng)
    chains = [[('A', 1)], [('A', -1)], [('B', -1), ('A', 1)], [('A', 1), ('B', -1), ('A', -1)]]
    idx, npar = adj._index()
    h = 1e-7
    for chain in chains:
        _, J = adj._point_jac(adj.poses, adj.points, chain, 'p', idx, npar)
        for k in range(npar):
            d = np.zeros(npar)
            d[k] = h
            pp, qp = adj._apply(d, idx)
            pm, qm = adj._apply(-d, idx)
            yp, _ = adj.chain_point(pp, qp, chain, 'p')
            ym, _ = adj.chain_point(pm, qm, chain, 'p')
            assert np.allclose((yp - ym) / (2 * h), J[:, k], atol=2e-7), (chain, k)


def test_pose_prior_jacobian_finite_differences():
    rng = np.random.default_rng(1)
    adj = _chain_problem(rng)
    Tm = boxplus(adj.poses['A'], rng.normal(0, 0.05, 6))
    adj.pose_prior('A', Tm, np.eye(6))
    idx, npar = adj._index()
    _H, g, _, _ = adj.linearise()
    # g = J^T r with W = I: compare with the finite-difference gradient of 0.5 |r|^2
    h = 1e-7
    for k in range(6):
        d = np.zeros(npar)
        d[k] = h
        fp = 0.5 * np.sum(boxminus(Tm, adj._apply(d, idx)[0]['A']) ** 2)
        fm = 0.5 * np.sum(boxminus(Tm, adj._apply(-d, idx)[0]['A']) ** 2)
        assert (fp - fm) / (2 * h) == pytest.approx(g[k], abs=1e-7)


def test_adjustment_covariance_matches_scatter():
    """Two stations see 5 points; a chain observation ties them: Monte Carlo vs cov."""
    rng = np.random.default_rng(2)
    T1 = random_pose(rng, t_scale=2.0)
    X = random_pose(rng, t_scale=0.2)
    P = rng.uniform(-0.05, 0.05, (5, 3))
    C1 = np.diag([2e-5, 3e-5, 1e-5]) ** 2
    C2 = np.diag([1e-5, 1e-5, 4e-5]) ** 2
    errs, covs = [], []
    for _ in range(80):
        adj = Adjustment()
        adj.add_pose('T1', boxplus(T1, rng.normal(0, 1e-3, 6)))
        adj.add_pose('X', boxplus(X, rng.normal(0, 1e-3, 6)))
        for i, p in enumerate(P):
            adj.add_point(f'p{i}', p + rng.normal(0, 1e-3, 3))
            adj.point_prior(f'p{i}', p + rng.normal(0, 1e-6, 3), np.eye(3) * 1e-12)
            y1 = transform_points(T1, p[None])[0] + np.sqrt(np.diag(C1)) * rng.normal(size=3)
            adj.point_obs(y1, C1, [('T1', 1)], f'p{i}')
            y2 = transform_points(invert(X) @ invert(T1), transform_points(T1, p[None]))[0]
            y2 = y2 + np.sqrt(np.diag(C2)) * rng.normal(size=3)
            adj.point_obs(y2, C2, [('X', -1)], f'p{i}')
        res = adj.solve()
        errs.append(boxminus(res.poses['X'], X))
        covs.append(res.block('X'))
    ratio = np.var(errs, axis=0) / np.diag(np.mean(covs, axis=0))
    assert np.all((ratio > 0.6) & (ratio < 1.5)), ratio  # 80 trials: +-30 % at 2 sigma


def test_too_few_observations_refused():
    adj = Adjustment()
    adj.add_pose('A', np.eye(4))
    adj.point_obs(np.zeros(3), np.eye(3), [('A', 1)], np.zeros(3))
    with pytest.raises(DegenerateError, match='observations for 6 unknowns'):
        adj.solve()


def test_unknown_names_refused():
    adj = Adjustment()
    adj.add_pose('A', np.eye(4))
    with pytest.raises(InputError, match='chain'):
        adj.point_obs(np.zeros(3), np.eye(3), [('B', 1)], np.zeros(3))
    with pytest.raises(InputError, match='name'):
        adj.add_point('A', np.zeros(3))


# --- sphere identification ---------------------------------------------------------------

NOM = {1: np.array([-0.0075, -0.01725, 0.0]), 2: np.array([0.0075, -0.01725, 0.006]),
       3: np.array([-0.0075, -0.00575, 0.006]), 4: np.array([0.0075, -0.00575, 0.0]),
       5: np.array([0.002, 0.012, 0.0045])}  # no symmetry


def test_match_to_nominal_recovers_ids():
    rng = np.random.default_rng(3)
    T = random_pose(rng)
    ids = [4, 1, 5, 2]
    pts = transform_points(T, np.array([NOM[i] for i in ids])) + rng.normal(0, 5e-6, (4, 3))
    best_ids, rms = match_to_nominal(pts, NOM)[0]
    assert list(best_ids) == ids and rms < 2e-5


def test_match_to_nominal_refuses_foreign_points():
    rng = np.random.default_rng(4)
    with pytest.raises(DegenerateError, match='match no subset'):
        match_to_nominal(rng.uniform(-0.1, 0.1, (4, 3)), NOM)
    with pytest.raises(DegenerateError, match='>= 3 centres'):
        match_to_nominal(np.zeros((2, 3)), NOM)


# --- the MNCT run of the simulated cell ------------------------------------------------------

@pytest.fixture(scope='module')
def mnct_run():
    from lsmetro_ros.sim.cell import Cell

    # reduced form: each cloud a seeded 25k-point subset (the fits are ~5x faster)
    cell = Cell('rlshs-mnct', seed=3, max_points=None if full_size() else 25000)
    data = mnct_data_from_events(cell.events(), cell.certificates())
    return data, cell.truth()


@pytest.mark.parametrize('method', ['conventional', 'rlshs-mnct', 'lsmetro'])
def test_mnct_methods_end_to_end(mnct_run, method):
    data, truth = mnct_run
    assert len(data.positions) == 3
    assert all(len(p.scanner) == 8 and len(p.tracker_ics) == 4 for p in data.positions)
    r = calibrate(method, data, truth=truth)
    rep = r.report
    for key in ('method', 'calibration_error_mm', 'rotation_error_deg', 'translation_error_mm',
                'crlb_ratio'):
        assert key in rep
    assert rep['method'] == method
    assert 0.003 < rep['calibration_error_mm']['mean'] < 0.1
    # errors against truth, in CRLB units. Every method is close to efficient here
    # (docs/calibration.md, 20 seeds: crlb_ratio 0.92-1.04), so one seed's e^T CRLB^-1 e is
    # about chi-square(6): below its 99.9 % point 22.46 (seed 3: 4.3, 3.8, 4.6 for
    # conventional, rlshs-mnct, lsmetro; crlb_ratio 0.85, 0.79, 0.88).  The translation's
    # |e|^2 / trace(CRLB_t) stays below chi-square(1)'s 99.9 % point 10.8 whatever the shape
    # of CRLB_t (|e| / sigma < 3.3; seed 3: 1.08, 0.99, 0.96)
    assert rep['mahalanobis_sq'] < chi2.ppf(0.999, 6), rep['mahalanobis_sq']
    assert rep['crlb_ratio'] == pytest.approx(np.sqrt(rep['mahalanobis_sq'] / 6))
    assert rep['translation_error_mm'] < 3.3 * rep['crlb_sigma_translation_mm']
    assert np.all(np.linalg.eigvalsh(r.cov) > 0)


def test_lsmetro_variance_factor_and_covariance(mnct_run):
    data, truth = mnct_run
    r = calibrate('lsmetro', data, truth=truth)
    assert 0.6 < r.residuals['variance_factor'] < 1.6
    # reported covariance = CRLB evaluated at the estimate (close to the truth's)
    assert r.report['sigma_translation_mm'] == pytest.approx(
        r.report['crlb_sigma_translation_mm'], rel=0.05)


def test_one_position_is_too_few(mnct_run):
    data, _ = mnct_run
    from lsmetro_ros.core.calibration import resolve_symmetry

    one = MnctData([data.positions[0]], data.mnct_nominal, data.mnct_sigma, data.ics_nominal,
                   data.ics_sigma, data.ball_radius)
    with pytest.raises(DegenerateError, match='too few poses'):
        resolve_symmetry(one)


def test_collinear_centres_refused(mnct_run):
    data, _ = mnct_run
    p0 = data.positions[0]
    line = {i: (np.array([0.01 * k, 0.0, 0.1]), np.eye(3) * 1e-12)
            for k, i in enumerate(sorted(p0.scanner))}
    bad = MnctPosition(p0.station, p0.tracker_mnct, p0.tracker_ics, line, 1)
    d = MnctData([bad] + data.positions[1:], data.mnct_nominal, data.mnct_sigma,
                 data.ics_nominal, data.ics_sigma, data.ball_radius)
    with pytest.raises(DegenerateError, match='collinear'):
        calibrate_mnct(d, 'lsmetro')


def test_unknown_method_refused(mnct_run):
    data, _ = mnct_run
    with pytest.raises(InputError, match='method'):
        calibrate('best-guess', data)
    with pytest.raises(InputError, match='MNCT method'):
        calibrate('igps-tracker', data)


def test_no_positions_refused():
    from lsmetro_ros.sim.cell import Cell

    cert = Cell('rlshs-mnct', seed=0).certificates()
    with pytest.raises(DegenerateError, match='too few poses'):
        mnct_data_from_events([], cert)
    with pytest.raises(InputError, match='MNCT artifact'):
        mnct_data_from_events([], {'artifacts': {}})


def test_reduced_form_of_the_study_targets(mnct_run):
    """Reduced form of test_calib_study (one seed): ours has the smallest paper measure and
    a CRLB-sized error; the 20-seed orders are asserted there."""
    data, truth = mnct_run
    reps = {m: calibrate(m, data, truth=truth).report
            for m in ('conventional', 'rlshs-mnct', 'lsmetro')}
    ls = reps['lsmetro']
    for m in ('conventional', 'rlshs-mnct'):
        assert ls['calibration_error_mm']['mean'] < reps[m]['calibration_error_mm']['mean']
        assert reps[m]['calibration_error_mm']['mean'] > reps[m]['true_calibration_error_mm'] \
            * 0.5
    assert ls['crlb_ratio'] < 2.5
