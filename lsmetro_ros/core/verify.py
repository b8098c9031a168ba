"""Acceptance-test computations: sphere spacing, transfer, lengths, iGPS experiments.

Pure numpy/scipy.  Units SI in, SI out (metres); the report layer prints mm.

* **Sphere spacing error (SSE)**, VDI/VDE 2634 Part 3 as RLSHS §5.4 / Table 7 applies it:
  a calibrated metric tool at several placements through the volume; for every placement
  and every calibrated distance D_j, the measured distance between the reconstructed sphere
  centres minus the calibrated one.  Per distance: MPE = max |e| over the placements (the
  paper's "MPE" row), ME = mean |e| (its "ME" row), and the signed mean; the test passes
  when every |e| is within the limit (the papers use 0.2 mm).
* **Uncertainty of the centres and the distances**: :func:`propagate_chain` maps points
  through chains of poses whose parameters may be shared between points (the field's
  station pose and the calibration are common to every scan; the tracker's ICS pose is
  one per scan), and returns the *joint* covariance; :func:`fuse_joint` fuses repeated
  observations of one sphere keeping the cross-covariances; :func:`distance_sigma` gives
  the standard deviation of a distance from that joint covariance.  Shared terms make
  distance errors correlated, and first-order propagation of independent centre
  covariances would be wrong by exactly those terms.
* **Normalised errors and chi-square**: :func:`normalised_errors`, :func:`chi2_test`.
* **Chen**: :func:`length_statistics` (AB...AF, ring gauge), :func:`tracker_adm_error`
  (eq. 17) and :func:`chen_error_budget` (eq. 16).
* **iGPS**: :func:`alignment_errors` (Table 1), :func:`error_statistics` (Tables 2, 4, 6:
  max, mean and standard deviation of the absolute 3D errors), :func:`cross_distances`
  (Experiment II: the 16 distances A-A' ... D-D').
* **Transfer errors** of GCPs (RLSHS Table 6) are computed by
  :func:`lsmetro_ros.core.fieldbuild.transfer_errors`; :func:`transfer_check` only applies
  a pass criterion to its output.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lsmetro_ros.core.se3 import skew
from lsmetro_ros.errors import InputError

__all__ = [
    'ChainLink', 'propagate_chain', 'fuse_joint', 'distance_sigma', 'SpacingRow',
    'SpacingResult', 'sphere_spacing', 'normalised_errors', 'chi2_test', 'length_statistics',
    'tracker_adm_error', 'chen_error_budget', 'alignment_errors', 'error_statistics',
    'cross_distances', 'transfer_check', 'distances_covariance', 'mahalanobis_test',
]


# ------------------------------------------------------------------ propagation

@dataclass
class ChainLink:
    """One pose of a chain: ``key`` names its parameters (equal keys = the same pose).

    T : 4x4 ``T_parent_child``; cov : 6x6 REP 103 parent-frame perturbation (m, rad).
    """

    key: str
    T: np.ndarray
    cov: np.ndarray


def _check_cov(C, n, name):
    C = np.asarray(C, dtype=np.float64)
    if C.shape != (n, n) or not np.all(np.isfinite(C)):
        raise InputError(name, f'a finite ({n}, {n}) covariance', f'shape {C.shape}')
    return C


def propagate_chain(points_local, cov_local, chains: Sequence[Sequence[ChainLink]], *,
                    cross_cov: dict | None = None):
    """World points and their joint covariance through chains of (possibly shared) poses.

    Point i is ``p_world_i = T_1 @ T_2 @ ... @ T_m @ p_local_i`` with the links of
    ``chains[i]`` (outermost first).  Links with the same ``key`` are one set of 6
    parameters (their ``T`` and ``cov`` must agree); different keys are independent, and
    the local points are independent of each other and of the poses.

    Parameters
    ----------
    points_local : (N, 3) m, each in the innermost frame of its chain.
    cov_local : (N, 3, 3) m^2.
    chains : N sequences of :class:`ChainLink`.
    cross_cov : optional ``{(key_a, key_b): (6, 6)}`` cross-covariances between links (the
        ``(key_b, key_a)`` block is its transpose); links are independent otherwise.

    Returns
    -------
    points_world : (N, 3) m; cov_world : (3N, 3N) m^2 joint covariance.
    """
    p = np.asarray(points_local, dtype=np.float64).reshape(-1, 3)
    n = p.shape[0]
    C = np.asarray(cov_local, dtype=np.float64)
    if C.shape != (n, 3, 3):
        raise InputError('cov_local', f'shape ({n}, 3, 3)', C.shape)
    if len(chains) != n:
        raise InputError('chains', f'{n} chains', len(chains))
    keys: dict[str, int] = {}
    covs: list[np.ndarray] = []
    for chain in chains:
        for link in chain:
            if link.key not in keys:
                keys[link.key] = len(keys)
                covs.append(_check_cov(link.cov, 6, f'cov of {link.key!r}'))
    m = len(keys)
    J = np.zeros((3 * n, 6 * m))
    out = np.zeros((n, 3))
    cov_w = np.zeros((3 * n, 3 * n))
    for i, chain in enumerate(chains):
        # inner parts q_k = T_{k+1} ... T_m p, outer rotations A_k = R_1 ... R_{k-1}
        Ts = [np.asarray(lk.T, dtype=np.float64) for lk in chain]
        x = p[i].copy()
        q = [x] * len(Ts)       # q[k]: the point in link k's child frame, filled below
        for k in range(len(Ts) - 1, -1, -1):
            q[k] = x
            x = Ts[k][:3, :3] @ x + Ts[k][:3, 3]
        out[i] = x
        A = np.eye(3)
        for k, lk in enumerate(chain):
            Rq = Ts[k][:3, :3] @ q[k]
            j = keys[lk.key]
            J[3 * i:3 * i + 3, 6 * j:6 * j + 3] += A
            J[3 * i:3 * i + 3, 6 * j + 3:6 * j + 6] += -A @ skew(Rq)
            A = A @ Ts[k][:3, :3]
        cov_w[3 * i:3 * i + 3, 3 * i:3 * i + 3] = A @ C[i] @ A.T
    if m:
        P = np.zeros((6 * m, 6 * m))
        for j, c in enumerate(covs):
            P[6 * j:6 * j + 6, 6 * j:6 * j + 6] = c
        for (ka, kb), c in (cross_cov or {}).items():
            if ka in keys and kb in keys and ka != kb:
                i, j = keys[ka], keys[kb]
                c = np.asarray(c, dtype=np.float64).reshape(6, 6)
                P[6 * i:6 * i + 6, 6 * j:6 * j + 6] = c
                P[6 * j:6 * j + 6, 6 * i:6 * i + 6] = c.T
        cov_w += J @ P @ J.T
    return out, 0.5 * (cov_w + cov_w.T)


def fuse_joint(points, cov_joint, groups):
    """Covariance-weighted fusion of repeated observations, keeping cross-covariances.

    Each group's observations are fused with the weights of :func:`fuse_points` (their own
    3x3 blocks; correlations with other observations are not used for the weights), and the
    fused points' joint covariance is propagated exactly: ``W cov_joint W^T``.

    points : (N, 3); cov_joint : (3N, 3N); groups : (N,) labels.  Returns ``(labels (G,),
    fused (G, 3), cov (3G, 3G))`` with labels in sorted order.
    """
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = x.shape[0]
    S = _check_cov(cov_joint, 3 * n, 'cov_joint')
    g = np.asarray(groups)
    if g.shape != (n,):
        raise InputError('groups', f'({n},) labels', g.shape)
    labels = sorted(set(g.tolist()))
    W = np.zeros((3 * len(labels), 3 * n))
    for a, lab in enumerate(labels):
        idx = np.flatnonzero(g == lab)
        infos = [np.linalg.inv(S[3 * i:3 * i + 3, 3 * i:3 * i + 3]) for i in idx]
        Cf = np.linalg.inv(np.sum(infos, axis=0))
        for i, info in zip(idx, infos, strict=True):
            W[3 * a:3 * a + 3, 3 * i:3 * i + 3] = Cf @ info
    fused = (W @ x.reshape(-1)).reshape(-1, 3)
    cov = W @ S @ W.T
    return np.asarray(labels), fused, 0.5 * (cov + cov.T)


def distances_covariance(centres, cov_joint, pairs) -> tuple[np.ndarray, np.ndarray]:
    """Distances between centre pairs and their joint covariance, first order.

    centres : (G, 3) m; cov_joint : (3G, 3G) m^2; pairs : (P, 2) indices into centres.
    Returns ``(d (P,) m, cov_d (P, P) m^2)``.
    """
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    S = _check_cov(cov_joint, 3 * len(c), 'cov_joint')
    pr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    J = np.zeros((len(pr), 3 * len(c)))
    d = np.zeros(len(pr))
    for k, (i, j) in enumerate(pr):
        v = c[i] - c[j]
        d[k] = np.linalg.norm(v)
        u = v / d[k]
        J[k, 3 * i:3 * i + 3] = u
        J[k, 3 * j:3 * j + 3] = -u
    C = J @ S @ J.T
    return d, 0.5 * (C + C.T)


def mahalanobis_test(errors, cov, *, alpha: float = 0.01) -> dict[str, Any]:
    """``e^T C^-1 e`` against chi2(len(e)): the joint test of correlated errors (same
    return form as :func:`chi2_test`; ``rms_z`` is that of the whitened errors)."""
    e = np.asarray(errors, dtype=np.float64).ravel()
    C = _check_cov(cov, e.size, 'cov')
    L = np.linalg.cholesky(C)
    return chi2_test(np.linalg.solve(L, e), alpha=alpha)


def distance_sigma(c_a, c_b, cov_ab) -> tuple[float, float]:
    """Distance ``|c_a - c_b|`` (m) and its standard deviation from the joint 6x6 covariance
    of (c_a, c_b) (m^2), first order."""
    c_a = np.asarray(c_a, dtype=np.float64).reshape(3)
    c_b = np.asarray(c_b, dtype=np.float64).reshape(3)
    C = _check_cov(cov_ab, 6, 'cov_ab')
    d = c_a - c_b
    L = float(np.linalg.norm(d))
    if L == 0:
        raise InputError('c_a, c_b', 'distinct points', 'coincident points')
    u = d / L
    J = np.concatenate([u, -u])
    return L, float(np.sqrt(max(J @ C @ J, 0.0)))


# ------------------------------------------------------------------ sphere spacing

@dataclass
class SpacingRow:
    """One measured distance: ``placement``, distance ``name`` (e.g. 'D1'), sphere ids."""

    placement: str
    name: str
    a: Any
    b: Any
    calibrated_m: float
    measured_m: float
    sigma_m: float | None = None
    true_m: float | None = None

    @property
    def error_m(self) -> float:
        """Measured minus calibrated (the SSE of VDI/VDE 2634-3), m."""
        return self.measured_m - self.calibrated_m


@dataclass
class SpacingResult:
    """All rows, per-distance statistics (m) and the verdict against ``mpe_limit_m``."""

    rows: list[SpacingRow]
    mpe_limit_m: float
    per_distance: dict[str, dict[str, float]] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """Every distance error within the MPE limit."""
        return all(abs(r.error_m) <= self.mpe_limit_m for r in self.rows)

    @property
    def mpe_m(self) -> float:
        """The largest absolute distance error (m)."""
        return max(abs(r.error_m) for r in self.rows)

    @property
    def me_m(self) -> float:
        """The mean absolute distance error (m)."""
        return float(np.mean([abs(r.error_m) for r in self.rows]))


def sphere_spacing(centres: dict, pairs: Sequence[tuple], *, mpe_limit_m: float,
                   cov_joint: dict | None = None, truth: dict | None = None,
                   ) -> SpacingResult:
    """Sphere spacing errors of one or more placements of a metric tool.

    Parameters
    ----------
    centres : ``{(placement, sphere_id): (3,) centre, m}`` in one frame (world).
    pairs : ``(name, sphere_a, sphere_b, calibrated_m)`` of the certificate, e.g.
        ``('D1', 1, 2, 0.851476)``; evaluated in every placement where both are present.
    mpe_limit_m : the pass criterion on every |error|, m.
    cov_joint : optional ``{(key_a, key_b): (6, 6) joint covariance}`` giving each
        distance's predicted sigma (see :func:`distance_sigma`).
    truth : optional ``{(placement, sphere_id): true centre}`` for the true distance (the
        simulated CMM error of the tool is then ``true - calibrated``).

    Returns a :class:`SpacingResult`; per distance: ``mpe`` (max |e|), ``me`` (mean |e|),
    ``mean`` (signed), ``std``, ``n`` and ``pass``.
    """
    if not mpe_limit_m > 0:
        raise InputError('mpe_limit_m', 'a positive limit (m)', mpe_limit_m)
    placements = sorted({k[0] for k in centres}, key=str)
    rows: list[SpacingRow] = []
    for pl in placements:
        for name, a, b, cal in pairs:
            ka, kb = (pl, a), (pl, b)
            if ka not in centres or kb not in centres:
                continue
            ca = np.asarray(centres[ka], dtype=np.float64)
            cb = np.asarray(centres[kb], dtype=np.float64)
            meas = float(np.linalg.norm(ca - cb))
            sig = None
            if cov_joint is not None and (ka, kb) in cov_joint:
                _, sig = distance_sigma(ca, cb, cov_joint[(ka, kb)])
            tru = None
            if truth is not None and ka in truth and kb in truth:
                tru = float(np.linalg.norm(np.asarray(truth[ka]) - np.asarray(truth[kb])))
            rows.append(SpacingRow(pl, name, a, b, float(cal), meas, sig, tru))
    if not rows:
        raise InputError('centres', 'both spheres of at least one calibrated pair',
                         f'{len(centres)} centres, none paired')
    res = SpacingResult(rows, float(mpe_limit_m))
    for name in dict.fromkeys(r.name for r in rows):
        e = np.array([r.error_m for r in rows if r.name == name])
        res.per_distance[name] = {
            'mpe': float(np.abs(e).max()), 'me': float(np.abs(e).mean()),
            'mean': float(e.mean()), 'std': float(e.std(ddof=1)) if e.size > 1 else 0.0,
            'n': int(e.size), 'pass': bool(np.all(np.abs(e) <= mpe_limit_m))}
    return res


# ------------------------------------------------------------------ statistics

def normalised_errors(errors, sigmas) -> np.ndarray:
    """``errors / sigmas`` (any shape, same units); a non-positive sigma is refused."""
    e = np.asarray(errors, dtype=np.float64)
    s = np.asarray(sigmas, dtype=np.float64)
    if e.shape != s.shape:
        raise InputError('sigmas', f'shape {e.shape} like errors', s.shape)
    if not np.all(s > 0):
        raise InputError('sigmas', 'positive standard deviations', 'a value <= 0')
    return e / s


def chi2_test(z, *, alpha: float = 0.01, dof: int | None = None) -> dict[str, Any]:
    """Two-sided chi-square test that the normalised errors ``z`` are N(0, 1).

    ``sum z^2`` against chi2(dof) (dof = number of values unless given); returns
    ``{'statistic', 'dof', 'lower', 'upper', 'p_value', 'rms_z', 'passed'}``.
    ``passed`` is False when the statistic lies outside the central 1 - alpha interval:
    too large means the predicted uncertainty is optimistic, too small pessimistic.
    """
    from scipy.stats import chi2

    z = np.asarray(z, dtype=np.float64).ravel()
    if z.size == 0 or not np.all(np.isfinite(z)):
        raise InputError('z', 'a non-empty finite array', f'{z.size} values')
    if not 0 < alpha < 1:
        raise InputError('alpha', 'a level in (0, 1)', alpha)
    k = int(z.size if dof is None else dof)
    stat = float(np.sum(z ** 2))
    lo, hi = chi2.ppf(alpha / 2, k), chi2.ppf(1 - alpha / 2, k)
    cdf = chi2.cdf(stat, k)
    return {'statistic': stat, 'dof': k, 'lower': float(lo), 'upper': float(hi),
            'p_value': float(2 * min(cdf, 1 - cdf)), 'rms_z': float(np.sqrt(stat / z.size)),
            'passed': bool(lo <= stat <= hi)}


def length_statistics(measured, reference) -> dict[str, float]:
    """Repeated measurements of one length (m) against its reference (m).

    Returns m: ``mean_error`` (signed), ``mean_abs_error``, ``max_abs_error``, ``std``,
    ``rms_error`` and ``n``.
    """
    x = np.asarray(measured, dtype=np.float64).ravel()
    if x.size == 0:
        raise InputError('measured', 'at least one measurement', 'none')
    e = x - float(reference)
    return {'mean_error': float(e.mean()), 'mean_abs_error': float(np.abs(e).mean()),
            'max_abs_error': float(np.abs(e).max()),
            'std': float(e.std(ddof=1)) if e.size > 1 else 0.0,
            'rms_error': float(np.sqrt(np.mean(e ** 2))), 'n': int(e.size)}


def tracker_adm_error(length_m: float, *, a_m: float = 10e-6, b_m_per_m: float = 1.1e-6
                      ) -> float:
    """Chen eq. 17: the tracker's ADM error ``a + b L`` (m) over the length ``L`` (m); the
    defaults are the Faro Xi's 10 um + 1.1 um/m."""
    return float(a_m + b_m_per_m * float(length_m))


