"""The package's least-squares engine: weighted Gauss-Newton on a manifold, with a dense and
a sparse back end, robust (Huber) weights, datum handling, covariance recovery, the
a-posteriori variance factor, data snooping (Baarda) and the conditioning gate
(core/observability.py names the weakest direction of a result).

A problem is two functions:

* ``residuals(state) -> (J, r, groups)``: the *whitened* residuals ``r`` (m,) (each
  observation's ``L^-1 (y - f)`` with ``L L^T`` its covariance) and their Jacobian ``J``
  (m, n) w.r.t. the perturbation of ``state`` (``d r / d delta``; a numpy array for the dense
  back end, anything ``scipy.sparse.csr_matrix`` takes for the sparse one), and ``groups``
  (m,) the observation index of each row (robust weights and the group tests act per
  observation), or None for one row per observation;
* ``retract(state, delta) -> state``: the state moved by ``delta`` (n,) (``se3.boxplus`` for
  poses, ``+`` for points).

:func:`solve` minimises ``r^T r`` (Gauss-Newton with Jacobi-scaled normal equations and step
halving; the step solves ``H d = -g``, ``H = J^T J``, ``g = J^T r``).  The datum of a
problem whose normal matrix has a known null space (a free network) is either ``fixed``
(indices held at their start) or ``inner`` constraints (an (n, d) basis ``G`` of the null
space: the minimum-norm solution and the free-network covariance
``H^+ = (H + s G G^T)^-1 - G G^T / s`` with orthonormal ``G``).  Covariances: the whole
``H^-1`` with the dense back end, only the requested ``blocks`` (``(start, size)`` of the
unknowns) with the sparse one (one sparse LU, solved for those columns).

:func:`snoop` is Baarda's data snooping on a solution: per row the w-test
``w_i = v_i / sqrt(q_vv,i)`` (whitened residual over its redundancy; standard normal without
a blunder), and per observation group the test ``v_g^T Q_vv,g^-1 v_g`` against chi2 of its
size.  :func:`numerical_jacobian` is the tests'
finite-difference check of a model's analytic Jacobian.

Why not scipy.optimize.least_squares: it has neither datum handling, nor covariance blocks
of a sparse problem, nor the snooping, and its trust-region steps do not reproduce the
adjustments' published Gauss-Newton iterations; the linear algebra is numpy/scipy's.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.stats import chi2 as _chi2
from scipy.stats import norm as _norm

from lsmetro_ros.core.se3 import boxminus, boxplus, skew
from lsmetro_ros.errors import ConvergenceError, DegenerateError, InputError, PoorlyDetermined

__all__ = ['LsqResult', 'NotConverged', 'solve', 'snoop', 'Snooping', 'huber_weights',
           'inner_constraints', 'numerical_jacobian', 'so3_left_jac_inv', 'Adjustment',
           'AdjustmentResult']


# ============================================================== the engine

@dataclass
class LsqResult:
    """A solution: the state, its covariance (dense: all of ``H^-1``; sparse: ``blocks``),
    the residual statistics and what the snooping needs (whitened ``J`` and ``r``)."""

    state: Any
    chi2: float
    dof: int
    iterations: int
    condition: float
    H: Any
    J: Any
    r: np.ndarray
    groups: np.ndarray
    weights: np.ndarray
    cov: np.ndarray | None = None
    blocks: dict = field(default_factory=dict)
    datum: Any = None

    @property
    def variance_factor(self) -> float:
        """The a-posteriori variance factor ``chi2 / dof`` (nan without redundancy)."""
        return self.chi2 / self.dof if self.dof > 0 else float('nan')


class NotConverged(ConvergenceError):
    """The solve did not converge; ``state`` and ``H`` are where it stopped (a caller can
    tell a wandering, poorly determined problem from a slow one)."""

    def __init__(self, msg: str, state: Any, H: Any):
        super().__init__(msg)
        self.state, self.H = state, H


def huber_weights(r, groups, k: float = 1.5) -> np.ndarray:
    """Per-row IRLS weights of the Huber loss on each observation's whitened norm."""
    r = np.asarray(r, float)
    n2 = np.bincount(groups, weights=r * r)
    nrm = np.sqrt(n2)
    wg = np.where(nrm <= k, 1.0, k / np.maximum(nrm, 1e-300))
    return wg[groups]


