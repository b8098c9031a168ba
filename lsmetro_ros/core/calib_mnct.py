"""The MNCT calibration methods (RLSHS §3, §5.2): ``conventional``, ``rlshs-mnct`` and the
project's ``lsmetro`` adjustment, and the run's CRLB.

Scanner sphere centres carry the scanner's systematic error of each exposure (a strain of
its frame, ``sim/scanner.py``): the centres of one position are correlated.  The error model
comes with the certificates (``rig.scanner``: the data sheet's figures, not truth);
:func:`scanner_covariance` gives the joint covariance of a position's fused centres
(``lsmetro`` uses it whole, the papers' methods its 3x3 blocks, as they weight per point).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from lsmetro_ros.core.calib_events import MnctData, _conventional_position, _pairs
from lsmetro_ros.core.calib_metrics import (
    CalibrationResult,
    check_result,
    covariance_summary,
    mnct_truth_values,
    paper_error,
    truth_errors,
)
from lsmetro_ros.core.handeye import solve_axb
from lsmetro_ros.core.lsq import Adjustment
from lsmetro_ros.core.registration import registration_covariance, rigid_transform
from lsmetro_ros.core.rlshs_calib import (
    VirtualPoint,
    bursa_wolf,
    distance_constrained_adjustment,
    largest_triangle,
)
from lsmetro_ros.core.se3 import compose_covariance, invert_covariance, transform_points
from lsmetro_ros.core.sphere_fit import exposure_covariance
from lsmetro_ros.errors import DegenerateError, InputError

__all__ = ['calibrate_mnct', 'scanner_covariance', 'mnct_crlb']


def scanner_covariance(pos, model: dict | None, ids) -> np.ndarray:
    """(3m, 3m) covariance of a position's fused sphere centres ``ids`` (scanner frame):
    the fits' own (white, 3x3 blocks) plus the exposures' systematic error of the scanner
    ``model``, each exposure's draw independent: the fused centres i, j (means over the
    scans that saw them) share ``n_ij / (n_i n_j)`` of one exposure's covariance."""
    ids = list(ids)
    m = len(ids)
    C = np.zeros((3 * m, 3 * m))
    for a, i in enumerate(ids):
        C[3 * a:3 * a + 3, 3 * a:3 * a + 3] = pos.scanner[i][1]
    if model is None:
        return C
    c = np.array([pos.scanner[i][0] for i in ids])
    E = exposure_covariance(c, strain_sigma=model.get('per_scan_strain', 0.0),
                            translation_sigma=model.get('per_scan_translation_m', 0.0),
                            rotation_sigma=model.get('per_scan_rotation_rad', 0.0))
    sets = [set(pos.scanner_scans.get(i, range(max(pos.n_scans, 1)))) for i in ids]
    for a in range(m):
        for b in range(m):
            nab = len(sets[a] & sets[b])
            if nab:
                C[3 * a:3 * a + 3, 3 * b:3 * b + 3] += \
                    E[3 * a:3 * a + 3, 3 * b:3 * b + 3] * nab / (len(sets[a]) * len(sets[b]))
    return 0.5 * (C + C.T)


def _scanner_marginal(pos, model, ids) -> np.ndarray:
    """(m, 3, 3) per-centre covariances (the diagonal blocks of
    :func:`scanner_covariance`): what a method that weights point by point can use."""
    C = scanner_covariance(pos, model, ids)
    return np.array([C[3 * a:3 * a + 3, 3 * a:3 * a + 3] for a in range(len(ids))])


def _default_virtuals(nominal_pts):
    """Two virtual points (Fig. 6) on the largest triangle, one either side."""
    a, b, c = largest_triangle(nominal_pts)
    size = np.linalg.norm(nominal_pts[b] - nominal_pts[a])
    return [VirtualPoint(a, b, c, 0.5 * size), VirtualPoint(a, b, c, -0.5 * size)]


def _mean_pose(Xs, covs=None):
    A = np.array([np.eye(4)] * len(Xs))
    he = solve_axb(A, np.array(Xs), cov_B=None if covs is None else np.array(covs))
    return he.X, he.cov


def _conventional(data: MnctData) -> CalibrationResult:
    Xs, covs, per = [], [], []
    for pos in data.positions:
        X, T_t_i = _conventional_position(pos, pos.scanner, data)
        ids, ps, Cs, _ = _pairs(pos.scanner, data.mnct_nominal)
        ids = [i for i in ids if i in pos.tracker_mnct]
        ps = np.array([pos.scanner[i][0] for i in ids])
        pt = np.array([pos.tracker_mnct[i][0] for i in ids])
        Ct = np.array([pos.tracker_mnct[i][1] for i in ids])
        Cs = _scanner_marginal(pos, data.scanner_model, ids)
        T_t_s = T_t_i @ X
        c_ts = registration_covariance(T_t_s, ps, cov_b=Cs, cov_a=Ct)
        _nid, _q_t, C_q, q_n = _pairs(pos.tracker_ics, data.ics_nominal)
        c_ti = registration_covariance(T_t_i, q_n, cov_b=np.eye(3) * data.ics_sigma ** 2,
                                       cov_a=C_q)
        T_i_t, c_it = invert_covariance(T_t_i, c_ti)
        _, cX = compose_covariance(T_i_t, c_it, T_t_s, c_ts)
        Xs.append(X)
        covs.append(cX)
        per.append((T_t_i, ps, pt))
    X, _ = _mean_pose(Xs)
    cov = np.mean(covs, axis=0) / len(Xs)  # unweighted mean of (nearly) independent terms
    return CalibrationResult('conventional', X, cov, per_position=per,
                             extra={'per_position_T_ics_scanner': Xs})


