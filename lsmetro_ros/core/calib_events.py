"""A calibration run from its measurement records: the MNCT run (RLSHS §5.2) and the iGPS
run (iGPS paper §4), no ROS here.

A run is read from ``(t_ns, key, payload)`` records (the simulation's events, or
``io.bag.read_payloads``).  Core does not know the topic names: each record plays one of
the :data:`ROLES` (the tracker's measurement rows, the scanner's clouds, the robot's
settled/moving flag, the iGPS receiver rows), given by the caller as ``streams``
``{key: role}`` (``io.topics.CALIBRATION_STREAMS`` for the package's topics), or, without
``streams``, by the payload's own fields (:func:`payload_role`: a ``kind``/``target_id`` row
set is the tracker's, ``receiver_id`` the iGPS's, a bare cloud the scanner's, ``data`` the
robot's flag).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import product

import numpy as np

from lsmetro_ros.core.fusion import fuse_points
from lsmetro_ros.core.registration import rigid_transform
from lsmetro_ros.core.rlshs_calib import largest_triangle
from lsmetro_ros.core.se3 import boxminus, invert, point_covariance_from_pose, transform_points
from lsmetro_ros.core.sphere_fit import fit_spheres
from lsmetro_ros.errors import DegenerateError, InputError

__all__ = ['ROLES', 'payload_role', 'MnctPosition', 'MnctData', 'mnct_data_from_events',
           'match_to_nominal', 'resolve_symmetry', 'scanner_model_from_certificates',
           'IgpsDwell', 'IgpsData', 'igps_data_from_events']

KIND_ICS, KIND_MNCT, KIND_SPHERE, KIND_MONUMENT = 1, 2, 3, 4
TRACKER, SCANNER, MOVING, RECEIVERS = ('tracker_measurements', 'scanner_points',
                                       'robot_moving', 'igps_receivers')
#: The roles a calibration run's records play.
ROLES = (TRACKER, SCANNER, MOVING, RECEIVERS)


def payload_role(payload) -> str | None:
    """The role of a record by its payload's fields (None: not a calibration record)."""
    if isinstance(payload, bool):
        return MOVING
    if not isinstance(payload, dict):
        return None
    if 'receiver_id' in payload:
        return RECEIVERS
    if 'kind' in payload and 'target_id' in payload:
        return TRACKER
    if 'data' in payload and len(payload) == 1:
        return MOVING
    if ('cloud' in payload or 'points' in payload) and 'T' not in payload:
        return SCANNER
    return None


def _records(events, streams):
    """``(t, role, payload)`` of the records with a role, in time order."""
    if streams is not None:
        bad = sorted(set(streams.values()) - set(ROLES))
        if bad:
            raise InputError('streams', f'roles among {ROLES}', bad)
        out = [(t, streams[k], p) for t, k, p in events if k in streams]
    else:
        out = [(t, payload_role(p), p) for t, _, p in events]
        out = [e for e in out if e[1] is not None]
    return sorted(out, key=lambda e: e[0])


@dataclass
class MnctPosition:
    """One relative position of tracker, scanner and MNCT (RLSHS §5.2).

    station : tracker frame name (``tracker_<k>``).
    tracker_mnct : {target_id: (xyz (3,), cov (3, 3))} MNCT ball centres in the station
        frame, repeats fused.
    tracker_ics : {nest_id: (xyz, cov)} ICS nests in the station frame while the scanner
        rested at this position, repeats fused.
    scanner : {target_id: (xyz, cov)} sphere centres in the scanner frame, scans fused.
    n_scans : scans used; scan_times : their stamps (ns).
    candidates : id orders of the first scan's centres that fit the target rigidly (a
        symmetric target has several; :func:`resolve_symmetry` picks one).
    scanner_scans : {target_id: tuple of the scan indices that saw it} (for the systematic
        part of the centres' covariance, :func:`scanner_covariance`).
    """

    station: str
    tracker_mnct: dict
    tracker_ics: dict
    scanner: dict
    n_scans: int = 0
    scan_times: list = field(default_factory=list)
    candidates: list = field(default_factory=list)
    scanner_scans: dict = field(default_factory=dict)


