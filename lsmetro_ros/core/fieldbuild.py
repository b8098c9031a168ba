"""The field builder pipeline: laser-tracker station measurements -> measurement field.

RLSHS §4 step by step, then the project's own bundle (issue 4):

1. gross-error rejection with the MDCC bars (RLSHS eq. 36-37): per station and bar, the
   measured distance of every pair of nests against its calibrated length, with the allowable
   tolerance ``k sigma_dL`` (propagated from the two points' covariances and the calibration);
   the point with most out-of-tolerance distances is rejected, one at a time, until every
   remaining distance is within tolerance (then every remaining point qualifies as the paper
   asks).  Every rejected point is reported with the distances that condemned it;
2. initial orientation of the stations by Umeyama (Procrustes) on common points, station by
   station against the points oriented so far (rigid: a tracker's scale is its ranging; the
   7-parameter fit's scale of each station against the fused GCPs is reported as a
   diagnostic, ``station_scale_ppm``, since a scale far from 0 ppm points to a wrong
   refraction or temperature setting);
3. covariance-weighted fusion of each GCP (Chen eq. 12-14), stations refitted to the fused
   GCPs (weighted common-point transformation);
4. adjustment by one of the methods:

   * ``lsmetro`` - :func:`lsmetro_ros.core.network.adjust_bundle` (all observations, bars as
     weighted observations or constraints, data snooping, Huber option);
   * ``rlshs`` - the paper as written: range-only error equations (eq. 38-40) for station
     centres and GCPs, every bar length as a constraint (eq. 41-44, an independent set of
     3n - 6 per bar), rank defect removed by inner constraints over the GCPs; the station
     orientations then by the common-point transformation onto the adjusted GCPs;
   * ``single-constraint`` - the same with one length constraint per bar (its longest);
   * ``best-fit`` - every station fitted to station 1 by unweighted Procrustes on common
     points (SpatialAnalyzer best-fit, RLSHS Table 6); a GCP's world coordinates are
     station 1's measurement (the mean of the mapped measurements where station 1 missed it);

5. datum ``station1`` (world = station 1's frame) or ``free`` (inner constraints, minimum
   trace over the GCPs, relative to the fused initial coordinates);
6. quality: transfer errors, and against truth (when given) the GCP errors and the CRLB.

Units SI inside; the report prints mm.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lsmetro_ros.core import network as nw
from lsmetro_ros.core.fusion import fuse_points
from lsmetro_ros.core.registration import rigid_transform, umeyama
from lsmetro_ros.core.se3 import boxminus, invert, skew, transform_points
from lsmetro_ros.errors import ConvergenceError, DegenerateError, FileFormatError, InputError

METHODS = ('lsmetro', 'rlshs', 'single-constraint', 'best-fit')
DATUMS = ('station1', 'free')
KIND_GCP = 0

ROW_FIELDS = ('x', 'y', 'z', 'range', 'az', 'el', 'cov_xx', 'cov_xy', 'cov_xz', 'cov_yy',
              'cov_yz', 'cov_zz', 'sigma_range', 'sigma_az', 'sigma_el', 'target_id',
              'station', 'kind')


# ---------------------------------------------------------------- inputs

@dataclass
class BarCalibration:
    """One calibrated bar (MDCC): nest ids and their calibrated distances.

    ``pairs`` lists ``(id_a, id_b, length_m, sigma_m)``; ``length_m`` None marks a distance
    the certificate does not give (refused by :func:`bars_for`).
    """

    name: str
    ids: list[int]
    pairs: list[tuple[int, int, float | None, float]]

    @staticmethod
    def from_nests(name: str, nests: dict[int, Any], sigma_m: float) -> BarCalibration:
        """Every pairwise distance of certificate nest coordinates (bar frame, m)."""
        ids = sorted(int(i) for i in nests)
        xyz = {int(i): np.asarray(v, dtype=np.float64).reshape(3) for i, v in nests.items()}
        pairs = [(a, b, float(np.linalg.norm(xyz[a] - xyz[b])), float(sigma_m))
                 for n, a in enumerate(ids) for b in ids[n + 1:]]
        return BarCalibration(name, ids, pairs)


def calibrations_from_dict(data: dict, *, source: str = 'bars') -> list[BarCalibration]:
    """Bar calibrations from a parsed bars / certificates file.

    Two forms are read (``source`` names the file in errors):

    * ``format: lsmetro-bars`` (docs/field.md)::

          bars:
            - name: mdcc_1
              sigma_m: 1.0e-6              # k = 1 uncertainty of every distance
              nests: {1001: [x, y, z], ...}    # CMM coordinates in the bar frame (m), or
              distances: [{a: 1001, b: 1002, length_m: 0.15, sigma_m: 1.0e-6}, ...]

    * the certificates of a simulated cell (``Cell.certificates()``, published calibration
      data, not truth): ``artifacts: {name: {kind, certified, distance_sigma_m, points,
      distances: [{a, b, distance_m}]}}``; artifacts of kind 0 (GCP) are bars.  An MDCC
      that is not certified gives pairs without a length (refused by :func:`bars_for`).
    """
    if not isinstance(data, dict):
        raise FileFormatError(source, 'expected a mapping at the top level')
    out: list[BarCalibration] = []
    if data.get('format') == 'lsmetro-bars' or 'bars' in data:
        items = data.get('bars')
        if not isinstance(items, list):
            raise FileFormatError(source, 'expected a list of bars', 'bars')
        for n, b in enumerate(items):
            key = f'bars[{n}]'
            if not isinstance(b, dict):
                raise FileFormatError(source, 'expected a mapping', key)
            name = str(b.get('name', f'bar_{n + 1}'))
            sigma = b.get('sigma_m')
            try:
                if 'nests' in b:
                    if sigma is None:
                        raise FileFormatError(source, 'missing (k = 1 uncertainty, m)',
                                              f'{key}.sigma_m')
                    out.append(BarCalibration.from_nests(
                        name, {int(i): v for i, v in b['nests'].items()}, float(sigma)))
                elif 'distances' in b:
                    pairs, ids = [], set()
                    for d in b['distances']:
                        a_, b_ = int(d['a']), int(d['b'])
                        L = d.get('length_m')
                        sg = d.get('sigma_m', sigma)
                        pairs.append((a_, b_, None if L is None else float(L),
                                      0.0 if sg is None else float(sg)))
                        ids |= {a_, b_}
                    out.append(BarCalibration(name, sorted(ids), pairs))
                else:
                    raise FileFormatError(source, 'expected nests or distances', key)
            except (KeyError, TypeError, ValueError, AttributeError):
                raise FileFormatError(source, 'malformed bar (nests {id: [x, y, z]} or '
                                      'distances [{a, b, length_m, sigma_m}])', key) from None
        return out
    arts = data.get('artifacts')
    if not isinstance(arts, dict):
        raise FileFormatError(source, "expected 'bars' (lsmetro-bars) or 'artifacts' "
                              '(certificates)')
    for name, a in arts.items():
        if not isinstance(a, dict) or int(a.get('kind', -1)) != KIND_GCP:
            continue
        ids = sorted(int(i) for i in (a.get('points') or {}))
        sigma = float(a.get('distance_sigma_m') or 0.0)
        if not a.get('certified', True) or not a.get('distances'):
            if a.get('type') == 'mdcc':
                out.append(BarCalibration(str(name), ids, [(ids[0], ids[1], None, sigma)]
                                          if len(ids) >= 2 else []))
            continue
        pairs = [(int(d['a']), int(d['b']), float(d['distance_m']), sigma)
                 for d in a['distances']]
        out.append(BarCalibration(str(name), ids, pairs))
    return out


def truth_from_dict(truth: dict, station_names, gcp_ids, *, source: str = 'truth.yaml'):
    """``(T_world_tracker (S, 4, 4), X_world (N, 3))`` from a simulation's truth dict.

    Reads ``frames: {T_world_<station>: 4x4}`` and ``targets: [{id, xyz}, ...]`` (the form of
    ``Cell.truth()``).  Only the tests and the evaluation in the report use it.
    """
    try:
        T = np.array([np.asarray(truth['frames'][f'T_world_{s}'], dtype=np.float64)
                      for s in station_names])
        by_id = {int(t['id']): np.asarray(t['xyz'], dtype=np.float64)
                 for t in truth['targets']}
        X = np.array([by_id[int(i)] for i in gcp_ids])
    except (KeyError, TypeError, ValueError) as e:
        raise FileFormatError(source, f'no true pose or position for {e}') from None
    return T, X


@dataclass
class Measurements:
    """Tracker measurements of GCPs, one row per (station, GCP) after averaging repeats.

    station_names : S names ``tracker_<k>`` in ascending k (the first is the datum station);
    gcp_ids : N target ids ascending;
    obs : spherical observations (indices into the two lists);
    points_tracker : (M, 3) Cartesian measurement in the station frame (m);
    cov_tracker : (M, 3, 3) its covariance (m^2); repeats : (M,) measurements averaged.
    """

    station_names: list[str]
    gcp_ids: list[int]
    obs: nw.TrackerObservations
    points_tracker: np.ndarray
    cov_tracker: np.ndarray
    repeats: np.ndarray

    @property
    def S(self) -> int:
        """Number of stations."""
        return len(self.station_names)

    @property
    def N(self) -> int:
        """Number of GCPs."""
        return len(self.gcp_ids)


def rows_from_payloads(payloads) -> dict[str, np.ndarray]:
    """Concatenate ``/tracker/measurements`` payloads into one dict of (M,) arrays.

    Each payload is ``{'frame_id', 'points': structured array}`` (io/messages.py form), a
    structured array, or a dict of arrays named as the PointCloud2 fields.
    """
    parts: dict[str, list] = {k: [] for k in ROW_FIELDS}
    for n, p in enumerate(payloads):
        if isinstance(p, dict) and 'points' in p:
            p = p['points']
        for k in ROW_FIELDS:
            try:
                parts[k].append(np.atleast_1d(np.asarray(p[k])))
            except (KeyError, ValueError, IndexError):
                raise InputError(f'payloads[{n}]', f'tracker measurement rows with field {k!r}',
                                 'a payload without it') from None
    if not parts['x']:
        return {k: np.zeros(0) for k in ROW_FIELDS}
    return {k: np.concatenate(v) for k, v in parts.items()}


def measurements_from_rows(rows: dict[str, np.ndarray], *, kinds=(KIND_GCP,),
                           sigma_scale: float = 1.0, source: str = 'measurements'
                           ) -> Measurements:
    """GCP measurements from tracker rows; repeated (station, target) rows are averaged.

    ``sigma_scale`` multiplies every reported sigma and covariance (a what-if: 1/3 models an
    instrument file that understates the noise 3x).  ``source`` names the input in errors.
    """
    kind = np.asarray(rows.get('kind', np.zeros(0)), dtype=np.int64)
    sel = np.isin(kind, list(kinds))
    if not sel.any():
        raise FileFormatError(source, 'no GCP measurements (tracker rows of kind 0); empty or '
                              'truncated recording?', '/tracker/measurements')
    r = {k: np.asarray(rows[k])[sel] for k in ROW_FIELDS}
    st = r['station'].astype(np.int64)
    tid = r['target_id'].astype(np.int64)
    ks = sorted(set(st.tolist()))
    ids = sorted(set(tid.tolist()))
    s_idx = np.searchsorted(ks, st)
    g_idx = np.searchsorted(ids, tid)
    key = s_idx * (len(ids) + 1) + g_idx
    ukey, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    m = ukey.size
    rae = np.stack([r['range'], r['az'], r['el']], axis=1).astype(np.float64)
    first = np.zeros(m, dtype=np.int64)
    first[inv[::-1]] = np.arange(len(inv))[::-1]
    ref_az = rae[first[inv], 1]
    rae[:, 1] = ref_az + nw._wrap(rae[:, 1] - ref_az)
    sig = np.stack([r['sigma_range'], r['sigma_az'], r['sigma_el']], axis=1).astype(float)
    xyz = np.stack([r['x'], r['y'], r['z']], axis=1).astype(np.float64)
    C = np.empty((len(st), 3, 3))
    C[:, 0, 0], C[:, 1, 1], C[:, 2, 2] = r['cov_xx'], r['cov_yy'], r['cov_zz']
    C[:, 0, 1] = C[:, 1, 0] = r['cov_xy']
    C[:, 0, 2] = C[:, 2, 0] = r['cov_xz']
    C[:, 1, 2] = C[:, 2, 1] = r['cov_yz']

    def mean(a):
        out = np.zeros((m,) + a.shape[1:])
        np.add.at(out, inv, a)
        return out / counts.reshape((m,) + (1,) * (a.ndim - 1))

    n = counts.astype(np.float64)
    rae_m = mean(rae)
    sig_m = mean(sig) / np.sqrt(n)[:, None] * sigma_scale
    xyz_m = mean(xyz)
    C_m = mean(C) / n[:, None, None] * sigma_scale ** 2
    obs = nw.TrackerObservations(ukey // (len(ids) + 1), ukey % (len(ids) + 1), rae_m, sig_m)
    return Measurements([f'tracker_{k}' for k in ks], ids, obs, xyz_m, C_m, counts)


def bars_for(meas: Measurements, calibrations: list[BarCalibration]
             ) -> tuple[nw.Bars, list[np.ndarray], list[str]]:
    """Network bars (GCP indices of ``meas``) from calibrations; members per bar; names.

    Nests never measured are left out.  A bar pair without a calibrated length raises
    :class:`DegenerateError` naming the bar and the nests.
    """
    index = {g: n for n, g in enumerate(meas.gcp_ids)}
    bi, bj, bl, bs = [], [], [], []
    members, names = [], []
    for bar in calibrations:
        mem = [index[i] for i in bar.ids if i in index]
        for a, b, length, sigma in bar.pairs:
            if a not in index or b not in index:
                continue
            if length is None or not np.isfinite(length) or length <= 0:
                raise DegenerateError(f'bar {bar.name}: no calibrated length between nests '
                                      f'{a} and {b}')
            if not sigma or sigma <= 0:
                raise DegenerateError(f'bar {bar.name}: no calibration uncertainty for the '
                                      f'distance {a}-{b}')
            bi.append(index[a])
            bj.append(index[b])
            bl.append(length)
            bs.append(sigma)
        if len(mem) >= 2:
            members.append(np.asarray(sorted(mem)))
            names.append(bar.name)
    if not bi:
        return nw.Bars.empty(), members, names
    return nw.Bars(bi, bj, bl, bs), members, names


# ---------------------------------------------------------------- step 1: gross errors

def reject_gross_errors(meas: Measurements, bars: nw.Bars, *, k_sigma: float = 4.0,
                        tolerance_m: float | None = None, max_fraction: float = 0.25,
                        warnings: list | None = None):
    """RLSHS eq. 36-37 per station: returns ``keep (M,) bool`` and the rejected list.

    Tolerance of a distance: ``tolerance_m`` if given, else ``k_sigma`` times the standard
    deviation of the measured distance (both points' covariances and the calibration sigma).
    At most ``max_fraction`` of a bar's points (at least one) are rejected per station, and
    never a GCP's measurement that would leave it with fewer than 2 stations: when more
    distances are out of tolerance, the noise stated for the instrument is too small or the
    bar has moved, which no rejection of points mends; a warning entry says so (appended to
    ``warnings``) and the adjustment's chi-square test and data snooping take over.
    """
    keep = np.ones(len(meas.obs), dtype=bool)
    rejected: list[dict] = []
    if not len(bars):
        return keep, rejected
    group = nw._groups(meas.N, bars)
    left_per_gcp = np.bincount(meas.obs.gcp, minlength=meas.N)
    for k in range(meas.S):
        rows = np.flatnonzero(meas.obs.station == k)
        row_of = {int(meas.obs.gcp[r]): int(r) for r in rows}
        pair_ok = np.array([int(a) in row_of and int(b) in row_of
                            for a, b in zip(bars.i, bars.j, strict=True)], dtype=bool)
        if not pair_ok.any():
            continue
        ia = np.array([row_of[int(a)] for a in bars.i[pair_ok]])
        ib = np.array([row_of[int(b)] for b in bars.j[pair_ok]])
        d = meas.points_tracker[ia] - meas.points_tracker[ib]
        L = np.linalg.norm(d, axis=1)
        u = d / L[:, None]
        dL = L - bars.length[pair_ok]
        var = (np.einsum('bi,bij,bj->b', u, meas.cov_tracker[ia] + meas.cov_tracker[ib], u)
               + bars.sigma[pair_ok] ** 2)
        tol = (np.full_like(L, tolerance_m) if tolerance_m is not None
               else k_sigma * np.sqrt(var))
        bad = np.abs(dL) > tol
        alive = np.ones(len(L), dtype=bool)
        pg = group[bars.i[pair_ok]]
        size = {int(g): len(set(ia[pg == g]) | set(ib[pg == g])) for g in np.unique(pg)}
        done: dict[int, int] = {}
        while (bad & alive).any():
            viol = bad & alive
            cnt: dict[int, int] = {}
            exc: dict[int, float] = {}
            for n in np.flatnonzero(viol):
                for r in (ia[n], ib[n]):
                    cnt[r] = cnt.get(r, 0) + 1
                    exc[r] = exc.get(r, 0.0) + abs(dL[n]) / tol[n]
            worst = max(cnt, key=lambda r: (cnt[r], exc[r]))
            mine = np.flatnonzero(viol & ((ia == worst) | (ib == worst)))
            gi = int(meas.obs.gcp[worst])
            if left_per_gcp[gi] <= 2:
                # the GCP would be left with fewer than 2 stations: no rejection mends this
                if warnings is not None:
                    warnings.append({
                        'stage': 'bar-check', 'station': meas.station_names[k],
                        'gcp': int(meas.gcp_ids[gi]),
                        'warning': f'{len(mine)} distance(s) out of tolerance, not rejected: '
                                   'the GCP would be left with fewer than 2 stations'})
                alive &= (ia != worst) & (ib != worst)
                continue
            detail = [{'other_gcp': int(meas.gcp_ids[meas.obs.gcp[ib[n] if ia[n] == worst
                                                                    else ia[n]]]),
                       'dL_mm': float(dL[n] * 1e3), 'tolerance_mm': float(tol[n] * 1e3)}
                      for n in mine]
            rejected.append({
                'stage': 'bar-check', 'station': meas.station_names[k],
                'gcp': int(meas.gcp_ids[meas.obs.gcp[worst]]),
                'reason': (f'{len(mine)} bar distance(s) out of tolerance, worst '
                           f'|dL| = {max(abs(x["dL_mm"]) for x in detail):.3f} mm'),
                'distances': detail})
            keep[worst] = False
            left_per_gcp[gi] -= 1
            alive &= (ia != worst) & (ib != worst)
            g = int(group[meas.obs.gcp[worst]])
            done[g] = done.get(g, 0) + 1
            if done[g] >= max(1, int(max_fraction * size[g])):
                left = int((bad & alive & (pg == g)).sum())
                if left and warnings is not None:
                    ids = [int(meas.gcp_ids[i]) for i in np.flatnonzero(group == g)]
                    warnings.append({
                        'stage': 'bar-check', 'station': meas.station_names[k],
                        'bar_gcps': ids,
                        'warning': f'{left} more distance(s) of this bar out of tolerance '
                                   f'after {done[g]} rejection(s): the stated instrument '
                                   'noise is too small or the bar moved'})
                alive &= pg != g
    return keep, rejected


# ---------------------------------------------------------------- steps 2-3: start values

def _station_points(meas, keep, k):
    rows = np.flatnonzero((meas.obs.station == k) & keep)
    return rows, meas.obs.gcp[rows]


def orient_stations(meas: Measurements, keep, *, weighted: bool = True):
    """Sequential Procrustes: station 1 is the frame; each next station (most common points
    first) is fitted to the points oriented so far.  Returns ``T (S, 4, 4)``, reference
    points ``(N, 3)`` (NaN where unseen) and the order of orientation.
    """
    S, N = meas.S, meas.N
    T = np.full((S, 4, 4), np.nan)
    T[0] = np.eye(4)
    ref = np.full((N, 3), np.nan)
    acc = np.zeros((N, 3))
    cnt = np.zeros(N)
    rows, g = _station_points(meas, keep, 0)
    if rows.size < 3:
        raise DegenerateError(f'station {meas.station_names[0]} sees {rows.size} usable '
                              'GCP(s): at least 3 are needed')
    acc[g] += meas.points_tracker[rows]
    cnt[g] += 1
    ref = np.where(cnt[:, None] > 0, acc / np.maximum(cnt, 1)[:, None], np.nan)
    # station 1's own measurement is the reference where it has one
    own1 = np.full((N, 3), np.nan)
    own1[g] = meas.points_tracker[rows]
    done = {0}
    order = [0]
    while len(done) < S:
        best, best_n = None, -1
        for k in range(S):
            if k in done:
                continue
            rows, g = _station_points(meas, keep, k)
            n = int(np.isfinite(ref[g, 0]).sum())
            if n > best_n:
                best, best_n = k, n
        rows, g = _station_points(meas, keep, best)
        common = np.isfinite(ref[g, 0])
        if common.sum() < 3:
            raise DegenerateError(
                f'station {meas.station_names[best]} shares {int(common.sum())} GCP(s) with '
                'the stations oriented before it: at least 3 common points are needed')
        w = None
        if weighted:
            w = 1.0 / np.trace(meas.cov_tracker[rows[common]], axis1=1, axis2=2)
        T[best] = rigid_transform(meas.points_tracker[rows[common]], ref[g[common]], weights=w)
        mapped = transform_points(T[best], meas.points_tracker[rows])
        acc[g] += mapped
        cnt[g] += 1
        ref = np.where(np.isfinite(own1[:, :1]), own1,
                       np.where(cnt[:, None] > 0, acc / np.maximum(cnt, 1)[:, None], np.nan))
        done.add(best)
        order.append(best)
    return T, ref, order


def fuse_gcps(meas: Measurements, keep, T_world_tracker):
    """Chen eq. 12-14: fused world GCPs (N, 3) and covariances (N, 3, 3) of all stations."""
    N = meas.N
    X = np.zeros((N, 3))
    C = np.zeros((N, 3, 3))
    o = meas.obs
    R = T_world_tracker[o.station, :3, :3]
    pw = np.einsum('mij,mj->mi', R, meas.points_tracker) + T_world_tracker[o.station, :3, 3]
    Cw = R @ meas.cov_tracker @ np.transpose(R, (0, 2, 1))
    for i in range(N):
        rows = np.flatnonzero((o.gcp == i) & keep)
        if rows.size == 0:
            raise DegenerateError(f'GCP {meas.gcp_ids[i]} has no usable measurement')
        X[i], C[i] = fuse_points(pw[rows], Cw[rows])
    return X, C


def fit_station(points_tracker, cov_tracker, X_world, cov_world=None, *, weighted=True):
    """``T_world_tracker`` fitted to world GCPs, with its 6x6 covariance (REP 103, world).

    points_tracker (n, 3) m and cov_tracker (n, 3, 3) m^2: the station's measurements;
    X_world (n, 3): the GCPs, with optional cov_world (n, 3, 3).  ``weighted`` uses the
    scalar weights 1 / trace(C) (Umeyama takes scalar weights).  The covariance is the
    first-order sandwich ``A^-1 B A^-1`` of that estimator with the point covariances
    ``R C R^T + C_world`` (the correlation of fused GCPs with the station's own points is
    ignored).
    """
    w = (1.0 / np.trace(cov_tracker, axis1=1, axis2=2) if weighted
         else np.ones(len(points_tracker)))
    T = rigid_transform(points_tracker, X_world, weights=w)
    R = T[:3, :3]
    Ctot = R @ cov_tracker @ R.T + (0.0 if cov_world is None else cov_world)
    Rp = points_tracker @ R.T
    J = np.zeros((len(Rp), 3, 6))
    J[:, :, :3] = np.eye(3)
    for n in range(len(Rp)):
        J[n, :, 3:] = -skew(Rp[n])
    A = np.einsum('n,nai,naj->ij', w, J, J)
    B = np.einsum('n,nai,nab,nbj->ij', w * w, J, Ctot, J)
    Ai = np.linalg.inv(A)
    cov = Ai @ B @ Ai
    return T, 0.5 * (cov + cov.T)


def initial_network(meas: Measurements, keep, *, iterations: int = 2):
    """Steps 2-3: Umeyama orientation, fusion, stations refitted; ``T, X, cov_X``."""
    T, _, _ = orient_stations(meas, keep, weighted=True)
    for _ in range(iterations):
        X, CX = fuse_gcps(meas, keep, T)
        for k in range(1, meas.S):
            rows, g = _station_points(meas, keep, k)
            T[k], _ = fit_station(meas.points_tracker[rows], meas.cov_tracker[rows], X[g])
    X, CX = fuse_gcps(meas, keep, T)
    return T, X, CX


# ---------------------------------------------------------------- methods

@dataclass
class MethodResult:
    """One method's field: poses (S, 4, 4) + (S, 6, 6), GCPs (N, 3) + (N, 3, 3), extras."""

    name: str
    T_world_tracker: np.ndarray
    cov_station: np.ndarray
    X_world: np.ndarray
    cov_gcp: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)
    bundle: nw.BundleResult | None = None


