"""The joint covariance of key features (core/feature_map.joint_covariance): finite-difference
checks of its Jacobians and a Monte Carlo check that ``e^T C^-1 e`` follows chi2(3K) when the
features share a drawn calibration, station and cloud-pose error (the independent sum of the
per-feature whitened errors does not)."""
import numpy as np
import pytest
from scipy import stats

from lsmetro_ros.core import se3
from lsmetro_ros.core.feature_map import (
    FeatureFit,
    FeatureMap,
    common_pose_covariance,
    joint_covariance,
    point_jacobian,
    shared_pose_blocks,
)
from lsmetro_ros.errors import InputError


def _cov6(sig_t, sig_r, rng):
    """A full 6x6 covariance with the given translation / rotation sigmas (m, rad)."""
    A = rng.normal(size=(6, 6)) * 0.3 + np.eye(6)
    S = np.diag([sig_t] * 3 + [sig_r] * 3)
    C = S @ A @ A.T @ S
    d = np.sqrt(np.diag(C))
    return C / np.outer(d, d) * np.outer(np.diag(S), np.diag(S))


def test_shared_pose_blocks_and_point_jacobian_finite_differences():
    rng = np.random.default_rng(1)
    T_ws = se3.pose_from_xi([9.6, -2.4, 0.05, 0.01, -0.02, 2.6])   # T_world_station
    T_si = se3.pose_from_xi([3.0, 1.0, 1.2, 0.3, 0.5, -1.0])        # T_station_ics
    T_cs = se3.pose_from_xi([0.05, -0.12, 0.2, 0.4, -0.1, 0.2])     # T_ics_scanner
    T = T_ws @ T_si @ T_cs
    blocks = shared_pose_blocks(T, T_ics_scanner=T_cs, cov_ics_scanner=np.eye(6),
                                station='tracker_2', T_world_station=T_ws,
                                cov_world_station=np.eye(6))
    assert set(blocks) == {'calibration', 'station:tracker_2'}
    p_scanner = np.array([0.01, -0.02, 0.3])
    x0 = se3.transform_points(T, p_scanner[None])[0]
    G = point_jacobian(T, x0)
    h = 1e-7
    for name, perturb in (('calibration', lambda d: T_ws @ T_si @ se3.boxplus(T_cs, d)),
                          ('station:tracker_2', lambda d: se3.boxplus(T_ws, d) @ T_si @ T_cs)):
        J = blocks[name][0]
        num = np.zeros((6, 6))
        num_p = np.zeros((3, 6))
        for k in range(6):
            d = np.zeros(6)
            d[k] = h
            Tp, Tm = perturb(d), perturb(-d)
            num[:, k] = (se3.boxminus(Tp, T) - se3.boxminus(Tm, T)) / (2 * h)
            num_p[:, k] = (se3.transform_points(Tp, p_scanner[None])[0] -
                           se3.transform_points(Tm, p_scanner[None])[0]) / (2 * h)
        np.testing.assert_allclose(J, num, atol=1e-6)
        np.testing.assert_allclose(G @ J, num_p, atol=1e-6)
    # common_pose_covariance is the sum of the blocks' J P J^T
    Pc, Ps = _cov6(1e-5, 2e-5, rng), _cov6(1e-5, 1e-5, rng)
    Cc = common_pose_covariance(T, T_ics_scanner=T_cs, cov_ics_scanner=Pc, T_world_station=T_ws,
                                cov_world_station=Ps)
    Jc, Js = blocks['calibration'][0], blocks['station:tracker_2'][0]
    np.testing.assert_allclose(Cc, Jc @ Pc @ Jc.T + Js @ Ps @ Js.T, rtol=1e-12, atol=1e-25)


def _cell(rng):
    """Two stations, 5 clouds (3 from tracker_4, 2 from tracker_2), 9 features 60 mm apart,
    two per cloud; feature 0 is seen in clouds 0 and 1 (fused), the others once."""
    T_cal = se3.pose_from_xi([0.05, -0.1, 0.15, 0.3, -0.2, 0.1])
    stations = {'tracker_4': se3.pose_from_xi([1.7, -6.0, 0.1, 0.0, 0.0, 1.2]),
                'tracker_2': se3.pose_from_xi([9.6, -2.4, 0.05, 0.001, -0.002, 2.6])}
    X = np.array([[4.0 + 0.06 * j, 0.5 + 0.01 * j, 0.3 - 0.02 * j] for j in range(9)])
    seen = [[0, 1], [0, 2], [3, 4], [5, 6], [7, 8]]
    st_of = ['tracker_4'] * 3 + ['tracker_2'] * 2
    T_wsc = []
    for feats in seen:
        # a scanner 0.3 m from the features it sees, in a random orientation
        target = X[feats].mean(axis=0)
        R = se3.exp_so3(rng.normal(size=3) * 0.5)
        T_wsc.append(se3.make_transform(R, target - R @ np.array([0.0, 0.0, 0.3])))
    return T_cal, stations, X, seen, st_of, T_wsc


