"""The network adjustment core (issue 4): Jacobians, covariance, datum, quality, outliers."""
import numpy as np
import pytest
from _synth import full_size

from lsmetro_ros.core import network as nw
from lsmetro_ros.core.network_synth import make_network
from lsmetro_ros.core.se3 import boxminus, boxplus
from lsmetro_ros.errors import DegenerateError


def _perturbed_start(net, seed=7, dt=1e-3, dr=1e-4):
    rng = np.random.default_rng(seed)
    T0 = net.T_world_tracker.copy()
    for k in range(1, len(T0)):
        T0[k] = boxplus(T0[k], np.r_[rng.normal(scale=dt, size=3), rng.normal(scale=dr, size=3)])
    return T0, net.X_world + rng.normal(scale=dt, size=net.X_world.shape)


# ------------------------------------------------------------------ Jacobians

def test_observation_jacobians_match_finite_differences():
    net = make_network(stations=3, gcps=10, seed=3)
    T, X, obs = net.T_world_tracker, net.X_world, net.obs
    _rae, Js, Jx = nw.predict_observations(T, X, obs)
    h = 1e-6
    for m in range(0, len(obs), 7):
        k, i = obs.station[m], obs.gcp[m]
        for a in range(6):
            d = np.zeros(6)
            d[a] = h
            Tp, Tm = T.copy(), T.copy()
            Tp[k], Tm[k] = boxplus(T[k], d), boxplus(T[k], -d)
            num = (nw.predict_observations(Tp, X, obs)[0][m]
                   - nw.predict_observations(Tm, X, obs)[0][m]) / (2 * h)
            np.testing.assert_allclose(Js[m, :, a], num, rtol=1e-5, atol=1e-9)
        for a in range(3):
            Xp, Xm = X.copy(), X.copy()
            Xp[i, a] += h
            Xm[i, a] -= h
            num = (nw.predict_observations(T, Xp, obs)[0][m]
                   - nw.predict_observations(T, Xm, obs)[0][m]) / (2 * h)
            np.testing.assert_allclose(Jx[m, :, a], num, rtol=1e-5, atol=1e-9)