def method_best_fit(meas: Measurements, keep) -> MethodResult:
    """Each station fitted to station 1 by unweighted Procrustes on common points."""
    T, _ref, _ = orient_stations(meas, keep, weighted=False)
    S, N = meas.S, meas.N
    cov_s = np.zeros((S, 6, 6))
    X = np.zeros((N, 3))
    CX = np.zeros((N, 3, 3))
    o = meas.obs
    for i in range(N):
        rows = np.flatnonzero((o.gcp == i) & keep)
        own = rows[o.station[rows] == 0]
        use = own if own.size else rows
        R = T[o.station[use], :3, :3]
        pw = np.einsum('mij,mj->mi', R, meas.points_tracker[use]) + T[o.station[use], :3, 3]
        X[i] = pw.mean(axis=0)
        CX[i] = (R @ meas.cov_tracker[use] @ np.transpose(R, (0, 2, 1))).mean(0) / use.size
    for k in range(1, S):
        rows, g = _station_points(meas, keep, k)
        T1 = T[k].copy()
        _, cov_s[k] = fit_station(meas.points_tracker[rows], meas.cov_tracker[rows], X[g],
                                  CX[g], weighted=False)
        T[k] = T1
    return MethodResult('best-fit', T, cov_s, X, CX)


def range_model(centres, X_world, station, gcp):
    """Ranges (m,) from station centres (S, 3) to GCPs (N, 3) and the Jacobian (m, 3S + 3N)
    w.r.t. ``[centres, X]`` (RLSHS eq. 38-39: ``a, b, c`` are the unit-vector components).
    """
    c = np.asarray(centres, dtype=np.float64)
    X = np.asarray(X_world, dtype=np.float64)
    S = c.shape[0]
    d = X[gcp] - c[station]
    L = np.linalg.norm(d, axis=1)
    u = d / L[:, None]
    A = np.zeros((L.size, 3 * S + 3 * X.shape[0]))
    rows = np.arange(L.size)
    for a in range(3):
        A[rows, 3 * station + a] = -u[:, a]
        A[rows, 3 * S + 3 * gcp + a] = u[:, a]
    return L, A