def inner_constraints(G) -> np.ndarray:
    """An orthonormal basis (n, d) of the datum defect ``G`` (its columns span the null
    space of the normal matrix)."""
    q, _ = np.linalg.qr(np.asarray(G, float))
    return q


def _scaled(H):
    Hd = H.diagonal() if sp.issparse(H) else np.diag(H)
    return np.sqrt(np.maximum(Hd, 1e-300))


def _dense(M: Any) -> np.ndarray:
    """A numpy array of ``M`` (dense or scipy.sparse)."""
    toarray = getattr(M, 'toarray', None)    # scipy.sparse (the stubs' issparse hides it)
    return np.asarray(toarray() if toarray is not None else M)


def _condition(H: Any, G: Any = None) -> float:
    """Condition of the correlation form of H (of ``H + G G^T`` in an inner datum)."""
    Hd = _dense(H)
    if G is not None:
        Hd = Hd + G @ G.T * max(np.max(np.diag(Hd)), 1.0)
    D = _scaled(Hd)
    ev = np.linalg.eigvalsh(Hd / np.outer(D, D))
    return float(ev[-1] / max(ev[0], 1e-300))


def _step(H, g, backend, G):
    """``d`` solving ``H d = -g`` (Jacobi-scaled; minimum norm along an inner datum)."""
    if G is not None:   # bordered system [[H, G], [G^T, 0]]
        n, d = G.shape
        Hd = _dense(H)
        K = np.block([[Hd, G], [G.T, np.zeros((d, d))]])
        return -np.linalg.solve(K, np.r_[g, np.zeros(d)])[:n]
    D = _scaled(H)
    if backend == 'sparse':
        Dm = sp.diags(1.0 / D)
        Hn = (Dm @ H @ Dm).tocsc()
        try:
            return -spla.spsolve(Hn, g / D) / D
        except RuntimeError:
            raise DegenerateError('adjustment: singular normal matrix') from None
    try:
        return -np.linalg.solve(H / np.outer(D, D), g / D) / D
    except np.linalg.LinAlgError:
        raise DegenerateError('adjustment: singular normal matrix') from None


def _normal(J, r, w, backend):
    sw = np.sqrt(w)
    if backend == 'sparse':
        Jw = sp.csr_matrix(J).multiply(sw[:, None]).tocsr()
        H = (Jw.T @ Jw).tocsc()
    else:
        Jw = np.asarray(J) * sw[:, None]
        H = Jw.T @ Jw
    rw = r * sw
    return H, Jw.T @ rw, float(rw @ rw)