@dataclass
class MnctData:
    """A calibration run on the MNCT with the published certificates (no truth)."""

    positions: list
    mnct_nominal: dict          # {target_id: xyz in the MNCT frame}
    mnct_sigma: float           # per-coordinate CMM sigma (m)
    ics_nominal: dict           # {nest_id: xyz in the ICS frame}
    ics_sigma: float
    ball_radius: float
    scanner_model: dict | None = None   # rig.scanner of the certificates (data sheet)


def _fuse(items):
    """Fuse a list of (xyz, cov) of one point."""
    x = np.array([i[0] for i in items])
    C = np.array([i[1] for i in items])
    return fuse_points(x, C)


def _rows_cov(p, k):
    return np.array([[p['cov_xx'][k], p['cov_xy'][k], p['cov_xz'][k]],
                     [p['cov_xy'][k], p['cov_yy'][k], p['cov_yz'][k]],
                     [p['cov_xz'][k], p['cov_yz'][k], p['cov_zz'][k]]])


def _cloud_points(payload):
    cl = payload.get('cloud') if isinstance(payload, dict) else None
    if cl is None:
        cl = payload.get('points')
    return np.stack([np.asarray(cl['x'], float), np.asarray(cl['y'], float),
                     np.asarray(cl['z'], float)], axis=1)


def _settled_intervals(events, *, end_margin_ns: int = 300_000_000):
    """[(t0, t1)] where the robot's moving flag was False.

    In a bag the flag (``std_msgs/Bool``, no header) carries the recorder's receive time, up to a
    clock tick after the change: each interval ends ``end_margin_ns`` early so that data
    taken as the robot starts to move are not counted as settled.
    """
    out, t0 = [], None
    for t, topic, p in events:
        if topic != MOVING:
            continue
        moving = bool(p['data'] if isinstance(p, dict) else p)
        if not moving and t0 is None:
            t0 = t
        elif moving and t0 is not None:
            out.append((t0, t - end_margin_ns))
            t0 = None
    if t0 is not None:
        out.append((t0, np.iinfo(np.int64).max))
    return out


def _interval_finder(intervals):
    """``f(t)``: the index of the interval [t0, t1) holding ``t``, or None."""
    starts = np.array([a for a, _ in intervals], dtype=np.int64)
    ends = np.array([b for _, b in intervals], dtype=np.int64)

    def find(t):
        k = int(np.searchsorted(starts, t, side='right')) - 1
        return k if k >= 0 and t < ends[k] else None

    return find


def match_to_nominal(points, nominal: dict, *, tol: float = 3e-4):
    """All assignments of measured centres (N, 3) to nominal ids consistent with a rigid
    motion: list of ``(ids (N,) array, rms m)``, best first.

    A symmetric artifact gives several (its symmetries); the caller resolves them.
    Raises DegenerateError when fewer than 3 points or no assignment fits within ``tol``.
    """
    p = np.asarray(points, dtype=np.float64)
    ids = np.array(sorted(nominal))
    Q = np.array([nominal[i] for i in ids])
    if p.shape[0] < 3:
        raise DegenerateError(f'sphere identification needs >= 3 centres, got {p.shape[0]}')
    i, j, k = largest_triangle(p)
    dij, dik, djk = (np.linalg.norm(p[a] - p[b]) for a, b in ((i, j), (i, k), (j, k)))
    D = np.linalg.norm(Q[:, None] - Q[None], axis=2)
    found = {}
    for a, b, c in product(range(len(ids)), repeat=3):
        if len({a, b, c}) < 3:
            continue
        if (abs(D[a, b] - dij) > tol or abs(D[a, c] - dik) > tol or abs(D[b, c] - djk) > tol):
            continue
        T = rigid_transform(Q[[a, b, c]], p[[i, j, k]])
        mapped = transform_points(T, Q)
        dist = np.linalg.norm(p[:, None] - mapped[None], axis=2)
        assign = np.argmin(dist, axis=1)
        if len(set(assign.tolist())) < len(assign) or np.any(dist[np.arange(len(p)), assign]
                                                              > tol):
            continue
        T = rigid_transform(Q[assign], p)
        rms = float(np.sqrt(np.mean(np.sum((transform_points(T, Q[assign]) - p) ** 2, 1))))
        key = tuple(ids[assign].tolist())
        if rms < tol and (key not in found or rms < found[key]):
            found[key] = rms
    if not found:
        raise DegenerateError(f'sphere identification: the {len(p)} centres match no subset '
                              f'of the nominal target within {tol * 1e3:.3g} mm')
    return sorted(((np.array(k), v) for k, v in found.items()), key=lambda kv: kv[1])