def _range_adjust(meas, keep, bars, T0, X0, CX0=None, *, max_iter=20):
    """Range-only adjustment with exact bar constraints (dense, RLSHS eq. 38-44).

    Unknowns: station centres c_k (3S), GCPs X_i (3N); ``(l + v)^2 = |X_i - c_k|^2``
    (eq. 38-40); ``B dx + W_x = 0`` (eq. 41-42); solution eq. 44.  ``N_AA`` is invertible
    in the paper: with ``CX0`` (the fused initial GCPs' covariances) the initial coordinates
    enter as weighted values (``P_dX``: the fusion weight matrices), which removes the rank
    defect and gives the frame of station 1; without it the defect is removed by inner
    constraints over the GCPs (``N_AA + E E^T``, "centroid-based reference constraints").
    Returns centres (S, 3), X (N, 3), Q (3S + 3N)^2, variance factor, dof, iterations.
    """
    o = meas.obs
    use = keep & o.use[:, 0]
    st, g = o.station[use], o.gcp[use]
    l, sr = o.rae[use, 0], o.sigma[use, 0]
    S, N = meas.S, meas.N
    n = 3 * S + 3 * N
    c = T0[:, :3, 3].copy()
    X = X0.copy()
    E = np.zeros((n, 6))
    for i in range(N):
        E[3 * S + 3 * i:3 * S + 3 * i + 3, :3] = np.eye(3)
        E[3 * S + 3 * i:3 * S + 3 * i + 3, 3:] = -skew(X0[i])
    P = 1.0 / sr ** 2
    if CX0 is not None:
        import scipy.linalg
        PX = scipy.linalg.block_diag(*np.linalg.inv(CX0))
    its = 0
    for its in range(1, max_iter + 1):  # noqa: B007 (the count is returned)
        L0, A = range_model(c, X, st, g)
        b = l - L0
        Naa = A.T @ (P[:, None] * A)
        Wb = A.T @ (P * b)
        if CX0 is None:
            Naa += E @ E.T
        else:
            Naa[3 * S:, 3 * S:] += PX
            Wb[3 * S:] += PX @ (X0 - X).reshape(-1)
        Ninv = np.linalg.inv(Naa)
        dx = Ninv @ Wb
        if len(bars):
            Lb, ub = nw.predict_bars(X, bars)
            B = np.zeros((len(bars), n))
            rb = np.arange(len(bars))
            for a in range(3):
                B[rb, 3 * S + 3 * bars.i + a] = ub[:, a]
                B[rb, 3 * S + 3 * bars.j + a] = -ub[:, a]
            Wx = Lb - bars.length
            NinvBt = Ninv @ B.T
            Nbb = B @ NinvBt
            dx = dx - NinvBt @ np.linalg.solve(Nbb, B @ dx + Wx)
        c += dx[:3 * S].reshape(S, 3)
        X += dx[3 * S:].reshape(N, 3)
        if np.abs(dx).max() < 1e-10:
            break
    else:
        if not np.abs(dx).max() < 1e-7:
            raise ConvergenceError(f'range adjustment (rlshs) did not converge in {max_iter} '
                                   f'iterations (last step {np.abs(dx).max():.3g} m)')
    d = X[g] - c[st]
    v = np.linalg.norm(d, axis=1) - l
    G = E.copy()
    for k in range(S):
        G[3 * k:3 * k + 3, :3] = np.eye(3)
        G[3 * k:3 * k + 3, 3:] = -skew(c[k])
    Q = Ninv
    if CX0 is None:
        Q = Ninv - G @ np.linalg.inv(G.T @ E @ E.T @ G) @ G.T
    if len(bars):
        QBt = Q @ B.T
        Q = Q - QBt @ np.linalg.solve(B @ QBt, QBt.T)
    omega = float(np.sum(P * v * v))
    if CX0 is None:
        dof = l.size + len(bars) - (n - 6)
    else:
        dof = l.size + len(bars) + 3 * N - n
        dX = (X - X0).reshape(-1)
        omega += float(dX @ PX @ dX)
    vf = omega / max(dof, 1)
    return c, X, 0.5 * (Q + Q.T), vf, dof, its