def chen_error_budget(*, delta_w: float, delta_s: float, delta_p: float = 0.0,
                      delta_T: float = 0.0, delta_R: float = 0.0) -> dict[str, float]:
    """Chen eq. 16: ``sqrt(dw^2 + ds^2 + dp^2 + dT^2 + dR^2)`` (all m) with the terms."""
    terms = {'delta_w': delta_w, 'delta_s': delta_s, 'delta_p': delta_p,
             'delta_T': delta_T, 'delta_R': delta_R}
    for k, v in terms.items():
        if not (np.isfinite(v) and v >= 0):
            raise InputError(k, 'a non-negative error (m)', v)
    total = float(np.sqrt(sum(v * v for v in terms.values())))
    return {**{k: float(v) for k, v in terms.items()}, 'total': total}


def alignment_errors(points_ref, points_test) -> dict[str, np.ndarray]:
    """iGPS Table 1: per point ``x y z`` (test - reference) and the 3D error (m).

    points_ref, points_test : (N, 3) m in one frame.
    """
    a = np.asarray(points_ref, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(points_test, dtype=np.float64).reshape(-1, 3)
    if a.shape != b.shape:
        raise InputError('points_test', f'shape {a.shape} like points_ref', b.shape)
    d = b - a
    return {'x': d[:, 0], 'y': d[:, 1], 'z': d[:, 2], 'e3d': np.linalg.norm(d, axis=1)}


def error_statistics(errors) -> dict[str, float]:
    """iGPS Tables 2, 4, 6: ``max``, ``avg`` and ``std`` of the absolute errors (m)."""
    e = np.abs(np.asarray(errors, dtype=np.float64).ravel())
    if e.size == 0:
        raise InputError('errors', 'at least one error', 'none')
    return {'max': float(e.max()), 'avg': float(e.mean()),
            'std': float(e.std(ddof=1)) if e.size > 1 else 0.0, 'n': int(e.size)}


def cross_distances(centres_1, centres_2, *, labels: Sequence[str] = 'ABCD'
                    ) -> list[tuple[str, float]]:
    """iGPS Experiment II: every distance between a centre of position I and one of
    position II, labelled ``A-A'``, ``A-B'``, ... (m).  centres_* : (K, 3) m."""
    a = np.asarray(centres_1, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(centres_2, dtype=np.float64).reshape(-1, 3)
    if len(labels) < max(len(a), len(b)):
        raise InputError('labels', f'at least {max(len(a), len(b))} labels', len(labels))
    return [(f"{labels[i]}-{labels[j]}'", float(np.linalg.norm(a[i] - b[j])))
            for i in range(len(a)) for j in range(len(b))]


def transfer_check(transfer: dict, *, mpe_limit_m: float) -> dict[str, Any]:
    """Apply a pass criterion to a transfer-error dict of
    :func:`lsmetro_ros.core.fieldbuild.transfer_errors` (values in mm)."""
    if transfer.get('max') is None:
        raise InputError('transfer', 'transfer errors of at least one GCP', 'none')
    lim_mm = float(mpe_limit_m) * 1e3
    return {'mpe_mm': float(transfer['max']), 'me_mm': float(transfer['mean']),
            'limit_mm': lim_mm, 'passed': bool(transfer['max'] <= lim_mm),
            'per_station': transfer.get('per_station', {})}
