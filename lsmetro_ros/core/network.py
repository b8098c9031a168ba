"""Weighted bundle adjustment of a laser-tracker network (stations and GCPs).

The project's own method of the field builder (issue 4, ``lsmetro``): every station pose
``T_world_tracker_k`` (6 parameters, on-manifold, REP 103 parent-frame perturbation, see
:mod:`lsmetro_ros.core.se3`) and every GCP ``X_i`` (3 parameters, world frame, metres) are
estimated together from all spherical observations (range, azimuth, elevation) of every
station, each weighted by its instrument standard deviation, and from the calibrated bar
lengths (as weighted observations or as hard constraints).

Measurement model of one observation of GCP ``i`` from station ``k``::

    p = R_k^T (X_i - t_k)                    # the GCP in the station frame tracker_k
    range = |p|,  az = atan2(p_y, p_x),  el = atan2(p_z, hypot(p_x, p_y))

The normal equations are sparse (scipy.sparse): stations are not coupled with each other,
GCPs only through bars.  The GCP blocks (one dense block per group of GCPs joined by bars)
are eliminated and the reduced station system (6 x free stations, dense) is solved by
Cholesky, as the reduced camera system of photogrammetric bundles.  The same factorisation
gives the covariance blocks of every station and GCP and the redundancy numbers.

Datum: ``station1`` fixes the first station at its a-priori pose (identity: the world frame
is station 1's frame); ``free`` is the free network with inner constraints over the GCPs
(minimum trace of the GCP covariance), obtained from the station-1 solution by a rigid
S-transformation onto the reference coordinates (nonlinear for the values, linear for the
covariance: ``Q_E = S Q S^T``, ``S = I - G (E^T G)^-1 E^T``).

Quality: a-posteriori variance factor and its two-sided chi-square test, redundancy numbers,
standardised residuals (Baarda's w), data snooping removing the largest outlier one at a
time, and an IRLS Huber option.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.stats import chi2 as _chi2
from scipy.stats import norm as _norm

from lsmetro_ros.core.observability import describe_direction
from lsmetro_ros.core.registration import rigid_transform
from lsmetro_ros.core.se3 import as_points, boxplus, invert, skew
from lsmetro_ros.errors import ConvergenceError, DegenerateError, InputError, PoorlyDetermined

__all__ = [
    'spherical_from_cartesian', 'cartesian_from_spherical', 'spherical_jacobian',
    'cartesian_covariance', 'TrackerObservations', 'Bars', 'predict_observations',
    'predict_bars', 'BundleResult', 'adjust_bundle', 'bundle_covariance', 'OBS_NAMES',
]

OBS_NAMES = ('range', 'az', 'el')
#: Condition (correlation form) of the reduced station system above which the stations'
#: poses are refused as poorly determined (the shipped fields give 1e2-1e4).
MAX_CONDITION = 1e10


# ---------------------------------------------------------------- spherical coordinates

def spherical_from_cartesian(points_tracker) -> np.ndarray:
    """(N, 3) ``[range, az, el]`` (m, rad, rad) of (N, 3) points in the tracker frame (m).

    ``az = atan2(y, x)``, ``el = atan2(z, hypot(x, y))`` (elevation above the xy plane).
    """
    p = as_points(points_tracker, 'points_tracker')
    rho = np.hypot(p[:, 0], p[:, 1])
    return np.stack([np.linalg.norm(p, axis=1), np.arctan2(p[:, 1], p[:, 0]),
                     np.arctan2(p[:, 2], rho)], axis=1)


def cartesian_from_spherical(rae) -> np.ndarray:
    """(N, 3) points in the tracker frame (m) of (N, 3) ``[range, az, el]``."""
    rae = np.asarray(rae, dtype=np.float64).reshape(-1, 3)
    r, az, el = rae.T
    ce = np.cos(el)
    return np.stack([r * ce * np.cos(az), r * ce * np.sin(az), r * np.sin(el)], axis=1)


def spherical_jacobian(points_tracker) -> np.ndarray:
    """(N, 3, 3) ``d[range, az, el] / d[x, y, z]`` at points in the tracker frame."""
    p = np.asarray(points_tracker, dtype=np.float64).reshape(-1, 3)
    x, y, z = p.T
    rho2 = x * x + y * y
    rho = np.sqrt(rho2)
    r2 = rho2 + z * z
    r = np.sqrt(r2)
    if np.any(rho < 1e-9):
        raise DegenerateError('a target lies on the vertical axis of a tracker '
                              '(azimuth undefined)')
    J = np.zeros((p.shape[0], 3, 3))
    J[:, 0] = p / r[:, None]
    J[:, 1, 0], J[:, 1, 1] = -y / rho2, x / rho2
    J[:, 2, 0], J[:, 2, 1], J[:, 2, 2] = -x * z / (r2 * rho), -y * z / (r2 * rho), rho / r2
    return J


def cartesian_covariance(points_tracker, sigma_rae) -> np.ndarray:
    """(N, 3, 3) Cartesian covariance (m^2) of points from independent spherical sigmas.

    ``sigma_rae`` is (N, 3) or (3,): standard deviations of range (m), az and el (rad).
    """
    p = as_points(points_tracker, 'points_tracker')
    J = spherical_jacobian(p)
    Jinv = np.linalg.inv(J)
    s2 = np.broadcast_to(np.asarray(sigma_rae, dtype=np.float64) ** 2, p.shape)
    return np.einsum('nij,nj,nkj->nik', Jinv, s2, Jinv)


# ---------------------------------------------------------------- observations

@dataclass
class TrackerObservations:
    """Spherical observations of GCPs from tracker stations.

    station : (M,) station index 0..S-1; gcp : (M,) GCP index 0..N-1;
    rae : (M, 3) observed range (m), az, el (rad) in the station frame;
    sigma : (M, 3) their a-priori standard deviations (m, rad, rad);
    use : (M, 3) bool, False for a scalar observation removed (data snooping, rejection).
    """

    station: np.ndarray
    gcp: np.ndarray
    rae: np.ndarray
    sigma: np.ndarray
    use: np.ndarray | None = None

    def __post_init__(self):
        self.station = np.asarray(self.station, dtype=np.int64).reshape(-1)
        self.gcp = np.asarray(self.gcp, dtype=np.int64).reshape(-1)
        m = self.station.shape[0]
        self.rae = np.asarray(self.rae, dtype=np.float64).reshape(m, 3)
        self.sigma = np.asarray(self.sigma, dtype=np.float64).reshape(m, 3)
        if self.gcp.shape[0] != m:
            raise InputError('gcp', f'{m} indices like station', self.gcp.shape[0])
        if np.any(~np.isfinite(self.rae)) or np.any(~(self.sigma > 0)):
            raise InputError('observations', 'finite rae and positive sigmas', 'bad values')
        self.use = (np.ones((m, 3), dtype=bool) if self.use is None
                    else np.asarray(self.use, dtype=bool).reshape(m, 3).copy())

    def __len__(self) -> int:
        return self.station.shape[0]

    def copy(self) -> TrackerObservations:
        """A deep copy (the arrays copied)."""
        return TrackerObservations(self.station.copy(), self.gcp.copy(), self.rae.copy(),
                                   self.sigma.copy(), self.use.copy())


@dataclass
class Bars:
    """Calibrated distances between GCP pairs: i, j (B,) GCP indices, length, sigma (B,) m."""

    i: np.ndarray
    j: np.ndarray
    length: np.ndarray
    sigma: np.ndarray

    def __post_init__(self):
        self.i = np.asarray(self.i, dtype=np.int64).reshape(-1)
        b = self.i.shape[0]
        self.j = np.asarray(self.j, dtype=np.int64).reshape(b)
        self.length = np.asarray(self.length, dtype=np.float64).reshape(b)
        self.sigma = np.asarray(self.sigma, dtype=np.float64).reshape(b)
        if np.any(~(self.length > 0)) or np.any(~(self.sigma > 0)):
            raise InputError('bars', 'positive lengths and sigmas', 'a non-positive one')

    def __len__(self) -> int:
        return self.i.shape[0]

    @staticmethod
    def empty() -> Bars:
        """No bars."""
        z = np.zeros(0)
        return Bars(z.astype(np.int64), z.astype(np.int64), z, z)


def predict_observations(T_world_tracker, X_world, obs: TrackerObservations):
    """Predicted ``rae`` (M, 3) and Jacobians of the observation model.

    T_world_tracker : (S, 4, 4); X_world : (N, 3) m.
    Returns ``rae (M, 3)``, ``J_station (M, 3, 6)`` w.r.t. the parent-frame (world)
    perturbation ``[dt, dtheta]`` of ``T_world_tracker_k``, ``J_gcp (M, 3, 3)`` w.r.t. X_i.
    """
    T = np.asarray(T_world_tracker, dtype=np.float64)
    R = T[obs.station, :3, :3]
    d = np.asarray(X_world, dtype=np.float64)[obs.gcp] - T[obs.station, :3, 3]
    Rt = np.transpose(R, (0, 2, 1))
    p = np.einsum('mij,mj->mi', Rt, d)
    rae = spherical_from_cartesian(p)
    Jsph = spherical_jacobian(p)
    Jx = Jsph @ Rt
    S = np.zeros((len(obs), 3, 3))
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -d[:, 2], d[:, 1], -d[:, 0]
    S[:, 1, 0], S[:, 2, 0], S[:, 2, 1] = d[:, 2], -d[:, 1], d[:, 0]
    Js = np.concatenate([-Jx, Jx @ S], axis=2)
    return rae, Js, Jx


def predict_bars(X_world, bars: Bars):
    """Predicted lengths (B,) and the unit vectors u (B, 3): dL/dX_i = u, dL/dX_j = -u."""
    X = np.asarray(X_world, dtype=np.float64)
    d = X[bars.i] - X[bars.j]
    L = np.linalg.norm(d, axis=1)
    return L, d / L[:, None]


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


# ---------------------------------------------------------------- the sparse solver

class _SchurSystem:
    """Normal equations split into stations (block diagonal) and GCP groups (eliminated).

    Parameter order: free stations (6 each, in ``free`` order), then all GCPs (3 each).
    The GCP part is block diagonal with one dense block per group of GCPs joined by bars;
    the blocks are inverted in batches of equal size.  The station-GCP coupling is held as
    (station, group) blocks; ``Kt = N_sx N_xx^-1`` is a scipy.sparse matrix (6F, 3N); the
    reduced station system ``N_ss - Kt N_xs`` is dense (6F, 6F) and Cholesky-factored.
    """

    def __init__(self, Nss, Nxx_diag, bar_blocks, pair_slot, pair_gcp, pair_blk, bs, bx,
                 groups, gcp_names, free_labels=None):
        self.nf = F = Nss.shape[0] // 6
        self.ng = N = Nxx_diag.shape[0]
        _, groups = np.unique(groups, return_inverse=True)
        sizes = np.bincount(groups)
        order = np.argsort(groups, kind='stable')
        starts = np.concatenate([[0], np.cumsum(sizes)])
        local = np.empty(N, dtype=np.int64)
        local[order] = np.arange(N) - starts[groups[order]]
        self.group, self.local = groups, local
        ng = sizes.size
        gpos = np.empty(ng, dtype=np.int64)
        gclass = np.empty(ng, dtype=np.int64)
        self.classes = []
        for c, sz in enumerate(np.unique(sizes)):
            gs = np.flatnonzero(sizes == sz)
            gpos[gs] = np.arange(gs.size)
            gclass[gs] = c
            members = np.stack([order[starts[g]:starts[g] + sz] for g in gs])  # (n, sz)
            self.classes.append({'size': int(sz), 'groups': gs, 'members': members,
                                 'D': np.zeros((gs.size, 3 * sz, 3 * sz))})
        self.gpos, self.gclass = gpos, gclass
        ar3 = np.arange(3)
        cls = gclass[groups]
        for c, cl in enumerate(self.classes):
            sel = np.flatnonzero(cls == c)
            gp = gpos[groups[sel]]
            i3 = 3 * local[sel][:, None] + ar3
            cl['D'][gp[:, None, None], i3[:, :, None], i3[:, None, :]] += Nxx_diag[sel]
        for (bi_, bj_, blk) in bar_blocks:
            for c, cl in enumerate(self.classes):
                sel = np.flatnonzero(cls[bi_] == c)
                if not sel.size:
                    continue
                gp = gpos[groups[bi_[sel]]]
                ii = 3 * local[bi_[sel]][:, None] + ar3
                jj = 3 * local[bj_[sel]][:, None] + ar3
                np.add.at(cl['D'], (gp[:, None, None], ii[:, :, None], jj[:, None, :]),
                          blk[sel])
                np.add.at(cl['D'], (gp[:, None, None], jj[:, :, None], ii[:, None, :]),
                          np.transpose(blk[sel], (0, 2, 1)))
        self.Ninv_diag = np.zeros((N, 3, 3))
        for cl in self.classes:
            D = cl['D']
            try:
                np.linalg.cholesky(D)
            except np.linalg.LinAlgError:
                bad = [n for n in range(D.shape[0])
                       if np.linalg.eigvalsh(D[n]).min() <= 1e-12 * np.abs(D[n]).max()]
                names = [gcp_names[i] for i in cl['members'][bad[0] if bad else 0]]
                raise PoorlyDetermined(f'GCP(s) {names}', 'unobservable: their position is not '
                                       'determined by the observations', 'measure them from '
                                       'more stations or directions') from None
            cl['Ninv'] = inv = np.linalg.inv(D)
            sz = cl['size']
            inv4 = inv.reshape(-1, sz, 3, sz, 3)
            ll = np.arange(sz)
            self.Ninv_diag[cl['members']] = np.transpose(inv4[:, ll, :, ll, :], (1, 0, 2, 3))
        # station-group coupling blocks and Kt = Nsx Nxx^-1 (sparse)
        kr, kc, kv, nv = [], [], [], []
        self.pairs = []
        for c, cl in enumerate(self.classes):
            sel = np.flatnonzero(cls[pair_gcp] == c)
            if not sel.size:
                continue
            sz = cl['size']
            gp = gpos[groups[pair_gcp[sel]]]
            key = pair_slot[sel] * (cl['groups'].size + 1) + gp
            ukey, kinv = np.unique(key, return_inverse=True)
            Nsg = np.zeros((ukey.size, 6, 3 * sz))
            cols = 3 * local[pair_gcp[sel]][:, None] + ar3
            np.add.at(Nsg, (kinv[:, None, None], np.arange(6)[None, :, None],
                            cols[:, None, :]), pair_blk[sel])
            kslot = ukey // (cl['groups'].size + 1)
            kgp = ukey % (cl['groups'].size + 1)
            Ktg = Nsg @ cl['Ninv'][kgp]
            self.pairs.append((c, kslot, kgp, Nsg, Ktg))
            gcols = (3 * cl['members'][kgp][:, :, None] + ar3).reshape(ukey.size, 3 * sz)
            rows = 6 * kslot[:, None] + np.arange(6)
            kr.append(np.broadcast_to(rows[:, :, None], Ktg.shape).reshape(-1))
            kc.append(np.broadcast_to(gcols[:, None, :], Ktg.shape).reshape(-1))
            kv.append(Ktg.reshape(-1))
            nv.append(Nsg.reshape(-1))
        if kr:
            self.Kt = sp.csr_matrix((np.concatenate(kv), (np.concatenate(kr),
                                                         np.concatenate(kc))),
                                    shape=(6 * F, 3 * N))
        else:
            self.Kt = sp.csr_matrix((6 * F, 3 * N))
        if kr:
            Nsx = sp.csr_matrix((np.concatenate(nv), (np.concatenate(kr), np.concatenate(kc))),
                                shape=(6 * F, 3 * N))
            if 18 * F * N <= 5e7:   # the product is dense (6F x 6F): BLAS beats sparse here
                KtNxs = self.Kt.toarray() @ Nsx.toarray().T
            else:
                KtNxs = (self.Kt @ Nsx.T).toarray()
            Sred = np.array(Nss, dtype=np.float64) - KtNxs
        else:
            Sred = np.array(Nss, dtype=np.float64)
        self.Sred = 0.5 * (Sred + Sred.T)
        if F:
            try:
                self.cho = scipy.linalg.cho_factor(self.Sred)
            except np.linalg.LinAlgError:
                raise PoorlyDetermined('station poses', 'unobservable: the reduced normal '
                                       'matrix is singular (a station sees too few GCPs, or '
                                       'they are collinear)', 'measure at least 3 '
                                       'non-collinear GCPs from every station') from None
            self._check_conditioning(free_labels)
        self.bs, self.bx = bs, bx

    def _check_conditioning(self, labels, max_condition: float = MAX_CONDITION):
        """PoorlyDetermined when the reduced station system (correlation form) is nearly
        singular, naming the station and direction of its weakest eigenvector."""
        D = np.sqrt(np.maximum(np.diag(self.Sred), 1e-300))
        ev, V = np.linalg.eigh(self.Sred / np.outer(D, D))
        cond = float(ev[-1] / max(ev[0], 1e-300))
        self.condition = cond
        if cond <= max_condition:
            return
        v = (V[:, 0] / D).reshape(-1, 6)
        k = int(np.argmax(np.linalg.norm(v, axis=1)))
        tr, rot = v[k, :3], v[k, 3:]
        kind, vec = ('translation', tr) if np.linalg.norm(tr) >= np.linalg.norm(rot) \
            else ('rotation', rot)
        name = labels[k] if labels is not None else f'free station {k}'
        raise PoorlyDetermined(f'station {name}', describe_direction(vec, kind, 'world'),
                               'measure GCPs spread in all three directions from it (and '
                               'tie it to more shared GCPs)',
                               detail=f'condition of the station system {cond:.3g} > '
                                      f'{max_condition:.3g}')

    def _ninv_apply(self, bx):
        """Nxx^-1 bx for bx (3N,) or (3N, m)."""
        b = np.asarray(bx, dtype=np.float64)
        vec = b.ndim == 1
        b2 = b.reshape(self.ng, 3, -1)
        out = np.zeros_like(b2)
        for cl in self.classes:
            m = cl['members']
            g = b2[m].reshape(m.shape[0], 3 * cl['size'], -1)
            r = cl['Ninv'] @ g
            out[m] = r.reshape(m.shape[0], cl['size'], 3, -1)
        out = out.reshape(3 * self.ng, -1)
        return out[:, 0] if vec else out

    def solve(self, bs, bx):
        """Solve N [ds; dx] = [bs; bx] (bs (6F,) or (6F, m), bx (3N,) or (3N, m))."""
        tmp = self._ninv_apply(bx)
        if self.nf:
            ds = scipy.linalg.cho_solve(self.cho, bs - self.Kt @ bx)
            dx = tmp - self.Kt.T @ ds
        else:
            ds = np.zeros((0,) + np.shape(bs)[1:])
            dx = tmp
        return ds, dx

    def step(self):
        return self.solve(self.bs, self.bx)

    def covariance_blocks(self):
        """Qss (6F, 6F) dense, Qxs (3N, 6F) dense, Qxx diagonal blocks (N, 3, 3)."""
        if self.nf:
            Qss = scipy.linalg.cho_solve(self.cho, np.eye(6 * self.nf))
            KtT = self.Kt.T.toarray()                 # (3N, 6F), dense like Qxs
            Qxs = -(KtT @ Qss)
            A = Qxs.reshape(self.ng, 3, 6 * self.nf)
            B = KtT.reshape(self.ng, 3, 6 * self.nf)
            Qxx = self.Ninv_diag - np.einsum('nak,nbk->nab', A, B)
        else:
            Qss = np.zeros((0, 0))
            Qxs = np.zeros((3 * self.ng, 0))
            Qxx = self.Ninv_diag.copy()
        return Qss, Qxs, 0.5 * (Qxx + np.transpose(Qxx, (0, 2, 1)))

    def gcp_cross(self, i, j, Qss, Qxs):
        """(K, 3, 3) covariance blocks Q(X_i, X_j) for GCP index arrays i, j (same groups)."""
        i = np.asarray(i, dtype=np.int64)
        j = np.asarray(j, dtype=np.int64)
        out = np.zeros((i.size, 3, 3))
        for c, cl in enumerate(self.classes):
            sel = np.flatnonzero(self.gclass[self.group[i]] == c)
            if not sel.size:
                continue
            gp = self.gpos[self.group[i[sel]]]
            ii = 3 * self.local[i[sel]][:, None] + np.arange(3)
            jj = 3 * self.local[j[sel]][:, None] + np.arange(3)
            out[sel] = cl['Ninv'][gp[:, None, None], ii[:, :, None], jj[:, None, :]]
        if self.nf:
            cols = (3 * j[:, None] + np.arange(3)).reshape(-1)
            Kj = self.Kt[:, cols].toarray().reshape(-1, i.size, 3)  # (6F, K, 3)
            Qi = Qxs.reshape(self.ng, 3, -1)[i]                      # (K, 3, 6F)
            out -= np.einsum('nak,knb->nab', Qi, Kj)
        return out


def _build_system(T, X, obs, bars, w_obs, w_bar, free, gcp_names, bars_as_obs=True):
    """Assemble the normal equations at (T, X) with weights w_obs (M, 3), w_bar (B,)."""
    S = T.shape[0]
    N = X.shape[0]
    rae, Js, Jx = predict_observations(T, X, obs)
    v = obs.rae - rae
    v[:, 1:] = _wrap(v[:, 1:])
    W = w_obs
    Wv = W * v
    slot = -np.ones(S, dtype=np.int64)
    slot[free] = np.arange(len(free))
    sk = slot[obs.station]
    on = sk >= 0
    Nss_blocks = np.zeros((len(free), 6, 6))
    np.add.at(Nss_blocks, sk[on], np.einsum('mai,ma,maj->mij', Js[on], W[on], Js[on]))
    bs = np.zeros((len(free), 6))
    np.add.at(bs, sk[on], np.einsum('mai,ma->mi', Js[on], Wv[on]))
    Nss = scipy.linalg.block_diag(*Nss_blocks) if len(free) else np.zeros((0, 0))
    Nxx = np.zeros((N, 3, 3))
    np.add.at(Nxx, obs.gcp, np.einsum('mai,ma,maj->mij', Jx, W, Jx))
    bx = np.zeros((N, 3))
    np.add.at(bx, obs.gcp, np.einsum('mai,ma->mi', Jx, Wv))
    blk = np.einsum('mai,ma,maj->mij', Js[on], W[on], Jx[on])  # (M', 6, 3)
    bar_blocks = []
    vb = np.zeros(0)
    if len(bars) and bars_as_obs:
        L, u = predict_bars(X, bars)
        vb = bars.length - L
        uu = np.einsum('bi,bj->bij', u, u) * w_bar[:, None, None]
        np.add.at(Nxx, bars.i, uu)
        np.add.at(Nxx, bars.j, uu)
        np.add.at(bx, bars.i, u * (w_bar * vb)[:, None])
        np.add.at(bx, bars.j, -u * (w_bar * vb)[:, None])
        bar_blocks.append((bars.i, bars.j, -uu))
    groups = _groups(N, bars)
    system = _SchurSystem(Nss, Nxx, bar_blocks, sk[on], obs.gcp[on], blk, bs.reshape(-1),
                          bx.reshape(-1), groups, gcp_names,
                          free_labels=[f'tracker_{k + 1}' for k in free])
    return system, v, vb, (rae, Js, Jx)


def _groups(N, bars):
    if not len(bars):
        return np.arange(N)
    A = sp.coo_matrix((np.ones(len(bars)), (bars.i, bars.j)), shape=(N, N))
    _, labels = connected_components(A, directed=False)
    return labels


# ---------------------------------------------------------------- the adjustment

@dataclass
class BundleResult:
    """Adjusted network with its covariance and quality figures (all SI).

    T_world_tracker (S, 4, 4), cov_station (S, 6, 6) REP 103 parent-frame perturbation;
    X_world (N, 3) m, cov_gcp (N, 3, 3) m^2 (both scaled by sigma0^2 = 1, a priori; multiply
    by ``variance_factor`` for the a-posteriori covariance);
    residuals (M, 3) observed - computed (m, rad, rad; NaN where not used);
    redundancy (M, 3); w (M, 3) standardised residuals (Baarda); bar_residuals (B,) m.
    """

    T_world_tracker: np.ndarray
    cov_station: np.ndarray
    X_world: np.ndarray
    cov_gcp: np.ndarray
    residuals: np.ndarray
    redundancy: np.ndarray
    w: np.ndarray
    bar_residuals: np.ndarray
    bar_redundancy: np.ndarray
    bar_w: np.ndarray
    variance_factor: float
    dof: int
    chi2_test_passed: bool
    chi2_bounds: tuple[float, float]
    iterations: int
    datum: str
    removed: list[dict] = field(default_factory=list)
    obs: TrackerObservations | None = None
    variance_factor_before_snooping: float | None = None
    _system: object = field(default=None, repr=False)
    _constraint: object = field(default=None, repr=False)


def _weights(obs, bars, scale_obs, scale_bar):
    w = np.where(obs.use, 1.0 / obs.sigma ** 2, 0.0) * scale_obs
    wb = (1.0 / bars.sigma ** 2) * scale_bar if len(bars) else np.zeros(0)
    return w, wb


def _apply_step(T, X, ds, dx, free):
    T = T.copy()
    for n, k in enumerate(free):
        T[k] = boxplus(T[k], ds[6 * n:6 * n + 6])
    return T, X + dx.reshape(-1, 3)


def _huber(v_std, k):
    a = np.abs(v_std)
    return np.where(a <= k, 1.0, k / np.maximum(a, 1e-300))


def adjust_bundle(obs: TrackerObservations, bars: Bars, T0_world_tracker, X0_world, *,
                  datum: str = 'station1', bar_mode: str = 'observation',
                  robust: str | None = None, huber_k: float = 2.0,
                  snooping: bool = True, alpha: float | None = None,
                  max_removals: int | None = None,
                  chi2_alpha: float = 0.05, max_iter: int = 30, tol: float = 1e-12,
                  reference_X=None, gcp_names=None, station_names=None,
                  progress=None) -> BundleResult:
    """Adjust stations and GCPs from all observations; see the module docstring.

    Parameters
    ----------
    obs : spherical observations; ``obs.use`` marks the scalars in use (copied, not changed).
    bars : calibrated lengths (m) with sigmas (m).
    T0_world_tracker : (S, 4, 4) initial poses; with ``datum='station1'`` station 0 is held
        fixed at its initial pose (identity gives world = station 1's frame).
    X0_world : (N, 3) initial GCPs (m).
    datum : ``'station1'`` or ``'free'`` (inner constraints over the GCPs, relative to
        ``reference_X`` (N, 3), default ``X0_world``).
    bar_mode : ``'observation'`` (weighted by the calibration sigma) or ``'constraint'``
        (exact, Lagrange multipliers as RLSHS eq. 42-44).
    robust : None or ``'huber'`` (IRLS on standardised residuals, threshold ``huber_k``).
    snooping : Baarda data snooping: remove the scalar observation with the largest |w| while
        it exceeds the two-sided normal quantile of ``alpha`` (per test; default None: a
        family-wise 5 % over all n observations, ``alpha = 0.05 / n``, so that a clean
        network of any size rarely loses a good observation); repeat (at most
        ``max_removals``, default 10 % of the observations).
    """
    if datum not in ('station1', 'free'):
        raise InputError('datum', "'station1' or 'free'", repr(datum))
    if bar_mode not in ('observation', 'constraint'):
        raise InputError('bar_mode', "'observation' or 'constraint'", repr(bar_mode))
    if robust not in (None, 'huber'):
        raise InputError('robust', "None or 'huber'", repr(robust))
    T0 = np.asarray(T0_world_tracker, dtype=np.float64)
    X0 = as_points(X0_world, 'X0_world')
    S, N = T0.shape[0], X0.shape[0]
    if obs.station.size and (obs.station.max() >= S or obs.gcp.max() >= N):
        raise InputError('obs', f'station < {S} and gcp < {N}', 'an index out of range')
    gcp_names = list(range(N)) if gcp_names is None else list(gcp_names)
    station_names = ([f'tracker_{k + 1}' for k in range(S)] if station_names is None
                     else list(station_names))
    _check_geometry(obs, S, N, gcp_names, station_names)
    obs = obs.copy()
    if bar_mode == 'constraint' and len(bars):
        bars = subset_bars(bars, independent_bars(bars, X0))
    if alpha is None:
        alpha = 0.05 / max(int(obs.use.sum()), 1)
    crit = float(_norm.ppf(1.0 - alpha / 2.0))
    max_removals = int(0.1 * obs.use.sum()) if max_removals is None else max_removals
    removed: list[dict] = []
    first_vf = None
    T, X = T0.copy(), X0.copy()
    while True:
        res = _adjust_once(obs, bars, T, X, bar_mode=bar_mode, robust=robust,
                           huber_k=huber_k, max_iter=max_iter, tol=tol,
                           gcp_names=gcp_names, chi2_alpha=chi2_alpha)
        T, X = res.T_world_tracker, res.X_world
        if first_vf is None:
            first_vf = res.variance_factor
        if not snooping or len(removed) >= max_removals:
            break
        w = np.where(obs.use, np.abs(res.w), 0.0)
        w = np.nan_to_num(w)
        m, c = np.unravel_index(int(np.argmax(w)), w.shape)
        if w[m, c] <= crit:
            break
        obs.use[m, c] = False
        removed.append({'stage': 'data-snooping', 'station': station_names[obs.station[m]],
                        'gcp': gcp_names[obs.gcp[m]], 'observation': OBS_NAMES[c],
                        'index': int(m), 'w': float(res.w[m, c]),
                        'residual': float(res.residuals[m, c]),
                        'reason': f'|w| = {abs(res.w[m, c]):.1f} > {crit:.2f} '
                                  f'(Baarda w-test, alpha {alpha:.2g})'})
        if progress:
            progress(f'data snooping: removed {OBS_NAMES[c]} of GCP {gcp_names[obs.gcp[m]]} '
                     f'from {station_names[obs.station[m]]} (w = {res.w[m, c]:.1f})')
        _check_geometry(obs, S, N, gcp_names, station_names)
    if datum == 'free':
        res = _to_free_datum(res, X0 if reference_X is None else reference_X)
    res.datum = datum
    res.removed = removed
    res.obs = obs
    res.variance_factor_before_snooping = first_vf
    return res


def _check_geometry(obs, S, N, gcp_names, station_names):
    """Clear errors for a station with < 3 GCPs, a GCP seen by no station, collinear GCPs."""
    used = obs.use.any(axis=1)
    for k in range(S):
        g = np.unique(obs.gcp[(obs.station == k) & used])
        if g.size < 3:
            raise DegenerateError(f'station {station_names[k]} sees {g.size} GCP(s) '
                                  f'({[gcp_names[i] for i in g]}): at least 3 are needed')
    seen = np.zeros(N, dtype=bool)
    seen[obs.gcp[used]] = True
    if not seen.all():
        raise DegenerateError(f'GCP(s) {[gcp_names[i] for i in np.flatnonzero(~seen)][:10]} '
                              'are seen by no station')


def _adjust_once(obs, bars, T, X, *, bar_mode, robust, huber_k, max_iter, tol, gcp_names,
                 chi2_alpha):
    free = list(range(1, T.shape[0]))
    w_obs, w_bar = _weights(obs, bars, 1.0, 1.0)
    rob = np.ones_like(w_obs)
    it = 0
    as_obs = bar_mode == 'observation'
    for it in range(1, max_iter + 1):  # noqa: B007 (the count is returned)
        system, v, vb, _ = _build_system(T, X, obs, bars, w_obs * rob, w_bar, free, gcp_names,
                                         bars_as_obs=as_obs)
        if as_obs or not len(bars):
            ds, dx = system.step()
        else:
            ds, dx = _constrained_step(system, X, bars)
        T, X = _apply_step(T, X, ds, dx, free)
        step = max(np.abs(ds).max(initial=0.0), np.abs(dx).max(initial=0.0))
        if not np.isfinite(step):
            raise ConvergenceError('network adjustment diverged (non-finite step)')
        if robust == 'huber':
            rae, _, _ = predict_observations(T, X, obs)
            v_new = obs.rae - rae
            v_new[:, 1:] = _wrap(v_new[:, 1:])
            rob_new = _huber(v_new / obs.sigma, huber_k)
            changed = np.abs(rob_new - rob).max() > 1e-3
            rob = rob_new
            if step < 1e-9 and not changed:
                break
        elif step < 1e-9 or step < tol:
            break
    else:
        if step > 1e-7:
            raise ConvergenceError(f'network adjustment did not converge in {max_iter} '
                                   f'iterations (last step {step:.3g} m or rad)')
    system, v, vb, _ = _build_system(T, X, obs, bars, w_obs * rob, w_bar, free, gcp_names,
                                     bars_as_obs=as_obs)
    return _finish(system, T, X, obs, bars, v, vb, w_obs * rob, w_bar, free, it, bar_mode,
                   chi2_alpha)


def _constraint_matrix(X, bars, N):
    """C (B, 3N) sparse and misclosure w = L(X) - L_cal (B,) of the bar constraints."""
    L, u = predict_bars(X, bars)
    b = len(bars)
    rows = np.repeat(np.arange(b), 6)
    cols = np.concatenate([3 * bars.i[:, None] + np.arange(3), 3 * bars.j[:, None]
                           + np.arange(3)], axis=1).reshape(-1)
    vals = np.concatenate([u, -u], axis=1).reshape(-1)
    C = sp.csr_matrix((vals, (rows, cols)), shape=(b, 3 * N))
    return C, L - bars.length


def _constrained_step(system, X, bars):
    """Gauss-Newton step with exact bar constraints C dx + w = 0 (RLSHS eq. 44)."""
    C, wmis = _constraint_matrix(X, bars, X.shape[0])
    ds_u, dx_u = system.step()
    Ct = C.T.toarray()
    Fs, Fx = system.solve(np.zeros((6 * system.nf, Ct.shape[1])), Ct)  # N^-1 C^T
    M = C @ Fx
    k = np.linalg.solve(M, C @ dx_u + wmis)
    return ds_u - Fs @ k, dx_u - Fx @ k


def _finish(system, T, X, obs, bars, v, vb, w_obs, w_bar, free, it, bar_mode, chi2_alpha):
    S, N = T.shape[0], X.shape[0]
    Qss, Qxs, Qxx = system.covariance_blocks()
    constrained = bar_mode == 'constraint' and len(bars)
    constraint = None
    if constrained:
        C, _ = _constraint_matrix(X, bars, N)
        Ct = C.T.toarray()
        Fs, Fx = system.solve(np.zeros((6 * system.nf, Ct.shape[1])), Ct)
        Minv = np.linalg.inv(C @ Fx)
        constraint = (Fs, Fx, Minv)
        Qss = Qss - Fs @ Minv @ Fs.T
        Qxs = Qxs - Fx @ Minv @ Fs.T
        Fx3 = Fx.reshape(N, 3, -1)
        Qxx = Qxx - np.einsum('nak,kl,nbl->nab', Fx3, Minv, Fx3)
    cov_station = np.zeros((S, 6, 6))
    for n, k in enumerate(free):
        cov_station[k] = Qss[6 * n:6 * n + 6, 6 * n:6 * n + 6]
    # redundancy numbers r = 1 - w (J Q J^T)_jj for every scalar observation
    _, Js, Jx = predict_observations(T, X, obs)
    slot = -np.ones(S, dtype=np.int64)
    slot[free] = np.arange(len(free))
    sk = slot[obs.station]
    Qxx_m = Qxx[obs.gcp]
    q = np.einsum('mai,mij,maj->ma', Jx, Qxx_m, Jx)
    on = sk >= 0
    if on.any():
        Qss_b = Qss.reshape(len(free), 6, len(free), 6)[sk[on], :, sk[on], :]
        Qxs3 = Qxs.reshape(N, 3, len(free), 6)[obs.gcp[on], :, sk[on], :]
        q[on] += np.einsum('mai,mij,maj->ma', Js[on], Qss_b, Js[on])
        q[on] += 2.0 * np.einsum('mai,mij,maj->ma', Jx[on], Qxs3, Js[on])
    wfull = 1.0 / obs.sigma ** 2
    red = np.where(obs.use, 1.0 - q * w_obs, np.nan)
    red = np.clip(red, 0.0, 1.0)
    vres = np.where(obs.use, v, np.nan)
    with np.errstate(invalid='ignore', divide='ignore'):
        wstd = vres * np.sqrt(wfull) / np.sqrt(np.maximum(red, 1e-12))
    # an uncontrolled observation (redundancy ~ 0, e.g. a GCP seen by one station only)
    # cannot be tested: its w is NaN and data snooping leaves it alone
    wstd = np.where(red > 1e-6, wstd, np.nan)
    omega = float(np.nansum(w_obs * np.where(obs.use, v, 0.0) ** 2))
    n_obs = int(obs.use.sum())
    bar_red = np.zeros(len(bars))
    bar_w = np.zeros(len(bars))
    if len(bars):
        L, u = predict_bars(X, bars)
        vb = bars.length - L
        if bar_mode == 'observation':
            Qij = system.gcp_cross(bars.i, bars.j, Qss, Qxs)
            qb = (np.einsum('bi,bij,bj->b', u, Qxx[bars.i], u)
                  + np.einsum('bi,bij,bj->b', u, Qxx[bars.j], u)
                  - 2.0 * np.einsum('bi,bij,bj->b', u, Qij, u))
            bar_red = np.clip(1.0 - qb * w_bar, 0.0, 1.0)
            bar_w = vb * np.sqrt(w_bar) / np.sqrt(np.maximum(bar_red, 1e-12))
            omega += float(np.sum(w_bar * vb ** 2))
            n_obs += len(bars)
    n_par = 6 * len(free) + 3 * N
    dof = n_obs - n_par + (len(bars) if constrained else 0)
    if dof <= 0:
        raise DegenerateError(f'no redundancy (dof {dof}): more observations are needed')
    vf = omega / dof
    lo = float(_chi2.ppf(chi2_alpha / 2.0, dof) / dof)
    hi = float(_chi2.ppf(1.0 - chi2_alpha / 2.0, dof) / dof)
    res = BundleResult(
        T_world_tracker=T, cov_station=cov_station, X_world=X, cov_gcp=Qxx,
        residuals=vres, redundancy=red, w=wstd, bar_residuals=vb, bar_redundancy=bar_red,
        bar_w=bar_w, variance_factor=vf, dof=int(dof), chi2_test_passed=bool(lo <= vf <= hi),
        chi2_bounds=(lo, hi), iterations=it, datum='station1')
    res._system, res._constraint = system, constraint
    return res


def _datum_G(T, X):
    """Rows of the rigid-motion generators: stations (S, 6, 6), GCPs (N, 3, 6)."""
    S, N = T.shape[0], X.shape[0]
    Gs = np.zeros((S, 6, 6))
    Gs[:, :3, :3] = np.eye(3)
    Gs[:, 3:, 3:] = np.eye(3)
    for k in range(S):
        Gs[k, :3, 3:] = -skew(T[k, :3, 3])
    Gx = np.zeros((N, 3, 6))
    Gx[:, :, :3] = np.eye(3)
    for i in range(N):
        Gx[i, :, 3:] = -skew(X[i])
    return Gs, Gx


def _to_free_datum(res: BundleResult, X_ref) -> BundleResult:
    """Rigid S-transformation of a station-1 solution to the inner-constraint datum.

    Covariance (at the station-1 solution): ``Q_E = S Q S^T``, ``S = I - G A^-1 E^T``,
    ``A = E^T G``, G the rigid-motion generators, E = G restricted to the GCPs (identity
    weights: minimum trace of the GCP covariance); only the diagonal blocks are formed,
    from ``P = Q E A^-T`` (six solves).  Values: the rigid transform that best fits the GCPs
    onto ``X_ref`` (unweighted) is applied to everything, and the covariances rotated.
    """
    X_ref = as_points(X_ref, 'reference_X')
    T_old, X_old = res.T_world_tracker, res.X_world
    S, N = T_old.shape[0], X_old.shape[0]
    system, cons = res._system, res._constraint
    Gs, Gx = _datum_G(T_old, X_old)
    Ex = Gx.reshape(3 * N, 6)
    nf = 6 * system.nf
    Fs, Fx = system.solve(np.zeros((nf, 6)), Ex)      # Q E (E has no station rows)
    if cons is not None:
        Cs, Cx, Minv = cons
        corr = Minv @ (Cx.T @ Ex)
        Fs, Fx = Fs - Cs @ corr, Fx - Cx @ corr
    A = Ex.T @ Gx.reshape(3 * N, 6)
    Ainv = np.linalg.inv(A)
    Ps = np.zeros((S, 6, 6))
    Ps[1:] = (Fs @ Ainv.T).reshape(S - 1, 6, 6)
    Px = (Fx @ Ainv.T).reshape(N, 3, 6)
    MP = Ainv @ (Ex.T @ Px.reshape(3 * N, 6))
    tr = lambda a: np.transpose(a, (0, 2, 1))  # noqa: E731
    cov_s = (res.cov_station - Gs @ tr(Ps) - Ps @ tr(Gs) + Gs @ MP @ tr(Gs))
    cov_x = (res.cov_gcp - Gx @ tr(Px) - Px @ tr(Gx) + Gx @ MP @ tr(Gx))
    T_new_old = rigid_transform(X_old, X_ref)
    R = T_new_old[:3, :3]
    Rb = scipy.linalg.block_diag(R, R)
    res.T_world_tracker = np.einsum('ij,kjl->kil', T_new_old, T_old)
    res.X_world = X_old @ R.T + T_new_old[:3, 3]
    cov_s = Rb @ cov_s @ Rb.T
    cov_x = R @ cov_x @ R.T
    res.cov_station = 0.5 * (cov_s + tr(cov_s))
    res.cov_gcp = 0.5 * (cov_x + tr(cov_x))
    return res


def bundle_covariance(obs: TrackerObservations, bars: Bars, T_world_tracker, X_world, *,
                      datum: str = 'station1', bar_mode: str = 'observation',
                      gcp_names=None):
    """Inverse Fisher information of the bundle model at given parameters (the CRLB).

    The same observations (``obs.use``), weights and datum as :func:`adjust_bundle`, no
    iteration.  Returns ``cov_station (S, 6, 6)`` and ``cov_gcp (N, 3, 3)``.
    """
    T = np.asarray(T_world_tracker, dtype=np.float64)
    X = as_points(X_world, 'X_world')
    S, N = T.shape[0], X.shape[0]
    gcp_names = list(range(N)) if gcp_names is None else list(gcp_names)
    free = list(range(1, S))
    w_obs, w_bar = _weights(obs, bars, 1.0, 1.0)
    system, v, vb, _ = _build_system(T, X, obs, bars, w_obs, w_bar, free, gcp_names,
                                     bars_as_obs=bar_mode == 'observation')
    res = _finish(system, T, X, obs, bars, v, vb, w_obs, w_bar, free, 0, bar_mode, 0.05)
    res.obs = obs
    if datum == 'free':
        res = _to_free_datum(res, X)
    return res.cov_station, res.cov_gcp


def independent_bars(bars: Bars, X_world, *, min_new: float = 0.5) -> np.ndarray:
    """Indices of a well-conditioned independent subset of ``bars`` at ``X_world``.

    The distances among n nests of one rigid bar have only 3n - 6 degrees of freedom; hard
    constraints must be independent (else ``C N^-1 C^T`` is singular and noisy calibrated
    values are inconsistent), and nearly dependent ones turn micrometre calibration noise
    into large displacements.  Greedy by length (longest first): a distance is kept when the
    part of its Jacobian row (norm sqrt 2) orthogonal to the rows kept so far exceeds
    ``min_new``.
    """
    if not len(bars):
        return np.zeros(0, dtype=np.int64)
    X = as_points(X_world, 'X_world')
    _, u = predict_bars(X, bars)
    groups = _groups(X.shape[0], bars)
    keep = []
    for g in np.unique(groups[bars.i]):
        idx = np.flatnonzero(groups[bars.i] == g)
        idx = idx[np.argsort(-bars.length[idx], kind='stable')]
        members = np.unique(np.concatenate([bars.i[idx], bars.j[idx]]))
        col = {int(m): n for n, m in enumerate(members)}
        basis = []
        for b in idx:
            r = np.zeros(3 * members.size)
            r[3 * col[int(bars.i[b])]:3 * col[int(bars.i[b])] + 3] = u[b]
            r[3 * col[int(bars.j[b])]:3 * col[int(bars.j[b])] + 3] = -u[b]
            for q in basis:
                r = r - (q @ r) * q
            n = np.linalg.norm(r)
            if n > min_new:
                basis.append(r / n)
                keep.append(b)
    return np.sort(np.asarray(keep, dtype=np.int64))


def subset_bars(bars: Bars, idx) -> Bars:
    """The bars at indices ``idx``."""
    idx = np.asarray(idx, dtype=np.int64)
    return Bars(bars.i[idx], bars.j[idx], bars.length[idx], bars.sigma[idx])


def invert_station_frame(T_world_tracker, X_world, k: int = 0):
    """Re-express a network in station k's frame: returns (T (S, 4, 4), X (N, 3))."""
    T = np.asarray(T_world_tracker, dtype=np.float64)
    T_k_world = invert(T[k])
    Tn = np.einsum('ij,kjl->kil', T_k_world, T)
    Xn = np.asarray(X_world) @ T_k_world[:3, :3].T + T_k_world[:3, 3]
    return Tn, Xn