def method_rlshs(meas: Measurements, keep, bars: nw.Bars, members, T0, X0, CX0=None, *,
                 single: bool = False, datum: str = 'station1') -> MethodResult:
    """RLSHS §4 (``single``: one constraint per bar, its longest distance).

    ``CX0`` (N, 3, 3): the fused initial GCPs' covariances, weighting the initial values
    (see :func:`_range_adjust`); None for the pure range-only network with inner constraints.
    """
    if single:
        pick = []
        for m in members:
            on = np.flatnonzero(np.isin(bars.i, m) & np.isin(bars.j, m))
            if on.size:
                pick.append(on[np.argmax(bars.length[on])])
        use_bars = nw.subset_bars(bars, np.asarray(pick, dtype=np.int64))
    else:
        use_bars = nw.subset_bars(bars, nw.independent_bars(bars, X0))
    c, X, Q, vf, dof, its = _range_adjust(meas, keep, use_bars, T0, X0, CX0)
    S, N = meas.S, meas.N
    T = np.zeros((S, 4, 4))
    cov_s = np.zeros((S, 6, 6))
    CX = np.stack([Q[3 * S + 3 * i:3 * S + 3 * i + 3, 3 * S + 3 * i:3 * S + 3 * i + 3]
                   for i in range(N)])
    for k in range(S):
        rows, g = _station_points(meas, keep, k)
        T[k], cov_s[k] = fit_station(meas.points_tracker[rows], meas.cov_tracker[rows], X[g],
                                     CX[g], weighted=False)
    if datum == 'station1':
        T1w = invert(T[0])
        T = np.einsum('ij,kjl->kil', T1w, T)
        R = T1w[:3, :3]
        X = transform_points(T1w, X)
        CX = R @ CX @ R.T
        Rb = np.kron(np.eye(2), R)
        cov_s = Rb @ cov_s @ Rb.T
        cov_s[0] = 0.0
    name = 'single-constraint' if single else 'rlshs'
    return MethodResult(name, T, cov_s, X, CX,
                        {'variance_factor': vf, 'dof': int(dof), 'iterations': its,
                         'constraints': len(use_bars),
                         'station_centres_m': c.tolist()})