def test_spherical_and_bar_jacobians_match_finite_differences():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(20, 3)) * 5
    J = nw.spherical_jacobian(p)
    h = 1e-6
    for a in range(3):
        d = np.zeros(3)
        d[a] = h
        num = (nw.spherical_from_cartesian(p + d) - nw.spherical_from_cartesian(p - d)) / (2 * h)
        np.testing.assert_allclose(J[:, :, a], num, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(nw.cartesian_from_spherical(nw.spherical_from_cartesian(p)), p,
                               atol=1e-12)
    net = make_network(stations=3, gcps=8, seed=1)
    _L, u = nw.predict_bars(net.X_world, net.bars)
    for a in range(3):
        Xp, Xm = net.X_world.copy(), net.X_world.copy()
        Xp[net.bars.i, a] += h
        Xm[net.bars.i, a] -= h
        # the bars' i ends move together; take the bars whose i end is unique
        first = np.unique(net.bars.i, return_index=True)[1]
        num = (nw.predict_bars(Xp, net.bars)[0] - nw.predict_bars(Xm, net.bars)[0]) / (2 * h)
        only = [b for b in first if np.sum(net.bars.i == net.bars.i[b]) == 1
                and net.bars.j[b] not in net.bars.i]
        np.testing.assert_allclose(num[only], u[only, a], rtol=1e-6, atol=1e-9)


def test_fit_station_jacobian_and_covariance_by_monte_carlo():
    from lsmetro_ros.core.fieldbuild import fit_station

    rng = np.random.default_rng(5)
    q = rng.uniform(-3, 3, size=(12, 3))
    T = boxplus(np.eye(4), [1.0, 2.0, 0.3, 0.1, -0.2, 0.5])
    C = np.repeat((np.diag([4.0, 1.0, 9.0]) * 1e-10)[None], len(q), axis=0)
    Xw = q @ T[:3, :3].T + T[:3, 3]
    deltas = []
    cov = None
    for _ in range(400):
        noisy = q + rng.multivariate_normal(np.zeros(3), C[0], size=len(q))
        Tf, cov = fit_station(noisy, C, Xw)
        deltas.append(boxminus(Tf, T))
    emp = np.cov(np.array(deltas).T)
    np.testing.assert_allclose(np.sqrt(np.diag(emp)), np.sqrt(np.diag(cov)), rtol=0.15)


# ------------------------------------------------------------------ adjustment

def test_bundle_converges_from_a_perturbed_start_and_meets_its_crlb():
    ratios = []
    for seed in range(4):
        net = make_network(seed=seed)
        T0, X0 = _perturbed_start(net)
        res = nw.adjust_bundle(net.obs, net.bars, T0, X0)
        assert res.iterations < 10
        assert np.array_equal(res.T_world_tracker[0], T0[0])  # station 1 held
        err = np.linalg.norm(res.X_world - net.X_world, axis=1)
        _, cx = nw.bundle_covariance(net.obs, net.bars, net.T_world_tracker, net.X_world)
        ratios.append(np.sqrt(np.mean(err ** 2)) / np.sqrt(np.mean(np.trace(cx, axis1=1,
                                                                              axis2=2))))
        r = res.redundancy[np.isfinite(res.redundancy)]
        assert np.all((r >= 0) & (r <= 1))
        # the redundancy numbers add up to the degrees of freedom
        assert abs(r.sum() + res.bar_redundancy.sum() - res.dof) < 1e-6 * res.dof
    assert 0.6 < np.mean(ratios) < 1.4, ratios


@pytest.mark.parametrize('datum', ['station1', 'free'])
def test_reported_covariance_matches_monte_carlo_scatter(datum):
    """One network measured again and again: the scatter of the estimates over noise seeds
    against the reported covariance (GCP variances, station 3's pose variances)."""
    seeds = 400 if full_size() else 150
    E, D = [], []
    res = None
    for s in range(seeds):
        net = make_network(stations=4, gcps=24, seed=11, noise_seed=s)
        res = nw.adjust_bundle(net.obs, net.bars, net.T_world_tracker, net.X_world,
                               datum=datum, snooping=False, reference_X=net.X_world)
        E.append(res.X_world - net.X_world)
        D.append(boxminus(res.T_world_tracker[2], net.T_world_tracker[2]))
    E, D = np.array(E), np.array(D)
    var_gcp = np.mean(E ** 2, axis=0)                        # (N, 3), zero-mean errors
    ratio = var_gcp / np.diagonal(res.cov_gcp, axis1=1, axis2=2)
    assert abs(ratio.mean() - 1.0) < 0.12, ratio.mean()
    ratio_s = np.mean(D ** 2, axis=0) / np.diag(res.cov_station[2])
    assert np.all(np.abs(ratio_s - 1.0) < 0.35), ratio_s
    # and the estimates are unbiased: mean error well inside its standard error
    assert np.all(np.abs(E.mean(0)) < 5 * np.sqrt(var_gcp / seeds))


def test_free_datum_satisfies_the_inner_constraints_and_minimum_trace():
    net = make_network(seed=2)
    r1 = nw.adjust_bundle(net.obs, net.bars, net.T_world_tracker, net.X_world)
    rf = nw.adjust_bundle(net.obs, net.bars, net.T_world_tracker, net.X_world, datum='free')
    # minimum trace: the free datum's GCP covariance trace is below station 1's
    assert np.trace(rf.cov_gcp.sum(0)) < np.trace(r1.cov_gcp.sum(0))
    # inner constraints on the values: centroid and rotation of the GCPs w.r.t. the
    # reference (the start values) are zero
    d = rf.X_world - net.X_world
    assert np.abs(d.mean(axis=0)).max() < 1e-12
    assert np.abs(np.cross(net.X_world - net.X_world.mean(0), d).sum(0)).max() < 1e-9
    # geometry (distances) identical between datums
    d1 = np.linalg.norm(r1.X_world[:, None] - r1.X_world[None], axis=2)
    df = np.linalg.norm(rf.X_world[:, None] - rf.X_world[None], axis=2)
    assert np.abs(d1 - df).max() < 1e-9


def test_bar_constraints_mode_holds_the_lengths_exactly():
    net = make_network(seed=4)
    res = nw.adjust_bundle(net.obs, net.bars, net.T_world_tracker, net.X_world,
                           bar_mode='constraint', snooping=False)
    sub = nw.subset_bars(net.bars, nw.independent_bars(net.bars, net.X_world))
    L, _ = nw.predict_bars(res.X_world, sub)
    assert np.abs(L - sub.length).max() < 1e-10
    assert 0.7 < res.variance_factor < 1.3


def test_chi2_passes_at_correct_noise_and_fails_when_understated_3x():
    passed = []
    for seed in range(6):
        net = make_network(seed=seed)
        res = nw.adjust_bundle(net.obs, net.bars, net.T_world_tracker, net.X_world,
                               snooping=False)
        passed.append(res.chi2_test_passed)
        under = net.obs.copy()
        under.sigma /= 3.0
        bars = nw.Bars(net.bars.i, net.bars.j, net.bars.length, net.bars.sigma / 3.0)
        r3 = nw.adjust_bundle(under, bars, net.T_world_tracker, net.X_world, snooping=False)
        assert not r3.chi2_test_passed
        assert 6.0 < r3.variance_factor < 12.0
    assert sum(passed) >= 4  # 95 % test: at most an occasional failure


def test_data_snooping_finds_every_gross_error():
    for seed in range(3):
        clean = make_network(seed=seed, noise_seed=seed)
        net = make_network(seed=seed, noise_seed=seed, gross_fraction=0.02)
        assert net.gross.any()
        T0, X0 = _perturbed_start(net)
        res = nw.adjust_bundle(net.obs, net.bars, T0, X0)
        found = {(r['index']) for r in res.removed}
        bad = set(np.flatnonzero(net.gross.any(axis=1)).tolist())
        assert bad <= found, (bad, res.removed)
        rc = nw.adjust_bundle(clean.obs, clean.bars, T0, X0)
        e = np.sqrt(np.mean(np.sum((res.X_world - clean.X_world) ** 2, 1)))
        ec = np.sqrt(np.mean(np.sum((rc.X_world - clean.X_world) ** 2, 1)))
        assert e < 1.1 * ec + 1e-6, (e, ec)


def test_huber_option_downweights_gross_errors():
    net = make_network(seed=1, gross_fraction=0.02)
    clean = make_network(seed=1)
    r_ls = nw.adjust_bundle(net.obs, net.bars, net.T_world_tracker, net.X_world,
                            snooping=False)
    r_h = nw.adjust_bundle(net.obs, net.bars, net.T_world_tracker, net.X_world,
                           snooping=False, robust='huber')
    e_ls = np.linalg.norm(r_ls.X_world - clean.X_world, axis=1).max()
    e_h = np.linalg.norm(r_h.X_world - clean.X_world, axis=1).max()
    assert e_h < 0.5 * e_ls


def test_degenerate_networks_name_the_culprit():
    net = make_network(stations=3, gcps=16, seed=0)
    obs = net.obs.copy()
    keep = ~((obs.station == 2) & (obs.gcp > 1))
    few = nw.TrackerObservations(obs.station[keep], obs.gcp[keep], obs.rae[keep],
                                 obs.sigma[keep])
    with pytest.raises(DegenerateError, match='station tracker_3 sees 2 GCP'):
        nw.adjust_bundle(few, net.bars, net.T_world_tracker, net.X_world)
    unseen = nw.TrackerObservations(obs.station[obs.gcp != 5], obs.gcp[obs.gcp != 5],
                                    obs.rae[obs.gcp != 5], obs.sigma[obs.gcp != 5])
    with pytest.raises(DegenerateError, match=r'GCP\(s\) \[5\]'):
        nw.adjust_bundle(unseen, nw.Bars.empty(), net.T_world_tracker, net.X_world)


@pytest.mark.slow
def test_full_size_network_under_60_s():
    import time

    net = make_network(stations=50, gcps=2000, visibility=0.2, size=(40, 30, 5), seed=1)
    T0, X0 = _perturbed_start(net, dt=1e-4, dr=2e-5)
    t = time.perf_counter()
    res = nw.adjust_bundle(net.obs, net.bars, T0, X0)
    assert time.perf_counter() - t < 60.0
    assert 0.9 < res.variance_factor < 1.1


def test_reduced_size_network_is_fast():
    import time

    net = make_network(stations=12, gcps=200, visibility=0.5, size=(20, 10, 4), seed=1)
    T0, X0 = _perturbed_start(net, dt=1e-4, dr=2e-5)
    t = time.perf_counter()
    res = nw.adjust_bundle(net.obs, net.bars, T0, X0)
    assert time.perf_counter() - t < 10.0
    assert 0.85 < res.variance_factor < 1.15


def test_range_model_and_datum_generators_match_finite_differences():
    from lsmetro_ros.core.fieldbuild import range_model

    net = make_network(stations=3, gcps=8, seed=2)
    c = net.T_world_tracker[:, :3, 3]
    X = net.X_world
    _L, A = range_model(c, X, net.obs.station, net.obs.gcp)
    x0 = np.concatenate([c.ravel(), X.ravel()])
    h = 1e-6
    for j in range(0, x0.size, 5):
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        num = (range_model(xp[:9].reshape(3, 3), xp[9:].reshape(-1, 3), net.obs.station,
                           net.obs.gcp)[0]
               - range_model(xm[:9].reshape(3, 3), xm[9:].reshape(-1, 3), net.obs.station,
                             net.obs.gcp)[0]) / (2 * h)
        np.testing.assert_allclose(A[:, j], num, atol=1e-8)
    # the rigid-motion generators of the free datum: a small world motion delta moves the
    # station perturbations by Gs delta and the GCPs by Gx delta
    T = net.T_world_tracker
    Gs, Gx = nw._datum_G(T, X)
    delta = np.array([1e-6, -2e-6, 3e-6, 2e-7, -1e-7, 3e-7])
    M = boxplus(np.eye(4), delta)
    for k in range(3):
        np.testing.assert_allclose(boxminus(M @ T[k], T[k]), Gs[k] @ delta, atol=1e-11)
    np.testing.assert_allclose(X @ M[:3, :3].T + M[:3, 3] - X, Gx @ delta, atol=1e-11)


def test_a_gcp_seen_by_one_station_is_uncontrolled_not_an_outlier():
    net = make_network(stations=3, gcps=16, seed=6)
    o = net.obs
    only = (o.gcp == 15) & (o.station != 1)
    keep = ~only
    obs = nw.TrackerObservations(o.station[keep], o.gcp[keep], o.rae[keep], o.sigma[keep])
    res = nw.adjust_bundle(obs, nw.Bars.empty(), net.T_world_tracker, net.X_world)
    m = np.flatnonzero(obs.gcp == 15)
    assert m.size == 1
    assert np.all(res.redundancy[m] < 1e-6) and np.all(np.isnan(res.w[m]))
    assert not any(r['gcp'] == 15 for r in res.removed)


def test_no_convergence_is_an_error_not_a_field():
    from lsmetro_ros.errors import ConvergenceError

    net = make_network(seed=3)
    T0, X0 = _perturbed_start(net, dt=5e-3, dr=1e-3)
    with pytest.raises(ConvergenceError, match='did not converge in 1 iterations'):
        nw.adjust_bundle(net.obs, net.bars, T0, X0, max_iter=1)
