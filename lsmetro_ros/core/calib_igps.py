"""The iGPS calibration methods (iGPS paper §4): M-A ``igps-tracker`` (eq. 1-2, 8-9), M-B
``igps-no-tracker`` (eq. 3, 10-12, ``A_j X = Y B_j``) and the project's ``lsmetro``
adjustment, the paper's error measure and the run's CRLB."""
from __future__ import annotations

from typing import Any

import numpy as np

from lsmetro_ros.core.calib_events import IgpsData
from lsmetro_ros.core.calib_metrics import (
    REMEDY,
    CalibrationResult,
    check_result,
    covariance_summary,
    igps_truth_values,
    truth_errors,
)
from lsmetro_ros.core.handeye import AXYB_LABELS, solve_axyb
from lsmetro_ros.core.lsq import Adjustment, NotConverged
from lsmetro_ros.core.observability import weakest_direction
from lsmetro_ros.core.registration import registration_covariance, rigid_transform
from lsmetro_ros.core.se3 import (
    compose_covariance,
    invert,
    invert_covariance,
    point_covariance_from_pose,
    transform_points,
)
from lsmetro_ros.errors import DegenerateError, InputError, PoorlyDetermined

__all__ = ['calibrate_igps', 'igps_paper_error', 'igps_crlb']


def _sensor_frame_points(data: IgpsData, rec: dict):
    """(points (k, 3) in frame order A, B, C[, D]) of the receivers ``rec`` {id: xyz}."""
    from lsmetro_ros.core.rlshs_calib import largest_triangle

    ids = sorted(rec)
    if data.frame_points == 4:
        use = ids[:4]
    else:
        P = np.array([data.receivers_nominal[i] for i in ids])
        use = [ids[i] for i in largest_triangle(P)]
    return use


def _igps_frames(data: IgpsData, *, single_epoch: bool = False):
    """Per dwell ``T_igps_S`` (paper sensor frame, from the dwell's fused receivers or, with
    ``single_epoch``, from the epoch nearest the scan) and the fixed ``T_ics_S``."""
    from lsmetro_ros.core.igps_frame import sensor_frame, sensor_frame_covariance

    use = _sensor_frame_points(data, data.receivers_nominal)
    T_ics_S = sensor_frame(np.array([data.receivers_nominal[i] for i in use]),
                           method=data.frame_points)
    out = []
    for d in data.dwells:
        rec = d.receivers_scan if single_epoch and d.receivers_scan else d.receivers
        if not all(i in rec for i in use):
            out.append(None)
            continue
        P = np.array([rec[i][0] for i in use])
        Cp = np.array([rec[i][1] for i in use])
        out.append((sensor_frame(P, method=data.frame_points),
                    sensor_frame_covariance(P, Cp, method=data.frame_points)))
    return out, T_ics_S


def _igps_ma(data: IgpsData, max_condition: float = 1e6,
             max_sigma_rotation: float = 1e-3) -> CalibrationResult:
    """M-A (iGPS eq. 1-2, 8-9): the probed sphere's centre, global by the tracker, mapped
    into each dwell's sensor frame, registered (SVD) to its centres in the scanner frame."""
    if data.probe_igps is None:
        raise DegenerateError('igps-tracker (M-A) needs the tracker: no probed sphere or no '
                              'monument alignment in the run')
    frames, T_ics_S = _igps_frames(data, single_epoch=False)
    cC, cS, CC, CS = [], [], [], []
    for d, fr in zip(data.dwells, frames, strict=True):
        if fr is None or data.probe_id not in d.spheres:
            continue
        T_igps_S, cov_S = fr
        T_S_igps, cov_Si = invert_covariance(T_igps_S, cov_S)
        c, C = data.probe_igps
        cS.append(transform_points(T_S_igps, c[None])[0])
        CS.append(point_covariance_from_pose(T_S_igps, cov_Si, c[None], C)[0])
        cC.append(d.spheres[data.probe_id][0])
        CC.append(d.spheres[data.probe_id][1])
    cC, cS = np.array(cC), np.array(cS)
    if len(cC) < 3:
        raise DegenerateError(f'igps-tracker (M-A): the probed sphere is in {len(cC)} dwells '
                              f'(< 3, too few poses)')
    sv = np.linalg.svd(cC - cC.mean(0), compute_uv=False)
    cond = float((sv[0] / max(sv[1], 1e-300)) ** 2)
    if cond > max_condition:
        raise DegenerateError(f'igps-tracker (M-A): the sphere centres in the scanner frame are '
                              f'collinear (condition {cond:.3g} > {max_condition:.3g})')
    T_S_C = rigid_transform(cC, cS)
    cov_SC = registration_covariance(T_S_C, cC, cov_b=np.array(CC), cov_a=np.array(CS))
    s_rot = float(np.sqrt(np.linalg.eigvalsh(cov_SC[3:, 3:]).max()))
    if s_rot > max_sigma_rotation:
        raise PoorlyDetermined('igps-tracker (M-A)', 'rotation undetermined: the sphere '
                               f'centres span {sv[0] / np.sqrt(len(cC)) * 1e3:.3g} mm in the '
                               'scanner frame', 'measure the sphere at different places in '
                               'the field of view',
                               detail=f'rotation sigma {np.degrees(s_rot):.3g} deg > '
                                      f'{np.degrees(max_sigma_rotation):.3g} deg')
    X, cov = compose_covariance(T_ics_S, np.zeros((6, 6)), T_S_C, cov_SC)
    return CalibrationResult('igps-tracker', X, cov, extra={'n_dwells': len(cC),
                                                           'condition': cond})