def solve(residuals, retract, x0, *, backend: str = 'dense', max_iter: int = 30,
          tol: float = 1e-12, robust: float | None = None, datum=None,
          blocks=None, max_condition: float = 1e14, what: str = 'adjustment') -> LsqResult:
    """Weighted Gauss-Newton from ``x0`` (see the module docstring).

    backend : 'dense' (numpy) or 'sparse' (scipy.sparse; covariance only of ``blocks``).
    robust : Huber threshold k (whitened units) for IRLS weights, None = plain least squares.
    datum : None (the problem has no defect), ``('fixed', indices)`` or ``('inner', G)``.
    blocks : [(start, size), ...] covariance blocks to recover (sparse back end).
    Raises DegenerateError on a singular normal matrix, PoorlyDetermined when its condition
    (correlation form) passes ``max_condition``, ConvergenceError after ``max_iter``.
    """
    if backend not in ('dense', 'sparse'):
        raise InputError('backend', "'dense' or 'sparse'", backend)
    fixed, G = None, None
    if datum is not None:
        kind, arg = datum
        if kind == 'fixed':
            fixed = np.asarray(arg, int)
        elif kind == 'inner':
            G = inner_constraints(arg)
        else:
            raise InputError('datum', "('fixed', indices) or ('inner', G)", kind)

    def lin(x):
        J, r, groups = residuals(x)
        r = np.asarray(r, float)
        groups = np.arange(r.size) if groups is None else np.asarray(groups, int)
        if fixed is not None:
            J = J.copy() if not sp.issparse(J) else sp.csr_matrix(J, copy=True)
            if sp.issparse(J):
                J = J.tolil()
                J[:, fixed] = 0.0
                J = J.tocsr()
            else:
                J[:, fixed] = 0.0
        return J, r, groups

    x = x0
    J, r, groups = lin(x)
    m = r.size
    n = J.shape[1]
    nfix = 0 if fixed is None else len(fixed)
    ndef = 0 if G is None else G.shape[1]
    if m < n - nfix - ndef:
        raise DegenerateError(f'{what}: {m} observations for {n - nfix - ndef} unknowns')
    w = huber_weights(r, groups, robust) if robust else np.ones(m)

    def normal(J, r, w):
        H, g, c2 = _normal(J, r, w, backend)
        if fixed is not None:   # the fixed unknowns' rows/columns: identity, no step
            if sp.issparse(H):
                H = H.tolil()
                H[fixed, fixed] = 1.0
                H = H.tocsc()
            else:
                H[fixed, fixed] = 1.0
            g[fixed] = 0.0
        return H, g, c2

    H, g, chi2 = normal(J, r, w)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (reported)
        d = _step(H, g, backend, G)
        step = 1.0
        while True:
            x2 = retract(x, step * d)
            J2, r2, g2_ = lin(x2)
            H2, g2, chi2_2 = normal(J2, r2, w)
            if chi2_2 <= chi2 * (1 + 1e-12) or step < 1e-6:
                break
            step *= 0.5
        x, J, r, groups = x2, J2, r2, g2_
        H, g, chi2_old, chi2 = H2, g2, chi2, chi2_2
        if robust:
            w_new = huber_weights(r, groups, robust)
            if np.max(np.abs(w_new - w)) > 1e-6:
                w = w_new
                H, g, chi2 = normal(J, r, w)
                continue
        if np.max(np.abs(step * d)) < tol or abs(chi2_old - chi2) < 1e-12 * max(chi2, 1):
            break
    else:
        raise NotConverged(f'{what} did not converge in {max_iter} iterations', x, H)
    cond = _condition(H, G) if backend == 'dense' or n <= 2000 else float('nan')
    if cond > max_condition:
        raise PoorlyDetermined(what, 'the normal matrix is near singular', '',
                               detail=f'condition {cond:.3g} > {max_condition:.3g}')
    sw = np.sqrt(w)
    Jw: Any = (sp.csr_matrix(sp.csr_matrix(J).multiply(sw[:, None])) if backend == 'sparse'
               else np.asarray(J) * sw[:, None])
    out = LsqResult(state=x, chi2=chi2, dof=m - n + nfix + ndef, iterations=it,
                    condition=cond, H=H, J=Jw, r=r * sw, groups=groups, weights=w,
                    datum=G if G is not None else fixed)
    if backend == 'dense':
        Hd = H.copy()
        if G is not None:   # (H + s G G^T)^-1 = H^+ + G G^T / s (s: H's scale)
            sc = float(np.trace(Hd)) / Hd.shape[0]
            Q = np.linalg.inv(Hd + sc * G @ G.T) - G @ G.T / sc
        else:
            Q = np.linalg.inv(Hd)
            if fixed is not None:
                Q[fixed, :] = 0.0
                Q[:, fixed] = 0.0
        out.cov = 0.5 * (Q + Q.T)
        for b in blocks or ():
            i, k = b
            out.blocks[b] = out.cov[i:i + k, i:i + k].copy()
    else:
        lu = spla.splu(H.tocsc())
        for b in blocks or ():
            i, k = b
            E = np.zeros((n, k))
            E[np.arange(i, i + k), np.arange(k)] = 1.0
            C = lu.solve(E)[i:i + k]
            out.blocks[b] = 0.5 * (C + C.T)
    return out


@dataclass
class Snooping:
    """Baarda's tests of a solution: per row ``w`` (N(0, 1) without a blunder) and the
    redundancy numbers ``q``; per observation group the statistic, its dof and p-value."""

    w: np.ndarray
    q: np.ndarray
    group_stat: np.ndarray
    group_dof: np.ndarray
    group_p: np.ndarray
    critical: float

    def suspects(self) -> np.ndarray:
        """Rows whose |w| passes the critical value, the largest first."""
        idx = np.flatnonzero(np.abs(self.w) > self.critical)
        return idx[np.argsort(-np.abs(self.w[idx]))]