def _rlshs(data: MnctData, *, with_scale: bool = True) -> CalibrationResult:
    """RLSHS §3 per position (§3.3 corrections, §3.4 ``H~_I^R``), then eq. 7 pooled: the
    corrected tracker points of every position mapped into the ICS with that position's
    ``H~_I^R`` and one weighted Bursa-Wolf adjustment against the corrected scanner points
    gives ``H~_S^I`` (pooling weights every common point; a mean of per-position
    ``H~_S^I`` would weight positions, not points)."""
    per, scales = [], []
    all_s, all_i, all_Cs, all_Ci = [], [], [], []
    for pos in data.positions:
        ids = sorted(set(pos.scanner) & set(pos.tracker_mnct))
        if len(ids) < 3:
            raise DegenerateError(f'position at {pos.station}: {len(ids)} common points (< 3)')
        nom = np.array([data.mnct_nominal[i] for i in ids])
        virt = _default_virtuals(nom)
        ps = np.array([pos.scanner[i][0] for i in ids])
        Cs = _scanner_marginal(pos, data.scanner_model, ids)
        pt = np.array([pos.tracker_mnct[i][0] for i in ids])
        Ct = np.array([pos.tracker_mnct[i][1] for i in ids])
        cn = np.eye(3) * data.mnct_sigma ** 2
        adj_s = distance_constrained_adjustment(ps, Cs, nom, cov_nominal=cn, virtuals=virt)
        adj_t = distance_constrained_adjustment(pt, Ct, nom, cov_nominal=cn, virtuals=virt)
        nid, q_t, C_q, q_n = _pairs(pos.tracker_ics, data.ics_nominal)
        cq = np.eye(3) * data.ics_sigma ** 2
        vq = [] if len(nid) < 4 else _default_virtuals(q_n)[:1]
        adj_q = distance_constrained_adjustment(q_t, C_q, q_n, cov_nominal=cq, virtuals=vq)
        bw_ti = bursa_wolf(q_n, adj_q.points, cov_s=cq, cov_r=C_q, with_scale=with_scale)
        T_i_t, _c_it = invert_covariance(bw_ti.T_r_s_rigid, bw_ti.cov_rigid)
        p_ics = transform_points(T_i_t, adj_t.points)
        # D_Pi of eq. 29: the tracker's point covariance (rotated into the ICS); the paper
        # does not carry the ICS pose uncertainty into the weights
        R_it = T_i_t[:3, :3]
        C_ics = R_it @ Ct @ R_it.T
        all_s.append(adj_s.points)
        all_i.append(p_ics)
        # D_S of eq. 31 is diagonal (per-axis scanner variances)
        all_Cs.append(np.array([np.diag(np.diag(c)) for c in Cs]))
        all_Ci.append(C_ics)
        scales.append(bw_ti.scale)
        per.append((bw_ti.T_r_s_rigid, adj_s.points, adj_t.points))
    bw = bursa_wolf(np.concatenate(all_s), np.concatenate(all_i), cov_s=np.concatenate(all_Cs),
                    cov_r=np.concatenate(all_Ci), with_scale=with_scale)
    return CalibrationResult('rlshs-mnct', bw.T_r_s_rigid, bw.cov_rigid, per_position=per,
                             extra={'bursa_wolf_scale': bw.scale, 'ics_scales': scales,
                                    'per_position_T_ics_scanner': []})