def bootstrap_covariance(meas: Measurements, keep, bars: nw.Bars, result: MethodResult,
                         run: Callable, *, n: int = 60, seed: int = 0):
    """Covariances of a method's estimates by a parametric bootstrap (S, 6, 6), (N, 3, 3).

    The baselines' own covariance formulas ignore correlations (the fused start values
    counted with the ranges again, station fits against GCPs fitted from the same points, the
    datum transfer of ``rlshs``): a Monte Carlo on synthetic data showed them too small by
    3-6x in variance.  Here ``n`` observation sets are drawn around the method's own
    estimates with the reported sigmas (bar lengths with their calibration sigma), ``run``
    (``(meas, bars) -> MethodResult``) repeats the method on each, and the scatter is the
    covariance (relative standard error of a variance about sqrt(2 / n)).
    """
    rng = np.random.default_rng([seed, 4242])
    o = meas.obs
    rae0, _, _ = nw.predict_observations(result.T_world_tracker, result.X_world, o)
    L0, _ = nw.predict_bars(result.X_world, bars) if len(bars) else (np.zeros(0), None)
    dX, dT = [], []
    for _ in range(n):
        rae = rae0 + rng.standard_normal(rae0.shape) * o.sigma
        p = nw.cartesian_from_spherical(rae)
        m2 = Measurements(meas.station_names, meas.gcp_ids,
                          nw.TrackerObservations(o.station, o.gcp, rae, o.sigma, o.use),
                          p, nw.cartesian_covariance(p, o.sigma), meas.repeats)
        b2 = (nw.Bars(bars.i, bars.j, L0 + rng.standard_normal(L0.shape) * bars.sigma,
                      bars.sigma) if len(bars) else bars)
        r = run(m2, b2)
        dX.append(r.X_world - result.X_world)
        dT.append([boxminus(r.T_world_tracker[k], result.T_world_tracker[k])
                   for k in range(meas.S)])
    dX = np.array(dX)
    dT = np.array(dT)
    dX -= dX.mean(axis=0)
    dT -= dT.mean(axis=0)
    cov_x = np.einsum('rni,rnj->nij', dX, dX) / (n - 1)
    cov_s = np.einsum('rki,rkj->kij', dT, dT) / (n - 1)
    return cov_s, cov_x


