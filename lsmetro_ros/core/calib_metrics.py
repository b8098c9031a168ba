"""What a calibration result is measured by: the papers' error measures, the errors against
the truth (simulated runs) with the CRLB ratio, and the report's covariance summary."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lsmetro_ros.core.calib_events import IgpsData, MnctData
from lsmetro_ros.core.observability import check_pose_sigma
from lsmetro_ros.core.se3 import boxminus, invert, transform_points
from lsmetro_ros.errors import PoorlyDetermined

__all__ = ['CalibrationResult', 'LIMITS', 'REMEDY', 'check_result', 'truth_errors',
           'pose_errors', 'paper_error', 'mnct_truth_values', 'igps_truth_values',
           'covariance_summary']


def covariance_summary(cov) -> dict:
    """The report's summary of a 6x6 calibration covariance: 1-sigma translation (mm, 3D)
    and rotation (deg), and its condition number."""
    ev = np.linalg.eigvalsh(cov)
    return {'sigma_translation_mm': float(np.sqrt(np.trace(cov[:3, :3]))) * 1e3,
            'sigma_rotation_deg': float(np.degrees(np.sqrt(np.trace(cov[3:, 3:])))),
            'covariance_condition': float(ev[-1] / max(ev[0], 1e-300))}


@dataclass
class CalibrationResult:
    """``T_ics_scanner`` (4x4) with its 6x6 covariance and the method's report."""

    method: str
    T_ics_scanner: np.ndarray
    cov: np.ndarray
    report: dict = field(default_factory=dict)
    residuals: dict = field(default_factory=dict)
    per_position: list = field(default_factory=list)   # (T_tracker_ics, points used) for
    extra: dict = field(default_factory=dict)          # the paper's error measure
    poorly_determined: str | None = None   # the refusal's reason, when accepted anyway


#: Observability limits of each method (docs/calibration.md): a T_ics_scanner whose sigma
#: along some direction passes them is refused as poorly determined.  The simulated runs
#: (``lsmetro simulate rlshs-mnct`` / ``igps-cal``, seed 0) give largest sigmas of 0.2 mm
#: (igps-no-tracker, translation along the view axis) and 0.04 deg (igps-tracker,
#: rotation), the MNCT methods' below 0.02 mm and 0.01 deg.
LIMITS: dict[str, dict[str, float]] = {
    m: {'max_sigma_translation_m': 1e-3, 'max_sigma_rotation_rad': float(np.radians(0.1))}
    for m in ('conventional', 'rlshs-mnct', 'lsmetro', 'igps-tracker', 'igps-no-tracker')}

#: What data would determine each method's calibration better.
REMEDY = {
    'conventional': 'measure the MNCT from more relative positions, its spheres spread over '
                    "the scanner's field of view",
    'rlshs-mnct': 'measure the MNCT from more relative positions, its spheres spread over '
                  "the scanner's field of view",
    'lsmetro': 'add positions or views that rotate the scanner about at least two axes',
    'igps-tracker': 'scan the probed sphere at more places spread over the field of view',
    'igps-no-tracker': 'add board views tilted about at least two axes (not only turned about '
                       'the view axis), with rotations of more than a few degrees between them',
}


def check_result(res: CalibrationResult, method: str, *, limits: dict | None = None,
                 accept: bool = False) -> None:
    """Refuse ``res`` (PoorlyDetermined naming the direction) when its sigma passes the
    method's :data:`LIMITS`; with ``accept`` set ``res.poorly_determined`` instead."""
    lim = {**LIMITS[method], **(limits or {})}
    try:
        check_pose_sigma(res.cov, what=f'{method}: T_ics_scanner', frame='ics',
                         max_sigma_translation=lim['max_sigma_translation_m'],
                         max_sigma_rotation=lim['max_sigma_rotation_rad'],
                         remedy=REMEDY[method], result=res)
    except PoorlyDetermined as e:
        if not accept:
            raise
        res.poorly_determined = str(e)