def mnct_data_from_events(events, certificates: dict, *, min_inliers: int = 200,
                          progress=None, streams=None) -> MnctData:
    """Gather an MNCT calibration run from ``(t_ns, topic, payload)`` events.

    certificates : ``cell.certificates()`` / ``certificates.yaml`` (MNCT artifact points,
        radii, CMM sigma; rig ICS nests).
    Scans and ICS-nest measurements are taken only while the robot is settled (its moving
    flag false; ``streams``: see the module docstring); each
    settled interval with scans and >= 3 ICS nests is one position.  Sphere centres are
    identified against the MNCT certificate (its symmetries are resolved later, in
    :func:`resolve_symmetry`).
    """
    events = _records(events, streams)
    arts = certificates.get('artifacts', {})
    mnct = next((a for a in arts.values() if a.get('type') == 'mnct' or a.get('kind') == 2),
                None)
    if mnct is None:
        raise InputError('certificates', 'an MNCT artifact (type mnct)', sorted(arts))
    nominal = {int(k): np.asarray(v, float) for k, v in mnct['points'].items()}
    radii = [float(r) for r in mnct.get('radii', {}).values()]
    radius = float(np.median(radii)) if radii else 0.00635
    rig = certificates.get('rig', {})
    ics_nom = {int(k): np.asarray(v, float) for k, v in rig.get('ics_nests', {}).items()}
    if len(ics_nom) < 3:
        raise InputError('certificates', 'rig.ics_nests with >= 3 nests', len(ics_nom))
    ms = float(mnct.get('distance_sigma_m', 1e-6)) / np.sqrt(2.0)
    isg = float(rig.get('distance_sigma_m', 1e-6)) / np.sqrt(2.0)
    interval = _interval_finder(_settled_intervals(events))

    mnct_obs: dict = {}
    ics_obs: dict = {}
    scans: dict = {}
    for t, topic, p in events:
        if topic == TRACKER:
            st = p['frame_id']
            for k in range(len(p['kind'])):
                xyz = np.array([p['x'][k], p['y'][k], p['z'][k]], float)
                tid, kind = int(p['target_id'][k]), int(p['kind'][k])
                if kind == KIND_MNCT and tid in nominal:
                    mnct_obs.setdefault(st, {}).setdefault(tid, []).append((xyz, _rows_cov(p, k)))
                elif kind == KIND_ICS and tid in ics_nom:
                    n = interval(t)
                    if n is not None:
                        ics_obs.setdefault(n, {}).setdefault(st, {}).setdefault(
                            tid, []).append((xyz, _rows_cov(p, k)))
        elif topic == SCANNER:
            n = interval(t)
            if n is not None:
                scans.setdefault(n, []).append((int(t), _cloud_points(p)))
    positions = []
    n_total = sum(len(v) for v in scans.values())
    done = 0
    for n in sorted(scans):
        if n not in ics_obs:
            continue
        st = max(ics_obs[n], key=lambda s: sum(len(v) for v in ics_obs[n][s].values()))
        ics = {tid: _fuse(v) for tid, v in ics_obs[n][st].items()}
        if len(ics) < 3 or st not in mnct_obs:
            continue
        per_scan = []
        for _, pts in scans[n]:
            fits = fit_spheres(pts, nominal_radius=radius, known_radius=True,
                               min_inliers=min_inliers)
            per_scan.append(fits)
            done += 1
            if progress:
                progress(done, n_total)
        ref = np.array([f.centre for f in per_scan[0]])
        cand = match_to_nominal(ref, nominal)
        ids = cand[0][0]
        groups: dict = {}
        seen: dict = {}
        for s_idx, fits in enumerate(per_scan):
            for f in fits:
                d = np.linalg.norm(ref - f.centre, axis=1)
                j = int(np.argmin(d))
                if d[j] < 0.5e-3:
                    groups.setdefault(int(ids[j]), []).append((f.centre, f.cov_centre))
                    seen.setdefault(int(ids[j]), []).append(s_idx)
        scanner = {tid: _fuse(v) for tid, v in groups.items()}
        positions.append(MnctPosition(
            st, {tid: _fuse(v) for tid, v in mnct_obs[st].items()}, ics, scanner, len(per_scan),
            scan_times=[t for t, _ in scans[n]], candidates=[c[0] for c in cand],
            scanner_scans={tid: tuple(v) for tid, v in seen.items()}))
    if not positions:
        raise DegenerateError('calibration run: no position with scans, >= 3 ICS nests and '
                              'tracker MNCT measurements (too few poses)')
    data = MnctData(positions, nominal, ms, ics_nom, isg, radius,
                    scanner_model=scanner_model_from_certificates(certificates))
    resolve_symmetry(data)
    return data