def _draw(rng, cell, covs, *, bias_cal=None):
    T_cal, stations, X, seen, st_of, T_wsc = cell
    P_cal, P_st, P_pose, C_fit = covs
    L_cal, L_st, L_pose, L_fit = (np.linalg.cholesky(c) for c in covs)
    cal_est = se3.boxplus(T_cal, L_cal @ rng.normal(size=6)
                          + (0 if bias_cal is None else bias_cal))
    st_est = {k: se3.boxplus(T, L_st @ rng.normal(size=6)) for k, T in stations.items()}
    fmap = FeatureMap(gate_m=0.01)
    for k, feats in enumerate(seen):
        st = st_of[k]
        T_si = se3.invert(stations[st]) @ T_wsc[k] @ se3.invert(T_cal)      # true
        T_si_est = se3.boxplus(T_si, L_pose @ rng.normal(size=6))
        T_wi, cov_wi = se3.compose_covariance(st_est[st], P_st, T_si_est, P_pose)
        T_est, cov_est = se3.compose_covariance(T_wi, cov_wi, cal_est, P_cal)
        fits = []
        for j in feats:
            p_scanner = se3.transform_points(se3.invert(T_wsc[k]), X[j][None])[0]
            meas = p_scanner + L_fit @ rng.normal(size=3)
            R = T_est[:3, :3]
            fits.append(FeatureFit('hole', se3.transform_points(T_est, meas[None])[0],
                                   R @ C_fit @ R.T, 0.005, 100, 1e-6))
        shared = shared_pose_blocks(T_est, T_ics_scanner=cal_est, cov_ics_scanner=P_cal,
                                    station=st, T_world_station=st_est[st],
                                    cov_world_station=P_st)
        fmap.add_cloud(fits, T_est, cov_est, shared=shared, cloud_key=k)
    feats = sorted(fmap.features(), key=lambda f: f.feature_id)
    assert len(feats) == len(X) and feats[0].n_obs == 2
    order = [int(np.argmin(np.linalg.norm(X - f.centre, axis=1))) for f in feats]
    e = np.concatenate([f.centre - X[j] for f, j in zip(feats, order, strict=True)])
    C = joint_covariance(feats, fmap.shared_cov)
    joint = float(e @ np.linalg.solve(C, e))
    indep = float(sum(ei @ np.linalg.solve(f.cov, ei)
                      for f, ei in zip(feats, e.reshape(-1, 3), strict=True)))
    return joint, indep, C, feats


def test_joint_statistic_is_chi2_3k_and_the_independent_sum_is_not():
    rng = np.random.default_rng(7)
    cell = _cell(rng)
    # shared errors dominate, as in the demo: calibration 15 um / 40 urad, stations
    # 10 um / 10 urad, each cloud's tracker pose 4 um / 5 urad, the fit 2 um
    covs = (_cov6(15e-6, 40e-6, rng), _cov6(10e-6, 10e-6, rng), _cov6(4e-6, 5e-6, rng),
            np.diag([2e-6, 2e-6, 3e-6]) ** 2)
    n, dof = 1000, 27
    draws = np.array([_draw(rng, cell, covs)[:2] for _ in range(n)])
    joint, indep = draws[:, 0], draws[:, 1]
    # the joint statistic: mean 3K within 4 standard errors, variance 6K within 15 %, and
    # a KS test against chi2(3K)
    assert abs(joint.mean() - dof) < 4 * np.sqrt(2 * dof / n), joint.mean()
    assert abs(joint.var() / (2 * dof) - 1) < 0.15, joint.var()
    assert stats.kstest(joint, 'chi2', args=(dof,)).pvalue > 0.01
    # the independent sum has the right mean (each block is right on its own) but far too
    # wide a spread: the shared errors make the K terms move together
    assert indep.var() > 3 * 2 * dof, indep.var()
    assert stats.kstest(indep, 'chi2', args=(dof,)).pvalue < 1e-6


def test_joint_diagonal_blocks_and_a_wrong_calibration():
    rng = np.random.default_rng(3)
    cell = _cell(rng)
    covs = (_cov6(15e-6, 40e-6, rng), _cov6(10e-6, 10e-6, rng), _cov6(4e-6, 5e-6, rng),
            np.diag([2e-6, 2e-6, 3e-6]) ** 2)
    _, _, C, feats = _draw(rng, cell, covs)
    # single-observation features: the diagonal block is the feature's own covariance
    for i, f in enumerate(feats):
        if f.n_obs == 1:
            np.testing.assert_allclose(C[3 * i:3 * i + 3, 3 * i:3 * i + 3], f.cov, rtol=1e-9)
    assert np.all(np.linalg.eigvalsh(C) > 0)
    # a calibration 0.3 mm / 0.05 deg off (20 / 20 sigma) fails the joint test
    bias = np.array([3e-4, -2e-4, 1e-4, *np.deg2rad([0.05, -0.03, 0.02])])
    joint = _draw(rng, cell, covs, bias_cal=bias)[0]
    assert stats.chi2.sf(joint, 27) < 1e-6, joint


def test_joint_covariance_needs_linearised_observations():
    fm = FeatureMap()
    fm.add('sphere', [0, 0, 0], np.eye(3) * 1e-10, 0.006)
    with pytest.raises(InputError, match=r'features built by FeatureMap\.add_cloud'):
        joint_covariance(fm.features(), {})
    with pytest.raises(InputError, match="shared\\['calibration'\\]"):
        fm.add_cloud([], np.eye(4), np.eye(6), shared={'calibration': (np.eye(3), np.eye(6))})