def method_lsmetro(meas: Measurements, keep, bars: nw.Bars, T0, X0, *, datum='station1',
                   bar_mode='observation', robust=None, snooping=True, alpha=None,
                   progress=None) -> MethodResult:
    """The full weighted bundle (:func:`lsmetro_ros.core.network.adjust_bundle`).

    ``bars``: the lengths to use; :func:`build_field` passes the independent 3n - 6 of each
    bar (:func:`lsmetro_ros.core.network.independent_bars`): a certificate's distances are
    functions of its 3n nest coordinates, so all n(n-1)/2 of them as independent
    observations would count the calibration several times over (the variance factor then
    comes out about 0.85 on ``rlshs-field`` instead of 1).
    """
    obs = meas.obs.copy()
    obs.use &= keep[:, None]
    res = nw.adjust_bundle(obs, bars, T0, X0, datum=datum, bar_mode=bar_mode, robust=robust,
                           snooping=snooping, alpha=alpha, reference_X=X0,
                           gcp_names=meas.gcp_ids, station_names=meas.station_names,
                           progress=progress)
    vf = res.variance_factor
    info = {
        'variance_factor': vf, 'dof': res.dof, 'chi2_test_passed': res.chi2_test_passed,
        'variance_factor_before_snooping': res.variance_factor_before_snooping,
        'chi2_bounds': list(res.chi2_bounds), 'iterations': res.iterations,
        'bar_mode': bar_mode, 'robust': robust,
        'residuals': residual_stats(res),
    }
    return MethodResult('lsmetro', res.T_world_tracker, res.cov_station, res.X_world,
                        res.cov_gcp, info, res)