def scanner_model_from_certificates(certificates: dict) -> dict | None:
    """The scanner's published error model (``rig.scanner``: per-exposure strain and
    rigid sigmas), or None when the certificates do not give one (then the centres'
    covariance is the fits' own, white noise only)."""
    sc = (certificates.get('rig') or {}).get('scanner')
    if not sc:
        return None
    out = {}
    for k in ('per_scan_strain', 'per_scan_translation_m', 'per_scan_rotation_rad'):
        v = float(sc.get(k, 0.0))
        if not (np.isfinite(v) and v >= 0):
            raise InputError(f'certificates: rig.scanner.{k}', 'a non-negative number', v)
        out[k] = v
    out['model'] = str(sc.get('model', ''))
    return out


def _with_ids(pos, ids):
    """Re-key a position's scanner centres with another candidate id order."""
    return _rekey(pos, ids, pos.scanner)


def _rekey(pos, ids, d):
    old = pos.candidates[0]
    remap = {int(a): int(b) for a, b in zip(old, ids, strict=True)}
    return {remap[k]: v for k, v in d.items()}


def resolve_symmetry(data: MnctData) -> None:
    """Choose, per position, the id assignment that makes ``T_ics_scanner`` agree across
    positions (a symmetric target has several rigid matches per view); in place."""
    cands = []
    for pos in data.positions:
        xs = []
        for ids in pos.candidates:
            sc = _with_ids(pos, ids)
            try:
                X, _ = _conventional_position(pos, sc, data)
            except DegenerateError:
                X = None
            xs.append((ids, sc, X))
        cands.append([c for c in xs if c[2] is not None])
    if any(not c for c in cands):
        raise DegenerateError('sphere identification failed at a position')
    if len(data.positions) == 1:
        if len(cands[0]) > 1:
            raise DegenerateError('sphere identification ambiguous: the target is symmetric '
                                  'and one position cannot resolve it (too few poses)')
        pos = data.positions[0]
        pos.scanner_scans = _rekey(pos, cands[0][0][0], pos.scanner_scans)
        pos.scanner = cands[0][0][1]
        return
    best, best_cost = None, np.inf
    for combo in product(*[range(len(c)) for c in cands]):
        Xs = [cands[k][i][2] for k, i in enumerate(combo)]
        cost = 0.0
        for a in range(len(Xs)):
            for b in range(a + 1, len(Xs)):
                d = boxminus(Xs[a], Xs[b])
                cost += np.sum(d[:3] ** 2) + 0.1 ** 2 * np.sum(d[3:] ** 2)
        if cost < best_cost:
            best, best_cost = combo, cost
    for k, i in enumerate(best):
        pos = data.positions[k]
        pos.scanner_scans = _rekey(pos, cands[k][i][0], pos.scanner_scans)
        pos.scanner = cands[k][i][1]


# ------------------------------------------------------------------ per-position steps

def _pairs(d_meas, d_nom):
    ids = sorted(set(d_meas) & set(d_nom))
    return ids, np.array([d_meas[i][0] for i in ids]), np.array([d_meas[i][1] for i in ids]), \
        np.array([d_nom[i] for i in ids])


def _conventional_position(pos, scanner, data):
    """Raw SVD registrations at one position: (T_ics_scanner, T_tracker_ics)."""
    ids = sorted(set(scanner) & set(pos.tracker_mnct))
    if len(ids) < 3:
        raise DegenerateError(f'position at {pos.station}: {len(ids)} common points (< 3)')
    ps = np.array([scanner[i][0] for i in ids])
    pt = np.array([pos.tracker_mnct[i][0] for i in ids])
    T_t_s = rigid_transform(ps, pt)
    _nid, q_t, _, q_n = _pairs(pos.tracker_ics, data.ics_nominal)
    T_t_i = rigid_transform(q_n, q_t)
    return invert(T_t_i) @ T_t_s, T_t_i