def truth_errors(T_ics_scanner, X_true, crlb) -> dict:
    """The report's entries against truth: rotation/translation errors, the CRLB ratio
    (RMS whitened error over the 6 dof), its translation sigma, the Mahalanobis square and
    the error vector (REP 103 order, m and rad)."""
    rot, tr = pose_errors(T_ics_scanner, X_true)
    e = boxminus(T_ics_scanner, X_true)
    m2 = float(e @ np.linalg.solve(crlb, e))
    return {'rotation_error_deg': rot, 'translation_error_mm': tr * 1e3,
            'crlb_ratio': float(np.sqrt(m2 / 6.0)),
            'crlb_sigma_translation_mm': float(np.sqrt(np.trace(crlb[:3, :3]))) * 1e3,
            'mahalanobis_sq': m2, 'error_vector': e.tolist()}


def pose_errors(T_est, T_true) -> tuple[float, float]:
    """(rotation error deg, translation error m) of ``T_est`` against ``T_true``."""
    d = boxminus(T_est, T_true)
    return float(np.degrees(np.linalg.norm(d[3:]))), float(np.linalg.norm(d[:3]))


def mnct_truth_values(data: MnctData, truth: dict) -> dict:
    """True values of the ``lsmetro`` adjustment's unknowns from a truth dict (sim only)."""
    X = np.asarray(truth['calibration']['T_ics_scanner'], float)
    frames = {k[len('T_world_'):]: np.asarray(v, float) for k, v in truth['frames'].items()}
    name = next(n for n in truth['artifacts'] if n.startswith('mnct'))
    T_w_m = np.asarray(truth['artifacts'][name]['T_world_artifact'], float)
    tgt = {int(t['id']): np.asarray(t['xyz'], float) for t in truth['targets']}
    poses, points = {'X': X}, {}
    T_m_w = invert(T_w_m)
    for i in data.mnct_nominal:
        points[f'm{i}'] = transform_points(T_m_w, tgt[i][None])[0]
    for j, x in truth['calibration']['ics_nests'].items():
        points[f'q{int(j)}'] = np.asarray(x, float)
    for st in {p.station for p in data.positions}:
        poses[f'mnct:{st}'] = invert(frames[st]) @ T_w_m
    scans = truth.get('scans', [])
    stamps = np.array([int(s_['stamp_ns']) for s_ in scans])
    for k, pos in enumerate(data.positions):
        j = int(np.argmin(np.abs(stamps - pos.scan_times[0])))
        T_w_s = np.asarray(scans[j]['T_world_scanner'], float)
        poses[f'ics{k}'] = invert(frames[pos.station]) @ T_w_s @ invert(X)
    return {'poses': poses, 'points': points}


def paper_error(result: CalibrationResult) -> dict:
    """RLSHS §5.2 measure: per position, the mean distance between the tracker's common
    points and the scanner's mapped with ``T_tracker_ics T_ics_scanner`` (the method's own
    point sets and ICS poses); mean over positions and the largest position mean (m)."""
    per = []
    for T_t_i, ps, pt in result.per_position:
        d = np.linalg.norm(transform_points(T_t_i @ result.T_ics_scanner, ps) - pt, axis=1)
        per.append(float(np.mean(d)))
    return {'mean': float(np.mean(per)), 'max': float(np.max(per)), 'per_position': per}


def igps_truth_values(data: IgpsData, truth: dict) -> dict:
    """True values of the iGPS ``lsmetro`` adjustment's unknowns (sim only)."""
    X = np.asarray(truth['calibration']['T_ics_scanner'], float)
    frames = {k[len('T_world_'):]: np.asarray(v, float) for k, v in truth['frames'].items()}
    T_igps_w = invert(frames['igps'])
    art = next(a for n, a in truth['artifacts'].items() if n.startswith('board'))
    T_w_b = np.asarray(art['T_world_artifact'], float)
    tgt = {int(t['id']): np.asarray(t['xyz'], float) for t in truth['targets']}
    stamps = np.array([int(s_['stamp_ns']) for s_ in truth['scans']])
    poses = {'X': X, 'board': T_igps_w @ T_w_b}
    points = {f'b{i}': transform_points(invert(T_w_b), tgt[i][None])[0]
              for i in data.board_nominal}
    for r in truth.get('igps_receivers_ics', []):
        points[f'r{int(r["id"])}'] = np.asarray(r['xyz'], float)
    for j, d in enumerate(data.dwells):
        k = int(np.argmin(np.abs(stamps - d.t_ns)))
        T_w_s = np.asarray(truth['scans'][k]['T_world_scanner'], float)
        poses[f'ics{j}'] = T_igps_w @ T_w_s @ invert(X)
    return {'poses': poses, 'points': points}


_covariance_summary = covariance_summary