def residual_stats(res: nw.BundleResult) -> dict[str, Any]:
    """RMS / max of residuals per observation type, redundancy and |w| figures (SI)."""
    out: dict[str, Any] = {}
    for c, name in enumerate(nw.OBS_NAMES):
        v = res.residuals[:, c]
        v = v[np.isfinite(v)]
        unit = 'm' if c == 0 else 'rad'
        out[f'{name}_rms_{unit}'] = float(np.sqrt(np.mean(v ** 2))) if v.size else None
        out[f'{name}_max_{unit}'] = float(np.abs(v).max()) if v.size else None
    r = res.redundancy[np.isfinite(res.redundancy)]
    w = np.abs(res.w[np.isfinite(res.w)])
    out.update({'n_observations': int(np.isfinite(res.residuals).sum()),
                'n_bar_lengths': int(len(res.bar_residuals)),
                'bar_rms_m': float(np.sqrt(np.mean(res.bar_residuals ** 2)))
                if len(res.bar_residuals) else None,
                'redundancy_min': float(r.min()) if r.size else None,
                'redundancy_mean': float(r.mean()) if r.size else None,
                'w_max': float(w.max()) if w.size else None})
    return out


def observation_table(meas: Measurements, res: nw.BundleResult, *, limit: int = 20000):
    """Per (station, GCP): residuals (range um, az/el arcsec), redundancy numbers and w.

    NaN (JSON null) marks a scalar observation not used (rejected or removed).
    At most ``limit`` rows (an empty list beyond: the field file's statistics remain).
    """
    if len(meas.obs) > limit:
        return []
    arcsec = 180.0 * 3600.0 / np.pi
    scale = np.array([1e6, arcsec, arcsec])
    out = []
    for m in range(len(meas.obs)):
        v = res.residuals[m] * scale
        out.append({'station': meas.station_names[meas.obs.station[m]],
                    'gcp': int(meas.gcp_ids[meas.obs.gcp[m]]),
                    'residual_range_um': _num(v[0]), 'residual_az_arcsec': _num(v[1]),
                    'residual_el_arcsec': _num(v[2]),
                    'redundancy': [_num(x) for x in res.redundancy[m]],
                    'w': [_num(x) for x in res.w[m]]})
    return out


def _num(x):
    return float(x) if np.isfinite(x) else None


# ---------------------------------------------------------------- quality

def transfer_errors(meas: Measurements, keep, result: MethodResult) -> dict[str, Any]:
    """Station transfer errors (RLSHS Table 6), as issue 4 defines them.

    For every GCP seen from station k >= 2 (the local stations): the distance between
    station k's own measurement mapped by the method's ``T_world_tracker_k`` and the
    method's world coordinates of the GCP.  MPE (max) and ME (mean), mm, and per station.
    """
    o = meas.obs
    sel = keep & (o.station > 0)
    T = result.T_world_tracker
    R = T[o.station[sel], :3, :3]
    pw = np.einsum('mij,mj->mi', R, meas.points_tracker[sel]) + T[o.station[sel], :3, 3]
    e = np.linalg.norm(pw - result.X_world[o.gcp[sel]], axis=1) * 1e3
    per = {}
    for k in range(1, meas.S):
        ek = e[o.station[sel] == k]
        if ek.size:
            per[meas.station_names[k]] = {'max': float(ek.max()), 'mean': float(ek.mean())}
    return {'max': float(e.max()) if e.size else None,
            'mean': float(e.mean()) if e.size else None, 'per_station': per}


def truth_in_datum(T_true, X_true, datum):
    """True network in the estimate's datum: station 1's frame (``station1``) or as given."""
    if datum == 'station1':
        return nw.invert_station_frame(T_true, X_true, 0)
    return np.asarray(T_true, dtype=np.float64), np.asarray(X_true, dtype=np.float64)


def gcp_errors(result: MethodResult, X_true_datum, datum) -> np.ndarray:
    """(N,) 3D GCP errors (m); in the free datum after the rigid fit onto the truth."""
    X = result.X_world
    if datum == 'free':
        X = transform_points(rigid_transform(X, X_true_datum), X)
    return np.linalg.norm(X - X_true_datum, axis=1)


# ---------------------------------------------------------------- the whole build

@dataclass
class FieldBuild:
    """Everything a build produces: the chosen method's result, all methods, the report."""

    meas: Measurements
    method: str
    datum: str
    results: dict[str, MethodResult]
    keep: np.ndarray
    rejected: list[dict]
    report: dict[str, Any]

    @property
    def result(self) -> MethodResult:
        """The result of the selected method."""
        return self.results[self.method]