def snoop(res: LsqResult, *, alpha: float = 0.001, scale_by_variance_factor=False) -> Snooping:
    """Data snooping on ``res`` (see the module docstring); ``alpha`` the per-test level
    (two-sided critical value of the w-test)."""
    J = _dense(res.J)
    if res.cov is not None:
        Q = res.cov
    else:
        Q = np.linalg.pinv(_dense(res.H), hermitian=True)
    JQ = J @ Q
    Qvv = np.eye(J.shape[0]) - JQ @ J.T
    q = np.clip(np.diag(Qvv), 1e-300, None)
    s0 = np.sqrt(res.variance_factor) if scale_by_variance_factor else 1.0
    w = res.r / (s0 * np.sqrt(q))
    ng = int(res.groups.max()) + 1 if res.groups.size else 0
    stat, dof = np.zeros(ng), np.zeros(ng, int)
    for gi in range(ng):
        rows = np.flatnonzero(res.groups == gi)
        Qg = Qvv[np.ix_(rows, rows)]
        v = res.r[rows]
        stat[gi] = float(v @ np.linalg.pinv(Qg, hermitian=True) @ v) / s0 ** 2
        dof[gi] = int(np.linalg.matrix_rank(Qg, tol=1e-9))
    p = _chi2.sf(stat, np.maximum(dof, 1))
    return Snooping(w=w, q=q, group_stat=stat, group_dof=dof, group_p=np.asarray(p, float),
                    critical=float(_norm.isf(alpha / 2)))


def numerical_jacobian(f, x, *, n: int | None = None, h: float = 1e-6,
                       retract=None) -> np.ndarray:
    """Central differences of ``f`` (vector-valued) at ``x`` along each of its ``n``
    perturbation coordinates (``retract(x, d)``, default ``x + d`` with ``n = x.size``)."""
    if retract is None:
        n = np.asarray(x).size if n is None else n

        def retract(a, d):
            return np.asarray(a, float) + d
    elif n is None:
        raise InputError('n', 'the number of perturbation coordinates with a retract', n)
    f0 = np.asarray(f(x), float).ravel()
    J = np.zeros((f0.size, n))
    for k in range(n):
        d = np.zeros(n)
        d[k] = h
        J[:, k] = (np.asarray(f(retract(x, d)), float).ravel()
                   - np.asarray(f(retract(x, -d)), float).ravel()) / (2 * h)
    return J


def so3_left_jac_inv(phi) -> np.ndarray:
    """Inverse left Jacobian of SO(3): ``log(exp(d) exp(phi)) ~ phi + Jl^-1(phi) d``."""
    phi = np.asarray(phi, dtype=np.float64).reshape(3)
    th = np.linalg.norm(phi)
    K = skew(phi)
    if th < 1e-6:
        return np.eye(3) - 0.5 * K + K @ K / 12.0
    c = 1.0 / th ** 2 - (1 + np.cos(th)) / (2 * th * np.sin(th))
    return np.eye(3) - 0.5 * K + c * K @ K


