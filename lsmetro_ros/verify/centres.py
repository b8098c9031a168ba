"""Sphere centres in world from a scan run: per-scan fits, poses, joint propagation, fusion.

The acceptance tests' measurement chain, from the cell's events (in memory, or the payloads
of a bag, io/bag.py ``read_payloads``)::

    scan (scanner frame) --fit_spheres--> centre_scanner, cov (RLSHS §3.2 chain)
    T_world_scanner = T_world_tracker_k @ T_tracker_k_ics(scan) @ T_ics_scanner

with three error sources: the field's station pose (shared by every scan from station k),
the tracker's ICS pose (one per pose shot) and the calibration (shared by all scans).
:func:`world_centres` maps every fitted centre with
:func:`lsmetro_ros.core.verify.propagate_chain`, so the joint covariance carries the
correlations, and :func:`fuse_spheres` fuses the views of each sphere.

Pose modes (``pose_mode``):

* ``nearest`` - the ICS pose shot nearest in time to the scan, as the paper does (the
  tracker "verifies pose stability before each scan");
* ``dwell`` - the covariance-weighted fusion of every ICS pose shot taken while the carrier
  rested at that viewpoint (``/robot/moving`` false), the project's estimator: the pose
  noise of a resting scanner averages down.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lsmetro_ros.core.se3 import boxminus, boxplus, invert, transform_points
from lsmetro_ros.core.verify import ChainLink, fuse_joint, propagate_chain
from lsmetro_ros.errors import InputError
from lsmetro_ros.io import topics as tp

POSE_MODES = ('nearest', 'dwell')


@dataclass
class CentreObs:
    """One sphere fitted in one scan: ids, centre (3,) and cov (3, 3) in the scanner frame
    (m, m^2), radius (m), inliers, and the pose shot(s) used (key, station, T, cov)."""

    scan_id: int
    t_ns: int
    viewpoint: str
    centre_scanner: np.ndarray
    cov_scanner: np.ndarray
    radius: float
    n_inliers: int
    pose_key: str = ''
    station: str = ''
    T_station_ics: np.ndarray | None = None
    cov_station_ics: np.ndarray | None = None
    label: object = None
    plate: tuple | None = None       # (point, normal, cov_normal, var_offset), scanner frame


def _topic(ev):
    return (ev.t_ns, ev.topic, ev.payload) if hasattr(ev, 'topic') else tuple(ev)


def _cloud_xyz(payload) -> np.ndarray:
    c = payload['cloud'] if 'cloud' in payload else payload['points']
    return np.stack([c['x'], c['y'], c['z']], axis=1).astype(np.float64)


def _rest_intervals(events) -> list[tuple[int, int]]:
    """(start, end) ns of the intervals where ``/robot/moving`` reported false."""
    out, start, last = [], None, None
    for t, topic, p in events:
        if topic != tp.ROBOT_MOVING:
            continue
        moving = bool(p['data'] if isinstance(p, dict) else p)
        last = t
        if not moving and start is None:
            start = t
        elif moving and start is not None:
            out.append((start, t))
            start = None
    if start is not None:
        out.append((start, (last or start) + 10 ** 12))
    return out


def fuse_poses(Ts, covs) -> tuple[np.ndarray, np.ndarray]:
    """Covariance-weighted mean of repeated measurements of one static pose (on SE(3),
    in the tangent space at the first; Gauss-Newton, 3 steps): 4x4 and 6x6."""
    T = np.asarray(Ts[0], dtype=np.float64)
    infos = [np.linalg.inv(c) for c in covs]
    cov = np.linalg.inv(np.sum(infos, axis=0))
    for _ in range(3):
        d = cov @ np.sum([W @ boxminus(Tk, T) for W, Tk in zip(infos, Ts, strict=True)], axis=0)
        T = boxplus(T, d)
    return T, 0.5 * (cov + cov.T)


def scan_poses(events, *, pose_mode: str = 'nearest', max_gap_ns: int = 3_000_000_000,
               pose_topic: str = tp.TRACKER_ICS_POSE
               ) -> dict[int, tuple[str, str, np.ndarray, np.ndarray]]:
    """``{scan_id: (pose_key, station, T_station_ics, cov)}`` for every scan with a pose.

    A scan with no ICS pose of a resting scanner within ``max_gap_ns`` is left out.
    ``pose_topic``: ``/tracker/ics_pose`` (station ``tracker_<k>``) or ``/igps/sensor_pose``
    (station ``igps``); the station is the pose's ``frame_id``.
    """
    if pose_mode not in POSE_MODES:
        raise InputError('pose_mode', f'one of {POSE_MODES}', pose_mode)
    evs = [_topic(e) for e in events]
    rest = _rest_intervals(evs)

    def interval(t):
        for k, (a, b) in enumerate(rest):
            if a <= t < b:
                return k
        return None

    poses = [(t, p['frame_id'], np.asarray(p['T']), np.asarray(p['covariance']))
             for t, topic, p in evs if topic == pose_topic]
    scans = [(p['scan_id'], t) for t, topic, p in evs if topic == tp.SCANNER_INFO]
    out = {}
    for sid, t in scans:
        k = interval(t) if rest else None
        cand = [(i, q) for i, q in enumerate(poses)
                if abs(q[0] - t) <= max_gap_ns and (not rest or interval(q[0]) == k)]
        if not cand:
            continue
        if pose_mode == 'nearest':
            i, q = min(cand, key=lambda c: abs(c[1][0] - t))
            out[int(sid)] = (f'pose{i}', q[1], q[2], q[3])
            continue
        st = min(cand, key=lambda c: abs(c[1][0] - t))[1][1]
        # every pose of the resting interval, not only those within the gap
        same = [(i, q) for i, q in enumerate(poses)
                if q[1] == st and (interval(q[0]) == k if rest else abs(q[0] - t) <= max_gap_ns)]
        T, C = fuse_poses([q[2] for _, q in same], [q[3] for _, q in same])
        out[int(sid)] = ('dwell' + '-'.join(str(i) for i, _ in same), st, T, C)
    return out


def fit_scans(events, *, nominal_radius: float, known_radius: bool = True,
              sigma: float | None = None, min_inliers: int = 50, plate: bool = False,
              progress=None) -> list[CentreObs]:
    """Fit every sphere of ``nominal_radius`` (m) in every ``/scanner/points`` cloud.

    ``sigma``: per-point noise along the normal (m) for the fit covariance (None: a
    posteriori).  ``plate``: also fit the dominant plane around the spheres
    (:func:`lsmetro_ros.verify.plane_aid.fit_plate`).  A scan where no sphere passes
    contributes nothing.
    """
    from lsmetro_ros.core.sphere_fit import fit_spheres
    from lsmetro_ros.errors import DegenerateError

    evs = [_topic(e) for e in events]
    info = {p['scan_id']: p for t, topic, p in evs if topic == tp.SCANNER_INFO}
    by_stamp = {int(p['stamp_ns']): sid for sid, p in info.items() if 'stamp_ns' in p}
    out: list[CentreObs] = []
    clouds = [(t, p) for t, topic, p in evs if topic == tp.SCANNER_POINTS]
    for n, (t, p) in enumerate(clouds):
        sid = int(p['scan_id']) if 'scan_id' in p else int(by_stamp.get(int(t), n))
        try:
            fits = fit_spheres(_cloud_xyz(p), nominal_radius=nominal_radius,
                               known_radius=known_radius, sigma=sigma,
                               min_inliers=min_inliers, seed=sid)
        except DegenerateError:
            fits = []
        vp = str(info.get(sid, {}).get('viewpoint', ''))
        pl = None
        if plate and fits:
            from lsmetro_ros.verify.plane_aid import fit_plate
            pl = fit_plate(_cloud_xyz(p), [f.centre for f in fits], radius=nominal_radius,
                           seed=sid)
        for f in fits:
            out.append(CentreObs(sid, int(t), vp, np.asarray(f.centre), np.asarray(f.cov_centre),
                                 float(f.radius), int(f.n_inliers), plate=pl))
        if progress is not None:
            progress(f'scan {n + 1}/{len(clouds)}: {len(fits)} sphere(s)')
    return out


def world_centres(obs: list[CentreObs], poses: dict, *, T_world_station: dict,
                  T_ics_scanner: np.ndarray, cov_ics_scanner: np.ndarray,
                  pose_override: dict | None = None, cross_cov: dict | None = None):
    """Map fitted centres into world with their joint covariance.

    poses : :func:`scan_poses` output; T_world_station : ``{station: (T 4x4, cov 6x6)}``;
    pose_override : ``{pose key: (T, cov)}`` replacing pose shots (e.g. after the plate
    aid), with their ``cross_cov`` ``{(key_a, key_b): 6x6}``.
    Returns ``(kept obs, points_world (N, 3), cov_world (3N, 3N))``; observations whose scan
    has no pose or whose station is not in the field are dropped.
    """
    kept, chains = [], []
    for o in obs:
        if o.scan_id not in poses:
            continue
        key, st, T, C = poses[o.scan_id]
        if st not in T_world_station:
            continue
        o.pose_key, o.station, o.T_station_ics, o.cov_station_ics = key, st, T, C
        if pose_override and key in pose_override:
            T, C = pose_override[key]
        Tf, Cf = T_world_station[st]
        chains.append([ChainLink(f'field:{st}', Tf, Cf), ChainLink(key, T, C),
                       ChainLink('calibration', T_ics_scanner, cov_ics_scanner)])
        kept.append(o)
    if not kept:
        return kept, np.zeros((0, 3)), np.zeros((0, 0))
    pw, Cw = propagate_chain(np.array([o.centre_scanner for o in kept]),
                             np.array([o.cov_scanner for o in kept]), chains,
                             cross_cov=cross_cov)
    return kept, pw, Cw


def label_by_reference(points_world, reference: dict, *, gate_m: float = 0.005) -> list:
    """Label each point with the key of the nearest reference centre within ``gate_m``
    (None if none).  reference : ``{label: (3,) m}`` (the sphere positions of the set-up,
    known to the operator to a few mm)."""
    keys = list(reference)
    R = np.array([reference[k] for k in keys]).reshape(-1, 3)
    out = []
    for p in np.asarray(points_world).reshape(-1, 3):
        d = np.linalg.norm(R - p, axis=1)
        j = int(np.argmin(d)) if len(d) else -1
        out.append(keys[j] if j >= 0 and d[j] <= gate_m else None)
    return out


def fuse_spheres(points_world, cov_world, labels):
    """Fuse the views of each labelled sphere; unlabelled points are dropped.

    Returns ``(labels, centres (G, 3), cov (3G, 3G))`` (see core.verify.fuse_joint).
    """
    keep = [i for i, lab in enumerate(labels) if lab is not None]
    if not keep:
        raise InputError('labels', 'at least one labelled sphere', 'none')
    idx = np.array([[3 * i, 3 * i + 1, 3 * i + 2] for i in keep]).ravel()
    lab_arr = np.empty(len(keep), dtype=object)
    lab_arr[:] = [labels[i] for i in keep]
    codes = {lab: n for n, lab in enumerate(dict.fromkeys(lab_arr.tolist()))}
    g = np.array([codes[lab] for lab in lab_arr])
    _, fused, C = fuse_joint(np.asarray(points_world)[keep], np.asarray(cov_world)[np.ix_(idx,
                                                                                         idx)], g)
    inv = {n: lab for lab, n in codes.items()}
    return [inv[n] for n in sorted(inv)], fused, C


def true_centres(cell, ids) -> dict:
    """``{id: true world centre}`` of the cell's targets (simulation only)."""
    return {i: np.asarray(cell.targets[i]['xyz'], dtype=np.float64) for i in ids}


def scanner_frame(points_world, T_world_scanner) -> np.ndarray:
    """(N, 3) world points in the scanner frame of ``T_world_scanner`` (helper)."""
    return transform_points(invert(T_world_scanner), points_world)