def build_field(meas: Measurements, calibrations: list[BarCalibration], *,
                method: str = 'lsmetro', datum: str = 'station1',
                methods: tuple[str, ...] | None = None, truth=None,
                bar_k_sigma: float = 4.0, bar_tolerance_m: float | None = None,
                bar_mode: str = 'observation', robust: str | None = None,
                snooping: bool = True, alpha: float | None = None, range_only: bool = False,
                bootstrap: int = 60,
                progress: Callable[[str], None] | None = None) -> FieldBuild:
    """Run steps 1-6 and every method in ``methods`` (default: all four).

    ``bootstrap``: runs of the parametric bootstrap that gives the covariances when
    ``method`` is ``rlshs`` or ``single-constraint`` (:func:`bootstrap_covariance`; 0 keeps
    their first-order formulas, which are too small).
    ``truth`` is an optional ``(T_world_tracker (S, 4, 4), X_world (N, 3))`` in any common
    frame (the simulation's), ordered as ``meas.station_names`` and ``meas.gcp_ids``; it adds
    GCP errors and the CRLB to the report.
    """
    if method not in METHODS:
        raise InputError('method', f'one of {METHODS}', repr(method))
    if datum not in DATUMS:
        raise InputError('datum', f'one of {DATUMS}', repr(datum))
    methods = tuple(METHODS if methods is None else methods)
    if method not in methods:
        methods = (method,) + methods
    say = progress or (lambda s: None)
    bars, members, _bar_names = bars_for(meas, calibrations)
    _check_collinear(meas)
    say(f'{meas.S} stations, {meas.N} GCPs, {len(meas.obs)} measurements, '
        f'{len(bars)} calibrated distances on {len(members)} bars')
    warnings: list[dict] = []
    keep, rejected = reject_gross_errors(meas, bars, k_sigma=bar_k_sigma,
                                         tolerance_m=bar_tolerance_m, warnings=warnings)
    for w in warnings:
        say(f'bar check: warning, {w["station"]}: {w["warning"]}')
    for r in rejected:
        say(f'bar check: rejected GCP {r["gcp"]} from {r["station"]}: {r["reason"]}')
    T0, X0, CX0 = initial_network(meas, keep)
    say('initial orientation (Umeyama) and fusion done')
    scale_ppm = {}
    for k in range(1, meas.S):
        rows, g = _station_points(meas, keep, k)
        s_k, _, _ = umeyama(meas.points_tracker[rows], X0[g], with_scale=True)
        scale_ppm[meas.station_names[k]] = (s_k - 1.0) * 1e6
    bars_ind = nw.subset_bars(bars, nw.independent_bars(bars, X0)) if len(bars) else bars
    results: dict[str, MethodResult] = {}
    for name in methods:
        say(f'method {name} ...')
        if name == 'lsmetro':
            results[name] = method_lsmetro(meas, keep, bars_ind, T0, X0, datum=datum,
                                           bar_mode=bar_mode, robust=robust,
                                           snooping=snooping, alpha=alpha, progress=say)
        elif name == 'best-fit':
            results[name] = method_best_fit(meas, keep)
        else:
            results[name] = method_rlshs(meas, keep, bars, members, T0, X0,
                                         None if range_only else CX0,
                                         single=name == 'single-constraint', datum=datum)
    if method in ('rlshs', 'single-constraint') and bootstrap > 0:
        say(f'{method}: covariance by a parametric bootstrap ({bootstrap} runs) ...')

        def rerun(m2, b2):
            t0, x0, cx0 = initial_network(m2, keep)
            return method_rlshs(m2, keep, b2, members, t0, x0, None if range_only else cx0,
                                single=method == 'single-constraint', datum=datum)

        res = results[method]
        res.cov_station, res.cov_gcp = bootstrap_covariance(meas, keep, bars, res, rerun,
                                                            n=bootstrap)
        if datum == 'station1':
            res.cov_station[0] = 0.0
        res.info['covariance'] = f'parametric bootstrap, {bootstrap} runs'
    if 'lsmetro' in results:
        rejected = rejected + results['lsmetro'].bundle.removed
    report = _report(meas, keep, bars_ind, results, rejected, method, datum, truth, bar_mode)
    report['warnings'] = warnings
    report['station_scale_ppm'] = scale_ppm
    report['bar_distances'] = int(len(bars))
    report['bar_distances_independent'] = int(len(bars_ind))
    return FieldBuild(meas, method, datum, results, keep, rejected, report)


def _check_collinear(meas: Measurements):
    X = meas.points_tracker[meas.obs.station == 0]
    q = X - X.mean(axis=0)
    sv = np.linalg.svd(q, compute_uv=False) if len(q) >= 2 else np.zeros(3)
    if len(q) < 3 or sv[1] < 1e-6 * max(sv[0], 1e-12) or sv[1] < 1e-4:
        raise DegenerateError(f'the GCPs seen from {meas.station_names[0]} are collinear '
                              '(station rotations about their line are undetermined)')


def _report(meas, keep, bars, results, rejected, method, datum, truth, bar_mode):
    rep: dict[str, Any] = {'method': method, 'datum': datum, 'stations': meas.S,
                           'gcps': meas.N, 'measurements': int(len(meas.obs)),
                           'bar_distances': int(len(bars)), 'methods': {},
                           'rejected': rejected}
    crlb = None
    if truth is not None:
        T_true, X_true = truth_in_datum(*truth, datum)
        lm = results.get('lsmetro')
        obs = lm.bundle.obs if lm is not None else _obs_kept(meas, keep)
        _cs, cx = nw.bundle_covariance(obs, bars, T_true, X_true, datum=datum,
                                      bar_mode=bar_mode, gcp_names=meas.gcp_ids)
        crlb = float(np.sqrt(np.mean(np.trace(cx, axis1=1, axis2=2))))
        rep['crlb_gcp_rms_mm'] = crlb * 1e3
    for name, res in results.items():
        te = transfer_errors(meas, keep, res)
        entry: dict[str, Any] = {'transfer_error_mm': te}
        if truth is not None:
            e = gcp_errors(res, X_true, datum)
            rms = float(np.sqrt(np.mean(e ** 2)))
            entry.update({'gcp_rms_error_mm': rms * 1e3, 'gcp_max_error_mm': float(e.max())
                          * 1e3, 'crlb_ratio': rms / crlb})
        entry.update({k: v for k, v in res.info.items() if k in (
            'variance_factor', 'dof', 'chi2_test_passed', 'iterations', 'constraints')})
        rep['methods'][name] = entry
    main = results[method]
    lm = results.get('lsmetro')
    rep['variance_factor'] = (lm.info['variance_factor'] if lm is not None
                              else main.info.get('variance_factor'))
    rep['chi2_test_passed'] = bool(lm.info['chi2_test_passed']) if lm is not None else None
    if lm is not None:
        rep['chi2_bounds'] = lm.info['chi2_bounds']
        rep['variance_factor_before_snooping'] = lm.info['variance_factor_before_snooping']
        rep['dof'] = lm.info['dof']
        rep['residuals'] = lm.info['residuals']
        rep['observations'] = observation_table(meas, lm.bundle)
    return rep


def _obs_kept(meas, keep):
    obs = meas.obs.copy()
    obs.use &= keep[:, None]
    return obs