def _lsmetro_adjustment(data: MnctData, X0, *, init=None):
    adj = Adjustment()
    adj.add_pose('X', X0)
    stations = sorted({p.station for p in data.positions})
    for k, pos in enumerate(data.positions):
        _, T_t_i = _conventional_position(pos, pos.scanner, data)
        adj.add_pose(f'ics{k}', T_t_i if init is None else init[f'ics{k}'])
    for st in stations:
        pos = next(p for p in data.positions if p.station == st)
        _ids, pt, _, nom = _pairs(pos.tracker_mnct, data.mnct_nominal)
        adj.add_pose(f'mnct:{st}', rigid_transform(nom, pt) if init is None
                     else init[f'mnct:{st}'])
    cm = np.eye(3) * data.mnct_sigma ** 2
    ci = np.eye(3) * data.ics_sigma ** 2
    for i, x in data.mnct_nominal.items():
        adj.add_point(f'm{i}', x)
        adj.point_prior(f'm{i}', x, cm, tag=('cmm', i))
    for j, x in data.ics_nominal.items():
        adj.add_point(f'q{j}', x)
        adj.point_prior(f'q{j}', x, ci, tag=('ics_cmm', j))
    done = set()
    for k, pos in enumerate(data.positions):
        st = pos.station
        if st not in done:
            for i, (y, C) in pos.tracker_mnct.items():
                adj.point_obs(y, C, [(f'mnct:{st}', 1)], f'm{i}', tag=('tracker', st, i))
            done.add(st)
        for j, (y, C) in pos.tracker_ics.items():
            if j in data.ics_nominal:
                adj.point_obs(y, C, [(f'ics{k}', 1)], f'q{j}', tag=('ics', k, j))
        sid = sorted(i for i in pos.scanner if i in data.mnct_nominal)
        chain = [('X', -1), (f'ics{k}', -1), (f'mnct:{st}', 1)]
        adj.group_obs([pos.scanner[i][0] for i in sid],
                      scanner_covariance(pos, data.scanner_model, sid), [chain] * len(sid),
                      [f'm{i}' for i in sid], tag=('scanner', k, tuple(sid)))
    return adj


def _lsmetro(data: MnctData) -> CalibrationResult:
    conv = _conventional(data)
    adj = _lsmetro_adjustment(data, conv.T_ics_scanner)
    res = adj.solve()
    per = []
    for k, pos in enumerate(data.positions):
        ids = sorted(set(pos.scanner) & set(pos.tracker_mnct))
        per.append((res.poses[f'ics{k}'], np.array([pos.scanner[i][0] for i in ids]),
                    np.array([pos.tracker_mnct[i][0] for i in ids])))
    out = CalibrationResult('lsmetro', res.poses['X'], res.block('X'), per_position=per,
                            extra={'adjustment': res, 'model': adj})
    out.residuals = {'chi2': res.chi2, 'dof': res.dof,
                     'variance_factor': res.variance_factor, 'condition': res.condition}
    return out


def calibrate_mnct(data: MnctData, method: str, *, truth: dict | None = None,
                   max_condition: float = 1e6, limits: dict | None = None,
                   accept_poorly_determined: bool = False) -> CalibrationResult:
    """One method on an MNCT run; with ``truth`` the report gains the errors against it
    and ``crlb_ratio`` (``sqrt(e^T CRLB^-1 e / 6)``, CRLB from the ``lsmetro`` model's
    information at the true values)."""
    if method not in ('rlshs-mnct', 'conventional', 'lsmetro'):
        raise InputError('method', "'rlshs-mnct', 'conventional' or 'lsmetro' for an MNCT run",
                         method)
    for pos in data.positions:
        ps = np.array([v[0] for v in pos.scanner.values()])
        if len(ps) < 3:
            raise DegenerateError(f'position at {pos.station}: {len(ps)} sphere centres (< 3)')
        sv = np.linalg.svd(ps - ps.mean(0), compute_uv=False)
        cond = (sv[0] / max(sv[1], 1e-300)) ** 2
        if cond > max_condition:
            raise DegenerateError(f'position at {pos.station}: sphere centres collinear '
                                  f'(condition {cond:.3g} > {max_condition:.3g})')
    fn = {'conventional': _conventional, 'rlshs-mnct': _rlshs, 'lsmetro': _lsmetro}[method]
    res = fn(data)
    check_result(res, method, limits=limits, accept=accept_poorly_determined)
    pe = paper_error(res)
    rep: dict[str, Any] = {
        'method': method,
        'calibration_error_mm': {'mean': pe['mean'] * 1e3, 'max': pe['max'] * 1e3,
                                 'per_position': [x * 1e3 for x in pe['per_position']]},
        'n_positions': len(data.positions),
        **covariance_summary(res.cov),
    }
    if truth is not None:
        X_true = np.asarray(truth['calibration']['T_ics_scanner'], float)
        rep.update(truth_errors(res.T_ics_scanner, X_true, mnct_crlb(data, truth)))
        # the measure's floor: the same points and ICS poses with the true calibration
        floor = CalibrationResult(method, X_true, res.cov, per_position=res.per_position)
        rep['true_calibration_error_mm'] = paper_error(floor)['mean'] * 1e3
    if res.poorly_determined:
        rep['poorly_determined'] = res.poorly_determined
    res.report = rep
    return res


def mnct_crlb(data: MnctData, truth: dict) -> np.ndarray:
    """6x6 CRLB of ``T_ics_scanner`` for this run (the ``lsmetro`` model at the truth)."""
    tv = mnct_truth_values(data, truth)
    adj = _lsmetro_adjustment(data, tv['poses']['X'], init=tv['poses'])
    H = adj.information(tv['poses'], tv['points'])
    idx, _ = adj._index()
    i, n = idx['X']
    return np.linalg.inv(H)[i:i + n, i:i + n]