def _board_triple(data: IgpsData):
    from lsmetro_ros.core.rlshs_calib import largest_triangle

    counts: dict = {}
    for d in data.dwells:
        if len(d.spheres) >= 3:
            key = tuple(sorted(d.spheres))
            counts[key] = counts.get(key, 0) + 1
    ids = sorted(data.board_nominal)
    common = [i for i in ids if sum(i in d.spheres for d in data.dwells
                                    if len(d.spheres) >= 3) >= 3]
    if len(common) < 3:
        raise DegenerateError('igps-no-tracker (M-B): fewer than 3 dwells see three common '
                              'spheres (too few poses)')
    P = np.array([data.board_nominal[i] for i in common])
    return [common[i] for i in largest_triangle(P)]


def _igps_mb(data: IgpsData) -> CalibrationResult:
    """M-B (iGPS eq. 3, 10-12): the target frame from three sphere centres per dwell, the
    sensor frame per dwell, ``A_j X = Y B_j`` by Shah's closed form + joint refinement."""
    from lsmetro_ros.core.rlshs_calib import three_point_frame

    frames, T_ics_S = _igps_frames(data, single_epoch=False)
    tri = _board_triple(data)
    A, B, cA = [], [], []
    for d, fr in zip(data.dwells, frames, strict=True):
        if fr is None or not all(i in d.spheres for i in tri):
            continue
        T_C_O = three_point_frame(*(d.spheres[i][0] for i in tri))
        A.append(fr[0])
        cA.append(fr[1])
        B.append(invert(T_C_O))
    if len(A) < 3:
        raise DegenerateError(f'igps-no-tracker (M-B): {len(A)} dwells with the target frame '
                              f'(< 3, too few poses)')
    # the AX=YB gate on the information's condition is left to the sigma limits of the
    # method (calibrate_igps: LIMITS), which name the direction in the ICS frame and keep the
    # estimate for --accept-poorly-determined; a singular problem still refuses here
    try:
        he = solve_axyb(np.array(A), np.array(B), max_information_condition=np.inf)
    except PoorlyDetermined as e:
        raise PoorlyDetermined('igps-no-tracker (M-B): T_ics_scanner', e.direction,
                               REMEDY['igps-no-tracker']) from None
    except NotConverged as e:
        d, cond = weakest_direction(e.H, AXYB_LABELS)
        raise PoorlyDetermined('igps-no-tracker (M-B): T_ics_scanner', d,
                               REMEDY['igps-no-tracker'],
                               detail=f'AX=YB did not converge, condition {cond:.3g}') from None
    X, cov = compose_covariance(T_ics_S, np.zeros((6, 6)), he.X, he.cov[:6, :6])
    return CalibrationResult('igps-no-tracker', X, cov,
                             extra={'n_dwells': len(A), 'T_igps_board_frame': he.Y,
                                    'condition': he.condition, 'spheres': tri})


def _igps_adjustment(data: IgpsData, X0, T_igps_board0, *, init=None):
    frames, T_ics_S = _igps_frames(data)
    adj = Adjustment()
    adj.add_pose('X', X0)
    for j, (d, fr) in enumerate(zip(data.dwells, frames, strict=True)):
        T0 = fr[0] @ invert(T_ics_S) if fr is not None else None
        if T0 is None:
            ids = sorted(set(d.receivers) & set(data.receivers_nominal))
            T0 = rigid_transform(np.array([data.receivers_nominal[i] for i in ids]),
                                 np.array([d.receivers[i][0] for i in ids]))
        adj.add_pose(f'ics{j}', T0 if init is None else init[f'ics{j}'])
    adj.add_pose('board', T_igps_board0 if init is None else init['board'])
    cb = np.eye(3) * max(data.board_sigma, 1e-7) ** 2
    for i, x in data.board_nominal.items():
        adj.add_point(f'b{i}', x)
        adj.point_prior(f'b{i}', x, cb, tag=('board_cmm', i))
    cr = np.eye(3) * (1e-6) ** 2
    for r, x in data.receivers_nominal.items():
        adj.add_point(f'r{r}', x)
        adj.point_prior(f'r{r}', x, cr, tag=('receiver_cert', r))
    for j, d in enumerate(data.dwells):
        for r, (y, C) in d.receivers.items():
            if r in data.receivers_nominal:
                adj.point_obs(y, C, [(f'ics{j}', 1)], f'r{r}', tag=('igps', j, r))
        for i, (y, C) in d.spheres.items():
            adj.point_obs(y, C, [('X', -1), (f'ics{j}', -1), ('board', 1)], f'b{i}',
                          tag=('scanner', j, i))
    if data.probe_igps is not None:
        c, C = data.probe_igps
        adj.point_obs(c, C, [('board', 1)], f'b{data.probe_id}', tag=('tracker', data.probe_id))
    return adj