@dataclass
class IgpsDwell:
    """One settled robot pose of an iGPS calibration run.

    receivers : {receiver_id: (xyz (3,), cov (3, 3))} rig receivers in the igps frame, fused
        over the dwell (every epoch at the iGPS rate).
    spheres : {sphere_id: (xyz, cov)} identified board sphere centres in the scanner frame.
    t_ns : the scan's stamp.
    receivers_scan : the same for the single iGPS epoch nearest the scan (the paper records
        the i5IS data once per position; the unit in operation uses the current epoch).
    """

    receivers: dict
    spheres: dict
    t_ns: int
    receivers_scan: dict | None = None


@dataclass
class IgpsData:
    """An iGPS calibration run (iGPS paper §4) with the certificate data (no truth)."""

    dwells: list
    board_nominal: dict         # {sphere_id: xyz in the board frame}
    board_sigma: float          # per-coordinate CMM sigma (m)
    sphere_radius: float
    receivers_nominal: dict     # {receiver_id: xyz in the ICS}
    probe_id: int | None        # the sphere the tracker probed with its SMR (eq. 4)
    probe_igps: tuple | None    # (xyz, cov) of its centre in the igps frame (via monuments;
    #                             cov includes the iGPS static error the alignment misfit shows)
    T_igps_tracker: tuple | None  # (T, cov scaled by the variance factor, static var/axis m^2)
    frame_points: int = 4       # sensor frame by the 3- or 4-point method (§2.2)