# ============================================================== poses and points on SE(3) x R^3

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
        """The a-posteriori variance factor ``chi2 / dof`` (nan without redundancy)."""
        return self.chi2 / self.dof if self.dof > 0 else float('nan')

    def block(self, name: str) -> np.ndarray:
        """The covariance block of the unknown ``name`` (6x6 pose or 3x3 point)."""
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
        """A pose unknown (4x4 start ``T0``)."""
        if name in self.poses or name in self.points:
            raise InputError('name', 'a new unknown', name)
        self.poses[name] = np.array(T0, dtype=np.float64)
        self.order.append(name)

    def add_point(self, name: str, x0) -> None:
        """A point unknown (start ``x0`` (3,))."""
        if name in self.poses or name in self.points:
            raise InputError('name', 'a new unknown', name)
        self.points[name] = np.array(x0, dtype=np.float64).reshape(3)
        self.order.append(name)

    # ---- observations
    def point_obs(self, y, cov, chain, point, *, tag=None) -> None:
        """A point ``y`` (3,) with covariance ``cov`` modelled as the ``chain`` of poses
        applied to ``point`` (an unknown's name or a fixed (3,) array)."""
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
        """A prior ``T`` (4x4) with covariance ``cov`` (6x6) on the pose ``name``."""
        if name not in self.poses:
            raise InputError('name', 'a known pose', name)
        self.obs.append(('pose', np.asarray(T, dtype=np.float64),
                         np.asarray(cov, dtype=np.float64).reshape(6, 6), name, None, tag))

    def point_prior(self, name, x, cov, *, tag=None) -> None:
        """A prior ``x`` (3,) with covariance ``cov`` (3x3) on the point ``name``."""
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

    def _obs_rows(self, poses, points, idx, npar):
        """Per observation: (tag, r (k,), J (k, npar), C (k, k)), unwhitened."""
        out = []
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
            out.append((tag, r, J, C))
        return out

    def whitened(self, state=None):
        """The engine's view: (J, r, groups) whitened by each observation's covariance at
        ``state`` = (poses, points) (default the current values)."""
        poses, points = state if state is not None else (self.poses, self.points)
        idx, npar = self._index()
        Js, rs, gs = [], [], []
        for k, (_, r, J, C) in enumerate(self._obs_rows(poses, points, idx, npar)):
            L = self._chol(k, C)
            rs.append(np.linalg.solve(L, r))
            Js.append(np.linalg.solve(L, J))
            gs.append(np.full(r.size, k))
        return np.vstack(Js), np.concatenate(rs), np.concatenate(gs)

    def _chol(self, k, C):
        cache = self.__dict__.setdefault('_L', {})
        if k not in cache:
            cache[k] = np.linalg.cholesky(C)
        return cache[k]

    def linearise(self, poses=None, points=None):
        """Whitened Jacobian rows: (H, g, chi2, residual list) at the given values."""
        poses = self.poses if poses is None else poses
        points = self.points if points is None else points
        idx, npar = self._index()
        J, r, _ = self.whitened((poses, points))
        res = [(tag, rr) for tag, rr, _, _ in self._obs_rows(poses, points, idx, npar)]
        return J.T @ J, J.T @ r, float(r @ r), res

    def _apply(self, d, idx, state=None):
        """(poses, points) of ``state`` (default the current values) moved by ``d``."""
        poses0, points0 = state if state is not None else (self.poses, self.points)
        poses = {n: boxplus(T, d[idx[n][0]:idx[n][0] + 6]) for n, T in poses0.items()}
        points = {n: x + d[idx[n][0]:idx[n][0] + 3] for n, x in points0.items()}
        return poses, points

    def information(self, poses=None, points=None) -> np.ndarray:
        """Fisher information at the given values (e.g. the truth: its inverse is the CRLB)."""
        return self.linearise(poses, points)[0]

    def solve(self, *, max_iter: int = 30, tol: float = 1e-12,
              max_condition: float = 1e14, robust: float | None = None) -> AdjustmentResult:
        """Gauss-Newton with step halving (the engine, :func:`solve`, dense); raises
        DegenerateError when the normal matrix is singular, PoorlyDetermined when its
        condition (correlation form) passes ``max_condition``."""
        idx, npar = self._index()
        nobs = sum(3 if o[0] in ('pt', 'prior') else o[1].size if o[0] == 'grp' else 6
                   for o in self.obs)
        if nobs < npar:
            raise DegenerateError(f'adjustment: {nobs} observations for {npar} unknowns')
        self.__dict__.pop('_L', None)
        sol = solve(self.whitened, lambda s, d: self._apply(d, idx, s), (self.poses, self.points),
                    max_iter=max_iter, tol=tol, robust=robust, max_condition=max_condition)
        self.poses, self.points = sol.state
        _, _, _, res = self.linearise()
        self.last = sol
        return AdjustmentResult(poses={k: v.copy() for k, v in self.poses.items()},
                                points={k: v.copy() for k, v in self.points.items()},
                                cov=np.asarray(sol.cov), index=idx, chi2=sol.chi2,
                                dof=nobs - npar, iterations=sol.iterations,
                                condition=sol.condition, residuals=res)