def _igps_lsmetro(data: IgpsData) -> CalibrationResult:
    try:
        start = _igps_mb(data)
        X0 = start.T_ics_scanner
    except DegenerateError:
        start = _igps_ma(data)
        X0 = start.T_ics_scanner
    # board pose start: scanner centres of a dwell mapped to igps vs the nominal
    frames, T_ics_S = _igps_frames(data)
    ids, pw, pn = [], [], []
    for d, fr in zip(data.dwells, frames, strict=True):
        if fr is None:
            continue
        T = fr[0] @ invert(T_ics_S) @ X0
        for i, (y, _) in d.spheres.items():
            ids.append(i)
            pw.append(transform_points(T, y[None])[0])
            pn.append(data.board_nominal[i])
    if len(set(ids)) < 3:
        raise DegenerateError('lsmetro (iGPS): fewer than 3 distinct board spheres seen')
    T_b0 = rigid_transform(np.array(pn), np.array(pw))
    adj = _igps_adjustment(data, X0, T_b0)
    res = adj.solve()
    out = CalibrationResult('lsmetro', res.poses['X'], res.block('X'),
                            extra={'adjustment': res, 'model': adj})
    out.residuals = {'chi2': res.chi2, 'dof': res.dof, 'variance_factor': res.variance_factor,
                     'condition': res.condition}
    return out


def igps_paper_error(data: IgpsData, X) -> dict:
    """iGPS §5.1 measure: per dwell that sees the probed sphere, the distance between its
    centre by the tracker and by the calibrated unit (scanner centre mapped with the dwell's
    sensor frame and ``X = T_ics_scanner``), m."""
    if data.probe_igps is None:
        return {'mean': float('nan'), 'max': float('nan'), 'per_dwell': []}
    frames, T_ics_S = _igps_frames(data, single_epoch=False)
    c = data.probe_igps[0]
    d_ = []
    for d, fr in zip(data.dwells, frames, strict=True):
        if fr is None or data.probe_id not in d.spheres:
            continue
        T = fr[0] @ invert(T_ics_S) @ X
        d_.append(float(np.linalg.norm(transform_points(T, d.spheres[data.probe_id][0][None])[0]
                                       - c)))
    return {'mean': float(np.mean(d_)), 'max': float(np.max(d_)), 'per_dwell': d_}


def igps_crlb(data: IgpsData, truth: dict) -> np.ndarray:
    """6x6 CRLB of ``T_ics_scanner`` for this run (the iGPS ``lsmetro`` model at the truth)."""
    tv = igps_truth_values(data, truth)
    adj = _igps_adjustment(data, tv['poses']['X'], tv['poses']['board'], init=tv['poses'])
    H = adj.information(tv['poses'], tv['points'])
    i, n = adj._index()[0]['X']
    return np.linalg.inv(H)[i:i + n, i:i + n]


def calibrate_igps(data: IgpsData, method: str, *, truth: dict | None = None,
                   limits: dict | None = None,
                   accept_poorly_determined: bool = False) -> CalibrationResult:
    """One method on an iGPS run (``igps-tracker``, ``igps-no-tracker``, ``lsmetro``)."""
    if not isinstance(data, IgpsData):
        raise InputError('data', 'an MnctData or IgpsData calibration run', type(data).__name__)
    fn = {'igps-tracker': _igps_ma, 'igps-no-tracker': _igps_mb, 'lsmetro': _igps_lsmetro}
    if method not in fn:
        raise InputError('method', "'igps-tracker', 'igps-no-tracker' or 'lsmetro' for an "
                         "iGPS run", method)
    res = fn[method](data)
    check_result(res, method, limits=limits, accept=accept_poorly_determined)
    pe = igps_paper_error(data, res.T_ics_scanner)
    rep: dict[str, Any] = {
        'method': method,
        'calibration_error_mm': {'mean': pe['mean'] * 1e3, 'max': pe['max'] * 1e3,
                                 'per_dwell': [x * 1e3 for x in pe['per_dwell']]},
        'n_positions': len(data.dwells),
        **covariance_summary(res.cov),
        'sensor_frame': f'{data.frame_points}-point',
    }
    if truth is not None:
        X_true = np.asarray(truth['calibration']['T_ics_scanner'], float)
        rep.update(truth_errors(res.T_ics_scanner, X_true, igps_crlb(data, truth)))
        rep['true_calibration_error_mm'] = igps_paper_error(data, X_true)['mean'] * 1e3
    if res.poorly_determined:
        rep['poorly_determined'] = res.poorly_determined
    res.report = rep
    return res