def igps_data_from_events(events, certificates: dict, *, smr_radius: float = 0.00635,
                          frame_points: int = 4, min_inliers: int = 200,
                          progress=None, streams=None) -> IgpsData:
    """Gather an iGPS calibration run from ``(t_ns, topic, payload)`` events.

    Rig receivers are fused over each settled interval (the moving flag false) with a
    scan; the board spheres of the scan are fitted and identified against the board
    certificate (>= 3 in view), else the one nearest the optical axis is taken as the probed
    sphere (the view aims at it).  The tracker's monument measurements align tracker and
    iGPS (weighted registration); its SMR probe points give the probed sphere's centre
    (iGPS eq. 4: radius ``R_sphere + smr_radius``).
    """
    from lsmetro_ros.core.registration import weighted_rigid
    from lsmetro_ros.core.sphere_fit import fit_probed_sphere

    events = _records(events, streams)
    arts = certificates.get('artifacts', {})
    board = next((a for a in arts.values() if a.get('type') == 'sphere_board'), None)
    if board is None:
        raise InputError('certificates', 'a sphere_board artifact', sorted(arts))
    nominal = {int(k): np.asarray(v, float) for k, v in board['points'].items()}
    radius = float(np.median([float(r) for r in board.get('radii', {}).values()] or [0.0127]))
    rig = certificates.get('rig', {})
    rec_nom = {int(r['id']): np.asarray(r['xyz'], float) for r in rig.get('igps_receivers', [])}
    if len(rec_nom) < 3:
        raise InputError('certificates', 'rig.igps_receivers with >= 3 receivers', len(rec_nom))
    interval = _interval_finder(_settled_intervals(events))
    # the scanner's per-exposure strain (data sheet error model, rig.scanner): a centre c in
    # the scanner frame moves by E c, cov (s^2 / 2)(|c|^2 I + c c^T) for the isotropic strain
    # ensemble of sim/scanner.draw_strain (the correlation between the spheres of one scan
    # is left out: block-diagonal)
    strain = float((rig.get('scanner') or {}).get('per_scan_strain', 0.0) or 0.0)

    def centre_cov(f):
        c = np.asarray(f.centre, float)
        return f.cov_centre + 0.5 * strain ** 2 * (c @ c * np.eye(3) + np.outer(c, c))

    rec: dict = {}
    epochs: dict = {}
    mon_igps: dict = {}
    mon_trk: dict = {}
    probe: dict = {}
    scans: dict = {}
    for t, topic, p in events:
        if topic == RECEIVERS:
            n = interval(t)
            for k in range(len(p['receiver_id'])):
                rid, sid = int(p['receiver_id'][k]), int(p['sensor_id'][k])
                item = (np.array([p['x'][k], p['y'][k], p['z'][k]], float), _rows_cov(p, k))
                if sid == 0:
                    mon_igps.setdefault(rid, []).append(item)
                elif n is not None and rid in rec_nom:
                    rec.setdefault(n, {}).setdefault(rid, []).append(item)
                    epochs.setdefault(n, {}).setdefault(int(t), {})[rid] = item
        elif topic == TRACKER:
            for k in range(len(p['kind'])):
                item = (np.array([p['x'][k], p['y'][k], p['z'][k]], float), _rows_cov(p, k))
                tid, kind = int(p['target_id'][k]), int(p['kind'][k])
                if kind == KIND_MONUMENT:
                    mon_trk.setdefault(tid, []).append(item)
                elif kind == KIND_SPHERE:
                    probe.setdefault(tid, []).append(item)
        elif topic == SCANNER:
            n = interval(t)
            if n is not None:
                scans.setdefault(n, []).append((t, _cloud_points(p)))
    T_igps_trk = None
    common = sorted(set(mon_igps) & set(mon_trk))
    if len(common) >= 3:
        a = [_fuse(mon_trk[i]) for i in common]
        b = [_fuse(mon_igps[i]) for i in common]
        reg = weighted_rigid(np.array([x for x, _ in a]), np.array([x for x, _ in b]),
                             cov_b=np.array([c for _, c in a]),
                             cov_a=np.array([c for _, c in b]))
        # the fused monument covariances hold the iGPS's white (per-epoch) scatter only; its
        # static error is mostly constant in time (iGPS paper Table 1: 47 um between the two
        # instruments at static points), which the alignment misfit shows: scale by the
        # a-posteriori variance factor when it exceeds 1, and give every point mapped into
        # the igps frame the static error per axis that the misfit implies
        vf_ = max(1.0, float(reg.variance_factor))
        s2_static = float(np.sum(reg.residuals_a ** 2) / max(reg.dof, 1))
        T_igps_trk = (reg.T_a_b, reg.cov * vf_, s2_static)
    probe_id, probe_igps = None, None
    if probe and T_igps_trk is not None:
        probe_id = max(probe, key=lambda i: len(probe[i]))
        pts = np.array([x for x, _ in probe[probe_id]])
        sig = np.sqrt(np.mean([np.trace(c) / 3 for _, c in probe[probe_id]]))
        f = fit_probed_sphere(pts, sphere_radius=radius, probe_radius=smr_radius, sigma=sig)
        c = transform_points(T_igps_trk[0], f.centre[None])[0]
        C = point_covariance_from_pose(T_igps_trk[0], T_igps_trk[1], f.centre[None],
                                       f.cov_centre)[0] + np.eye(3) * T_igps_trk[2]
        probe_id, probe_igps = int(probe_id), (c, C)
    dwells = []
    total = sum(len(v) for v in scans.values())
    done = 0
    for n in sorted(scans):
        if n not in rec or len(rec[n]) < frame_points:
            continue
        recv = {rid: _fuse(v) for rid, v in rec[n].items()}
        for t, pts in scans[n][:1]:
            done += 1
            if progress:
                progress(done, total)
            try:
                fits = fit_spheres(pts, nominal_radius=radius, known_radius=True,
                                   min_inliers=min_inliers)
            except DegenerateError:
                continue
            C = np.array([f.centre for f in fits])
            spheres = {}
            if len(fits) >= 3:
                try:
                    ids = match_to_nominal(C, nominal)[0][0]
                    spheres = {int(i): (f.centre, centre_cov(f))
                               for i, f in zip(ids, fits, strict=True)}
                except DegenerateError:
                    spheres = {}
            if not spheres and probe_id is not None:
                j = int(np.argmin(np.hypot(C[:, 0], C[:, 1])))
                spheres = {probe_id: (fits[j].centre, centre_cov(fits[j]))}
            if spheres:
                # the iGPS epoch nearest the scan: what the unit uses in operation
                te = min(epochs[n], key=lambda x: abs(x - t))
                dwells.append(IgpsDwell(recv, spheres, int(t), epochs[n][te]))
    if len(dwells) < 3:
        raise DegenerateError(f'iGPS calibration run: {len(dwells)} usable dwells (scan + '
                              f'{frame_points} receivers), need >= 3 (too few poses)')
    return IgpsData(dwells, nominal, float(board.get('distance_sigma_m', 1e-6)) / np.sqrt(2),
                    radius, rec_nom, probe_id, probe_igps, T_igps_trk, frame_points)
