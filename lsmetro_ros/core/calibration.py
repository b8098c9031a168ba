"""Calibration of ``T_ics_scanner``: the papers' methods and the project's own.

Methods (``METHODS``):

* ``conventional`` -- the indirect method RLSHS compares against (Fig. 11): per position
  ``T_tracker_scanner`` and ``T_tracker_ics`` by unweighted SVD registration of the raw
  (repeat-averaged) points, ``T_ics_scanner = T_tracker_ics^-1 T_tracker_scanner`` (eq. 6),
  averaged over the positions.
* ``rlshs-mnct`` -- RLSHS §3: distance-constrained correction of the common points of both
  instruments and of the ICS nests (§3.3, with virtual points, Fig. 6), three-point initial
  transform and the weighted Bursa-Wolf correction (§3.4) of each transform, eq. 7 per
  position, positions combined by their covariances.
* ``igps-tracker`` (M-A) / ``igps-no-tracker`` (M-B) -- the iGPS paper's eq. 1-2, 8-9 and
  eq. 3, 10-12 (see :func:`calibrate_igps`).
* ``lsmetro`` -- one weighted adjustment of all observations of the run (every fused tracker
  point with its 3x3 covariance, every sphere centre with its covariance, the CMM
  certificates as priors) on SE(3) x R^3, giving the full 6x6 covariance of
  ``T_ics_scanner`` (:class:`Adjustment`).

The module holds the adjustment engine (:class:`Adjustment`), the extraction of a
calibration run from measurement events (``(t_ns, topic, payload)`` as ``sim.cell`` and
``io.bag.read_payloads`` give them; no ROS here) and the methods.  Every method returns a
:class:`CalibrationResult` whose ``report`` holds the paper's error measure and, given the
truth, the errors against it and the CRLB ratio.

Adjustment unknowns are named poses (4x4, perturbed with ``se3.boxplus``: parent-frame
rotation vector and additive translation, REP 103 order) and named points (3,).
Observations: ``point_obs(y, cov, chain, point)`` -- a point ``y`` (3,) with covariance
modelled as ``T_1^{s_1} ... T_n^{s_n} p`` (``chain = [(pose, +1 | -1), ...]``, ``p`` a point
unknown or a fixed (3,) array); ``group_obs`` -- several such points with one joint
covariance; ``pose_prior``; ``point_prior``.

Scanner sphere centres carry the scanner's systematic error of each exposure (a strain of
its frame, ``sim/scanner.py``): the centres of one position are correlated.  The error model
comes with the certificates (``rig.scanner``: the data sheet's figures, not truth);
:func:`scanner_covariance` gives the joint covariance of a position's fused centres
(``lsmetro`` uses it whole, the papers' methods its 3x3 blocks, as they weight per point).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import product
from typing import Any

import numpy as np

from lsmetro_ros.core.fusion import fuse_points
from lsmetro_ros.core.handeye import so3_left_jac_inv, solve_axb, solve_axyb
from lsmetro_ros.core.registration import registration_covariance, rigid_transform
from lsmetro_ros.core.rlshs_calib import (
    VirtualPoint,
    bursa_wolf,
    distance_constrained_adjustment,
    largest_triangle,
)
from lsmetro_ros.core.se3 import (
    boxminus,
    boxplus,
    compose_covariance,
    invert,
    invert_covariance,
    point_covariance_from_pose,
    skew,
    transform_points,
)
from lsmetro_ros.core.sphere_fit import exposure_covariance, fit_spheres
from lsmetro_ros.errors import ConvergenceError, DegenerateError, InputError

__all__ = ['METHODS', 'Adjustment', 'AdjustmentResult', 'CalibrationResult', 'MnctPosition',
           'MnctData', 'mnct_data_from_events', 'match_to_nominal', 'calibrate_mnct',
           'calibrate', 'pose_errors', 'IgpsDwell', 'IgpsData', 'igps_data_from_events',
           'calibrate_igps']

METHODS = ('rlshs-mnct', 'conventional', 'igps-tracker', 'igps-no-tracker', 'lsmetro')
KIND_ICS, KIND_MNCT, KIND_SPHERE = 1, 2, 3

# ============================================================== adjustment engine

@dataclass
class AdjustmentResult:
    """Estimated poses and points, the full covariance and the residual statistics."""

    poses: dict
    points: dict
    cov: np.ndarray
    index: dict
    chi2: float
    dof: int
    iterations: int
    condition: float
    residuals: list

    @property
    def variance_factor(self) -> float:
        """A-posteriori variance factor chi2 / dof (NaN without redundancy)."""
        return self.chi2 / self.dof if self.dof > 0 else float('nan')

    def block(self, name: str) -> np.ndarray:
        """The covariance block of unknown ``name`` (a copy)."""
        i, n = self.index[name]
        return self.cov[i:i + n, i:i + n].copy()


class Adjustment:
    """Build with ``add_pose`` / ``add_point`` and the observation methods, then ``solve``."""

    def __init__(self):
        self.poses: dict[str, np.ndarray] = {}
        self.points: dict[str, np.ndarray] = {}
        self.order: list[str] = []
        self.obs: list[tuple] = []

    # ---- unknowns
    def add_pose(self, name: str, T0) -> None:
        """Add a pose unknown ``name`` with initial value ``T0`` (4x4)."""
        if name in self.poses or name in self.points:
            raise InputError('name', 'a new unknown', name)
        self.poses[name] = np.array(T0, dtype=np.float64)
        self.order.append(name)

    def add_point(self, name: str, x0) -> None:
        """Add a point unknown ``name`` with initial value ``x0`` (3,)."""
        if name in self.poses or name in self.points:
            raise InputError('name', 'a new unknown', name)
        self.points[name] = np.array(x0, dtype=np.float64).reshape(3)
        self.order.append(name)

    # ---- observations
    def point_obs(self, y, cov, chain, point, *, tag=None) -> None:
        """Observe ``point`` through ``chain`` ((pose, +1/-1) pairs) as ``y`` with ``cov``."""
        for name, s in chain:
            if name not in self.poses or s not in (1, -1):
                raise InputError('chain', 'known pose names with sign +1 or -1', (name, s))
        if isinstance(point, str) and point not in self.points:
            raise InputError('point', 'a known point name or a fixed (3,) array', point)
        self.obs.append(('pt', np.asarray(y, dtype=np.float64).reshape(3),
                         np.asarray(cov, dtype=np.float64).reshape(3, 3), list(chain),
                         point if isinstance(point, str) else np.asarray(point, float), tag))

    def group_obs(self, ys, cov, chains, points, *, tag=None) -> None:
        """Several point observations with one joint covariance (correlated errors, e.g.
        the sphere centres of one scanner position: the exposures' systematic error moves
        them together).  ys (m, 3); cov (3m, 3m) in the order of ys; chains, points: one
        per row as in :meth:`point_obs`."""
        ys = np.asarray(ys, dtype=np.float64).reshape(-1, 3)
        m = ys.shape[0]
        C = np.asarray(cov, dtype=np.float64)
        if C.shape != (3 * m, 3 * m):
            raise InputError('cov', f'({3 * m}, {3 * m}) for {m} points', C.shape)
        if len(chains) != m or len(points) != m:
            raise InputError('chains', f'{m} chains and points', (len(chains), len(points)))
        for chain, point in zip(chains, points, strict=True):
            for name, s in chain:
                if name not in self.poses or s not in (1, -1):
                    raise InputError('chain', 'known pose names with sign +1 or -1', (name, s))
            if isinstance(point, str) and point not in self.points:
                raise InputError('point', 'a known point name or a fixed (3,) array', point)
        self.obs.append(('grp', ys, C, [list(c) for c in chains],
                         [p if isinstance(p, str) else np.asarray(p, float) for p in points],
                         tag))

    def pose_prior(self, name, T, cov, *, tag=None) -> None:
        """A prior ``T`` with 6x6 ``cov`` on pose unknown ``name``."""
        if name not in self.poses:
            raise InputError('name', 'a known pose', name)
        self.obs.append(('pose', np.asarray(T, dtype=np.float64),
                         np.asarray(cov, dtype=np.float64).reshape(6, 6), name, None, tag))

    def point_prior(self, name, x, cov, *, tag=None) -> None:
        """A prior ``x`` with 3x3 ``cov`` on point unknown ``name``."""
        if name not in self.points:
            raise InputError('name', 'a known point', name)
        self.obs.append(('prior', np.asarray(x, dtype=np.float64).reshape(3),
                         np.asarray(cov, dtype=np.float64).reshape(3, 3), name, None, tag))

    # ---- model
    def _index(self):
        idx, i = {}, 0
        for name in self.order:
            n = 6 if name in self.poses else 3
            idx[name] = (i, n)
            i += n
        return idx, i

    @staticmethod
    def chain_point(poses, points, chain, point):
        """``y`` (3,) of a chain observation and the per-link data for the Jacobian."""
        p = points[point] if isinstance(point, str) else point
        # suffix points q_i (the point as the i-th link sees it) from the right
        qs = [None] * len(chain)
        q = p.copy()
        for i in range(len(chain) - 1, -1, -1):
            qs[i] = q
            T = poses[chain[i][0]]
            q = T[:3, :3] @ q + T[:3, 3] if chain[i][1] == 1 else T[:3, :3].T @ (q - T[:3, 3])
        return q, qs

    def _point_jac(self, poses, points, chain, point, idx, npar):
        y, qs = self.chain_point(poses, points, chain, point)
        J = np.zeros((3, npar))
        RL = np.eye(3)  # rotation of the prefix
        for (name, s), q in zip(chain, qs, strict=True):
            T = poses[name]
            R, t = T[:3, :3], T[:3, 3]
            i, _ = idx[name]
            if s == 1:
                J[:, i:i + 3] += RL
                J[:, i + 3:i + 6] += -RL @ skew(R @ q)
                RL = RL @ R
            else:
                A = RL @ R.T
                J[:, i:i + 3] += -A
                J[:, i + 3:i + 6] += A @ skew(q - t)
                RL = A
        if isinstance(point, str):
            i, _ = idx[point]
            J[:, i:i + 3] += RL
        return y, J

    def linearise(self, poses=None, points=None):
        """Whitened Jacobian rows: (H, g, chi2, residual list) at the given values."""
        poses = self.poses if poses is None else poses
        points = self.points if points is None else points
        idx, npar = self._index()
        H = np.zeros((npar, npar))
        g = np.zeros(npar)
        chi2 = 0.0
        res = []
        for kind, y, C, a, b, tag in self.obs:
            if kind == 'pt':
                f, Jf = self._point_jac(poses, points, a, b, idx, npar)
                r = y - f
                J = -Jf
            elif kind == 'grp':
                fJ = [self._point_jac(poses, points, ch, pt, idx, npar)
                      for ch, pt in zip(a, b, strict=True)]
                r = (y - np.array([f for f, _ in fJ])).reshape(-1)
                J = -np.vstack([Jf for _, Jf in fJ])
            elif kind == 'prior':
                r = y - points[a]
                J = np.zeros((3, npar))
                i, _ = idx[a]
                J[:, i:i + 3] = -np.eye(3)
            else:  # pose prior: r = boxminus(T_meas, T)
                T = poses[a]
                r = boxminus(y, T)
                J = np.zeros((6, npar))
                i, _ = idx[a]
                J[:3, i:i + 3] = -np.eye(3)
                J[3:, i + 3:i + 6] = -so3_left_jac_inv(-r[3:])
            W = np.linalg.inv(C)
            H += J.T @ W @ J
            g += J.T @ W @ r
            chi2 += float(r @ W @ r)
            res.append((tag, r))
        return H, g, chi2, res

    def _apply(self, d, idx):
        poses = {n: boxplus(T, d[idx[n][0]:idx[n][0] + 6]) for n, T in self.poses.items()}
        points = {n: x + d[idx[n][0]:idx[n][0] + 3] for n, x in self.points.items()}
        return poses, points

    def information(self, poses=None, points=None) -> np.ndarray:
        """Fisher information at the given values (e.g. the truth: its inverse is the CRLB)."""
        return self.linearise(poses, points)[0]

    def solve(self, *, max_iter: int = 30, tol: float = 1e-12,
              max_condition: float = 1e14) -> AdjustmentResult:
        """Gauss-Newton with step halving; raises DegenerateError when the normal matrix is
        singular (condition of its correlation form above ``max_condition``)."""
        idx, npar = self._index()
        nobs = sum(3 if o[0] in ('pt', 'prior') else o[1].size if o[0] == 'grp' else 6
                   for o in self.obs)
        if nobs < npar:
            raise DegenerateError(f'adjustment: {nobs} observations for {npar} unknowns')
        H, g, chi2, _ = self.linearise()
        it = 0
        for it in range(1, max_iter + 1):  # noqa: B007 (reported)
            D = np.sqrt(np.maximum(np.diag(H), 1e-300))
            Hn = H / np.outer(D, D)
            try:
                d = -np.linalg.solve(Hn, g / D) / D
            except np.linalg.LinAlgError:
                raise DegenerateError('adjustment: singular normal matrix') from None
            step = 1.0
            while True:
                poses, points = self._apply(step * d, idx)
                H2, g2, chi2_2, _ = self.linearise(poses, points)
                if chi2_2 <= chi2 * (1 + 1e-12) or step < 1e-6:
                    break
                step *= 0.5
            self.poses, self.points = poses, points
            H, g, chi2_old, chi2 = H2, g2, chi2, chi2_2
            if np.max(np.abs(step * d)) < tol or abs(chi2_old - chi2) < 1e-12 * max(chi2, 1):
                break
        else:
            raise ConvergenceError(f'adjustment did not converge in {max_iter} iterations')
        H, g, chi2, res = self.linearise()
        D = np.sqrt(np.maximum(np.diag(H), 1e-300))
        ev = np.linalg.eigvalsh(H / np.outer(D, D))
        cond = float(ev[-1] / max(ev[0], 1e-300))
        if cond > max_condition:
            raise DegenerateError(f'adjustment poorly determined: condition {cond:.3g} > '
                                  f'{max_condition:.3g}')
        cov = np.linalg.inv(H)
        return AdjustmentResult(poses={k: v.copy() for k, v in self.poses.items()},
                                points={k: v.copy() for k, v in self.points.items()},
                                cov=0.5 * (cov + cov.T), index=idx, chi2=chi2,
                                dof=nobs - npar, iterations=it, condition=cond, residuals=res)



# ============================================================== calibration runs (MNCT)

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
    """[(t0, t1)] where /robot/moving was False.

    In a bag ``/robot/moving`` (no header) carries the recorder's receive time, up to a
    clock tick after the change: each interval ends ``end_margin_ns`` early so that data
    taken as the robot starts to move are not counted as settled.
    """
    out, t0 = [], None
    for t, topic, p in events:
        if topic != '/robot/moving':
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
                          progress=None) -> MnctData:
    """Gather an MNCT calibration run from ``(t_ns, topic, payload)`` events.

    certificates : ``cell.certificates()`` / ``certificates.yaml`` (MNCT artifact points,
        radii, CMM sigma; rig ICS nests).
    Scans and ICS-nest measurements are taken only while ``/robot/moving`` is false; each
    settled interval with scans and >= 3 ICS nests is one position.  Sphere centres are
    identified against the MNCT certificate (its symmetries are resolved later, in
    :func:`resolve_symmetry`).
    """
    events = sorted(events, key=lambda e: e[0])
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
        if topic == '/tracker/measurements':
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
        elif topic == '/scanner/points':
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


def _covariance_summary(cov) -> dict:
    """The report's summary of a 6x6 calibration covariance: 1-sigma translation (mm, 3D)
    and rotation (deg), and its condition number."""
    ev = np.linalg.eigvalsh(cov)
    return {'sigma_translation_mm': float(np.sqrt(np.trace(cov[:3, :3]))) * 1e3,
            'sigma_rotation_deg': float(np.degrees(np.sqrt(np.trace(cov[3:, 3:])))),
            'covariance_condition': float(ev[-1] / max(ev[0], 1e-300))}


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


def _default_virtuals(nominal_pts):
    """Two virtual points (Fig. 6) on the largest triangle, one either side."""
    a, b, c = largest_triangle(nominal_pts)
    size = np.linalg.norm(nominal_pts[b] - nominal_pts[a])
    return [VirtualPoint(a, b, c, 0.5 * size), VirtualPoint(a, b, c, -0.5 * size)]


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


def calibrate_mnct(data: MnctData, method: str, *, truth: dict | None = None,
                   max_condition: float = 1e6) -> CalibrationResult:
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
    pe = paper_error(res)
    rep: dict[str, Any] = {
        'method': method,
        'calibration_error_mm': {'mean': pe['mean'] * 1e3, 'max': pe['max'] * 1e3,
                                 'per_position': [x * 1e3 for x in pe['per_position']]},
        'n_positions': len(data.positions),
        **_covariance_summary(res.cov),
    }
    if truth is not None:
        X_true = np.asarray(truth['calibration']['T_ics_scanner'], float)
        rep.update(truth_errors(res.T_ics_scanner, X_true, mnct_crlb(data, truth)))
        # the measure's floor: the same points and ICS poses with the true calibration
        floor = CalibrationResult(method, X_true, res.cov, per_position=res.per_position)
        rep['true_calibration_error_mm'] = paper_error(floor)['mean'] * 1e3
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


def calibrate(method: str, data, *, truth: dict | None = None) -> CalibrationResult:
    """Dispatch ``method`` on a calibration run (:class:`MnctData` or :class:`IgpsData`)."""
    if method not in METHODS:
        raise InputError('method', f'one of {METHODS}', method)
    if isinstance(data, MnctData):
        if method.startswith('igps'):
            raise InputError('method', 'an MNCT method for an MNCT run (rlshs-mnct, '
                             'conventional, lsmetro)', method)
        return calibrate_mnct(data, method, truth=truth)
    return calibrate_igps(data, method, truth=truth)


# ============================================================== calibration runs (iGPS)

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
                          progress=None) -> IgpsData:
    """Gather an iGPS calibration run from ``(t_ns, topic, payload)`` events.

    Rig receivers are fused over each settled interval (``/robot/moving`` false) with a
    scan; the board spheres of the scan are fitted and identified against the board
    certificate (>= 3 in view), else the one nearest the optical axis is taken as the probed
    sphere (the view aims at it).  The tracker's monument measurements align tracker and
    iGPS (weighted registration); its SMR probe points give the probed sphere's centre
    (iGPS eq. 4: radius ``R_sphere + smr_radius``).
    """
    from lsmetro_ros.core.registration import weighted_rigid
    from lsmetro_ros.core.sphere_fit import fit_probed_sphere

    events = sorted(events, key=lambda e: e[0])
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
        if topic == '/igps/receivers':
            n = interval(t)
            for k in range(len(p['receiver_id'])):
                rid, sid = int(p['receiver_id'][k]), int(p['sensor_id'][k])
                item = (np.array([p['x'][k], p['y'][k], p['z'][k]], float), _rows_cov(p, k))
                if sid == 0:
                    mon_igps.setdefault(rid, []).append(item)
                elif n is not None and rid in rec_nom:
                    rec.setdefault(n, {}).setdefault(rid, []).append(item)
                    epochs.setdefault(n, {}).setdefault(int(t), {})[rid] = item
        elif topic == '/tracker/measurements':
            for k in range(len(p['kind'])):
                item = (np.array([p['x'][k], p['y'][k], p['z'][k]], float), _rows_cov(p, k))
                tid, kind = int(p['target_id'][k]), int(p['kind'][k])
                if kind == 4:
                    mon_trk.setdefault(tid, []).append(item)
                elif kind == KIND_SPHERE:
                    probe.setdefault(tid, []).append(item)
        elif topic == '/scanner/points':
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
        raise DegenerateError(f'igps-tracker (M-A): rotation undetermined: the sphere centres '
                              f'span {sv[0] / np.sqrt(len(cC)) * 1e3:.3g} mm in the scanner '
                              f'frame (rotation sigma {np.degrees(s_rot):.3g} deg > '
                              f'{np.degrees(max_sigma_rotation):.3g} deg); measure the sphere '
                              f'at different places in the field of view')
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
    he = solve_axyb(np.array(A), np.array(B))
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


def igps_crlb(data: IgpsData, truth: dict) -> np.ndarray:
    """6x6 CRLB of ``T_ics_scanner`` for this run (the iGPS ``lsmetro`` model at the truth)."""
    tv = igps_truth_values(data, truth)
    adj = _igps_adjustment(data, tv['poses']['X'], tv['poses']['board'], init=tv['poses'])
    H = adj.information(tv['poses'], tv['points'])
    i, n = adj._index()[0]['X']
    return np.linalg.inv(H)[i:i + n, i:i + n]


def calibrate_igps(data: IgpsData, method: str, *, truth: dict | None = None) -> CalibrationResult:
    """One method on an iGPS run (``igps-tracker``, ``igps-no-tracker``, ``lsmetro``)."""
    if not isinstance(data, IgpsData):
        raise InputError('data', 'an MnctData or IgpsData calibration run', type(data).__name__)
    fn = {'igps-tracker': _igps_ma, 'igps-no-tracker': _igps_mb, 'lsmetro': _igps_lsmetro}
    if method not in fn:
        raise InputError('method', "'igps-tracker', 'igps-no-tracker' or 'lsmetro' for an "
                         "iGPS run", method)
    res = fn[method](data)
    pe = igps_paper_error(data, res.T_ics_scanner)
    rep: dict[str, Any] = {
        'method': method,
        'calibration_error_mm': {'mean': pe['mean'] * 1e3, 'max': pe['max'] * 1e3,
                                 'per_dwell': [x * 1e3 for x in pe['per_dwell']]},
        'n_positions': len(data.dwells),
        **_covariance_summary(res.cov),
        'sensor_frame': f'{data.frame_points}-point',
    }
    if truth is not None:
        X_true = np.asarray(truth['calibration']['T_ics_scanner'], float)
        rep.update(truth_errors(res.T_ics_scanner, X_true, igps_crlb(data, truth)))
        rep['true_calibration_error_mm'] = igps_paper_error(data, X_true)['mean'] * 1e3
    res.report = rep
    return res
