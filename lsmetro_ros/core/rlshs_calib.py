"""The RLSHS extrinsic calibration steps (RLSHS paper §3.3-3.4).

* :func:`virtual_point` -- a virtual point from three real points (Fig. 6): the centroid of
  the triangle raised by ``height`` along its normal, with its Jacobian.  The paper does not
  give the construction; this one is deterministic, rigid-motion covariant and well
  conditioned for a non-degenerate triangle.
* :func:`distance_constrained_adjustment` -- §3.3, eq. 8-17: the conditional least-squares
  adjustment of measured common-point coordinates under the prior (CMM) distances between
  them, real and virtual.  Solved as a Gauss-Helmert model: the nominal distances are
  observations too (their covariance propagated from the CMM coordinates' covariance), so
  that the redundant distance set of n >= 5 points (at most 3n - 6 independent conditions)
  is handled by a pseudo-inverse rather than a singular ``A P^-1 A^T`` (``rcond`` 1e-6: the
  sum of the two parts has spurious eigenvalues ~1e-8 from the two linearisation points).
* :func:`three_point_frame`, :func:`three_point_transform` -- §3.4 eq. 18-20: the
  transitional frame on three non-collinear points and the initial transform.
* :func:`bursa_wolf` -- §3.4 eq. 22-35: the 7-parameter small-angle Bursa-Wolf correction
  of the initial transform, weighted by ``(D_I + D_Pi)^-1`` with ``D_I = R D_S R^T`` (full
  3x3 per point here; the paper's diagonal ``D_S`` is the special case).  Rotation
  corrections are applied on the manifold (``exp``) and the step is iterated (the paper does
  one; the second changes the result by the square of the first's small angle).

Points are (N, 3) metres; covariances (N, 3, 3) m^2.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lsmetro_ros.core.se3 import as_points, exp_so3, invert, make_transform, skew
from lsmetro_ros.errors import DegenerateError, InputError

__all__ = ['virtual_point', 'VirtualPoint', 'DistanceAdjustment',
           'distance_constrained_adjustment',
           'distance_constraints', 'three_point_frame', 'three_point_transform', 'BursaWolf',
           'bursa_wolf', 'largest_triangle']


@dataclass(frozen=True)
class VirtualPoint:
    """A virtual point built from real points ``a, b, c`` (indices) at ``height`` (m)."""

    a: int
    b: int
    c: int
    height: float


def virtual_point(A, B, C, *, height: float):
    """``V = (A + B + C) / 3 + height * n`` with ``n`` the unit normal of ABC.

    Returns ``V`` (3,) and the Jacobians ``dV/dA, dV/dB, dV/dC`` (3x3 each).
    """
    A, B, C = (np.asarray(v, dtype=np.float64).reshape(3) for v in (A, B, C))
    u, v = B - A, C - A
    c = np.cross(u, v)
    nc = np.linalg.norm(c)
    if nc < 1e-12 * max(np.linalg.norm(u) * np.linalg.norm(v), 1e-300):
        raise DegenerateError('virtual point: its three real points are collinear')
    n = c / nc
    P = (np.eye(3) - np.outer(n, n)) / nc
    V = (A + B + C) / 3.0 + height * n
    I3 = np.eye(3) / 3.0
    dA = I3 + height * P @ (skew(v) - skew(u))
    dB = I3 - height * P @ skew(v)
    dC = I3 + height * P @ skew(u)
    return V, (dA, dB, dC)


def _extended(X, virtuals):
    """Real points + virtual points (n + m, 3) and d(ext)/d(X) as (3(n+m), 3n)."""
    n = X.shape[0]
    m = len(virtuals)
    E = np.zeros((n + m, 3))
    E[:n] = X
    G = np.zeros((3 * (n + m), 3 * n))
    G[:3 * n, :3 * n] = np.eye(3 * n)
    for k, vp in enumerate(virtuals):
        V, (dA, dB, dC) = virtual_point(X[vp.a], X[vp.b], X[vp.c], height=vp.height)
        E[n + k] = V
        r = 3 * (n + k)
        for idx, D in ((vp.a, dA), (vp.b, dB), (vp.c, dC)):
            G[r:r + 3, 3 * idx:3 * idx + 3] += D
    return E, G


def distance_constraints(X, pairs, virtuals=()):
    """Distances ``|E_i - E_j|`` for ``pairs`` over real + virtual points and their
    Jacobian (m, 3n) w.r.t. the real coordinates."""
    X = as_points(X, 'X')
    E, G = _extended(X, list(virtuals))
    m = len(pairs)
    d = np.zeros(m)
    A = np.zeros((m, 3 * E.shape[0]))
    for k, (i, j) in enumerate(pairs):
        diff = E[i] - E[j]
        d[k] = np.linalg.norm(diff)
        u = diff / max(d[k], 1e-300)
        A[k, 3 * i:3 * i + 3] = u
        A[k, 3 * j:3 * j + 3] = -u
    return d, A @ G


@dataclass
class DistanceAdjustment:
    """Adjusted points (n, 3), their corrections (n, 3), covariance (3n, 3n), the closure
    errors before/after (m,), chi2 and the number of independent conditions."""

    points: np.ndarray
    corrections: np.ndarray
    cov: np.ndarray
    closure_before: np.ndarray
    closure_after: np.ndarray
    chi2: float
    rank: int
    pairs: list


def distance_constrained_adjustment(points_meas, cov_meas, nominal, *, cov_nominal=None,
                                    virtuals=(), pairs=None, iterations: int = 5,
                                    rcond: float = 1e-6) -> DistanceAdjustment:
    """RLSHS §3.3: correct measured common points so their distances match the nominal ones.

    points_meas : (n, 3) measured coordinates (any frame), m.
    cov_meas : (n, 3, 3) or (3, 3) their covariance (``P_D^-1``), m^2.
    nominal : (n, 3) nominal (CMM) coordinates of the same points in the artifact frame;
        the nominal distances (real and virtual) are computed from them.
    cov_nominal : (n, 3, 3) or (3, 3) CMM covariance (default 1 um isotropic).
    virtuals : VirtualPoint definitions (Fig. 6), indices into the real points.
    pairs : (i, j) pairs over real (0..n-1) and virtual (n..) points; default all pairs.
    """
    X_M = as_points(points_meas, 'points_meas')
    N0 = as_points(nominal, 'nominal')
    n = X_M.shape[0]
    if N0.shape != X_M.shape:
        raise InputError('nominal', f'shape {X_M.shape} like points_meas', N0.shape)
    if n < 3:
        raise DegenerateError(f'distance-constrained adjustment needs >= 3 points, got {n}')
    virtuals = list(virtuals)
    nt = n + len(virtuals)
    if pairs is None:
        pairs = [(i, j) for i in range(nt) for j in range(i + 1, nt)]

    def blocks(C, name):
        C = np.asarray(C, dtype=np.float64)
        if C.shape == (3, 3):
            C = np.broadcast_to(C, (n, 3, 3))
        if C.shape != (n, 3, 3):
            raise InputError(name, f'(3, 3) or ({n}, 3, 3)', C.shape)
        M = np.zeros((3 * n, 3 * n))
        for i in range(n):
            M[3 * i:3 * i + 3, 3 * i:3 * i + 3] = C[i]
        return M

    CX = blocks(cov_meas, 'cov_meas')
    CN = blocks(np.eye(3) * 1e-12 if cov_nominal is None else cov_nominal, 'cov_nominal')
    L, GL = distance_constraints(N0, pairs, virtuals)
    CL = GL @ CN @ GL.T
    X = X_M.copy()
    d0, _ = distance_constraints(X_M, pairs, virtuals)
    rank = 0
    for _ in range(iterations):
        g, A = distance_constraints(X, pairs, virtuals)
        e_k = (X - X_M).reshape(-1)
        w = g - L - A @ e_k
        M = A @ CX @ A.T + CL
        Minv = np.linalg.pinv(M, rcond=rcond, hermitian=True)
        rank = int(np.linalg.matrix_rank(M, tol=rcond * np.abs(M).max(), hermitian=True))
        e = -CX @ A.T @ Minv @ w
        X_new = X_M + e.reshape(n, 3)
        step = np.abs(X_new - X).max()
        X = X_new
        if step < 1e-12:
            break
    g, A = distance_constraints(X, pairs, virtuals)
    M = A @ CX @ A.T + CL
    Minv = np.linalg.pinv(M, rcond=rcond, hermitian=True)
    cov = CX - CX @ A.T @ Minv @ A @ CX
    e = (X - X_M).reshape(-1)
    chi2 = float(e @ np.linalg.solve(CX, e))
    return DistanceAdjustment(points=X, corrections=X - X_M, cov=0.5 * (cov + cov.T),
                              closure_before=d0 - L, closure_after=g - L, chi2=chi2,
                              rank=rank, pairs=list(pairs))


def largest_triangle(points) -> tuple[int, int, int]:
    """Indices of the three points spanning the largest triangle (the paper's advice)."""
    p = as_points(points, 'points')
    n = p.shape[0]
    best, idx = -1.0, (0, 1, 2)
    for i in range(n):
        for j in range(i + 1, n):
            for k in range(j + 1, n):
                a = np.linalg.norm(np.cross(p[j] - p[i], p[k] - p[i]))
                if a > best:
                    best, idx = a, (i, j, k)
    return idx


def three_point_frame(P1, P2, P3) -> np.ndarray:
    """``T_frame_M`` of the transitional frame (eq. 18): origin P1, x to P2, z normal."""
    P1, P2, P3 = (np.asarray(v, dtype=np.float64).reshape(3) for v in (P1, P2, P3))
    ex = P2 - P1
    nx = np.linalg.norm(ex)
    ez = np.cross(ex, P3 - P1)
    nz = np.linalg.norm(ez)
    if nx < 1e-12 or nz < 1e-9 * nx * np.linalg.norm(P3 - P1):
        raise DegenerateError('three-point frame: the points are collinear')
    ex, ez = ex / nx, ez / nz
    return make_transform(np.stack([ex, np.cross(ez, ex), ez], axis=1), P1)


def three_point_transform(points_s, points_r, idx=None) -> np.ndarray:
    """Initial ``T_r_s`` from three common points (eq. 18-20): ``T_r_M T_s_M^-1``."""
    ps, pr = as_points(points_s, 'points_s'), as_points(points_r, 'points_r')
    i, j, k = largest_triangle(ps) if idx is None else idx
    T_s_M = three_point_frame(ps[i], ps[j], ps[k])
    T_r_M = three_point_frame(pr[i], pr[j], pr[k])
    return T_r_M @ invert(T_s_M)


@dataclass
class BursaWolf:
    """``T_r_s`` (4x4: rotation and translation of ``p_r = scale R p_s + t``), ``scale``
    (1 + u), cov (7, 7) of (dt, dtheta, u) in the boxplus convention of core/se3 plus the
    scale, ``cov_pose`` its 6x6 block, the residuals (n, 3) and chi2.

    ``T_r_s_rigid`` / ``cov_rigid``: the rigid transform (scale dropped) that agrees with the
    similarity at the centroid of the points.  Dropping the scale from ``T_r_s`` itself
    would move the points by ``(scale - 1) |p_r|``, metres away from a far origin."""

    T_r_s: np.ndarray
    scale: float
    cov: np.ndarray
    cov_pose: np.ndarray
    residuals: np.ndarray
    chi2: float
    dof: int
    iterations: int
    T_r_s_rigid: np.ndarray | None = None
    cov_rigid: np.ndarray | None = None


def bursa_wolf(points_s, points_r, *, cov_s, cov_r, T0=None, with_scale: bool = True,
               iterations: int = 3) -> BursaWolf:
    """§3.4: weighted Bursa-Wolf correction of an initial ``T_r_s``.

    points_s, points_r : (n, 3) common points in frames s and r (m), n >= 3.
    cov_s, cov_r : (n, 3, 3) or (3, 3) their covariances (``D_S``, ``D_Pi``), m^2.
    T0 : initial transform; default the three-point transform on the largest triangle.
    with_scale : estimate the scale parameter ``u`` (7 parameters) as the paper does.
    """
    ps, pr = as_points(points_s, 'points_s'), as_points(points_r, 'points_r')
    if ps.shape != pr.shape:
        raise InputError('points_r', f'shape {ps.shape} like points_s', pr.shape)
    n = ps.shape[0]
    if n < 3:
        raise DegenerateError(f'Bursa-Wolf needs >= 3 common points, got {n}')

    def blocks(C, name):
        C = np.asarray(C, dtype=np.float64)
        if C.shape == (3, 3):
            C = np.broadcast_to(C, (n, 3, 3))
        if C.shape != (n, 3, 3):
            raise InputError(name, f'(3, 3) or ({n}, 3, 3)', C.shape)
        return C

    Cs, Cr = blocks(cov_s, 'cov_s'), blocks(cov_r, 'cov_r')
    T = three_point_transform(ps, pr) if T0 is None else np.asarray(T0, dtype=np.float64)
    s = 1.0
    npar = 7 if with_scale else 6
    it = 0
    for it in range(1, iterations + 1):  # noqa: B007 (reported)
        R, t = s * T[:3, :3], T[:3, 3]
        Pt = ps @ R.T + t  # initial transformed coordinates
        l = (pr - Pt).reshape(-1)
        A = np.zeros((3 * n, npar))
        for i in range(n):
            A[3 * i:3 * i + 3, :3] = np.eye(3)
            A[3 * i:3 * i + 3, 3:6] = -skew(Pt[i])  # dtheta x P~
            if with_scale:
                A[3 * i:3 * i + 3, 6] = Pt[i]
        Wb = np.zeros((3 * n, 3 * n))
        for i in range(n):
            D = R @ Cs[i] @ R.T + Cr[i]  # D_I + D_Pi
            Wb[3 * i:3 * i + 3, 3 * i:3 * i + 3] = np.linalg.inv(D)
        N = A.T @ Wb @ A
        dxi = np.linalg.solve(N, A.T @ Wb @ l)
        dth = dxi[3:6]
        u = dxi[6] if with_scale else 0.0
        Rot = exp_so3(dth)
        s = s * (1.0 + u)
        T = make_transform(Rot @ T[:3, :3], (1.0 + u) * Rot @ t + dxi[:3])
        if np.linalg.norm(dxi[:3]) < 1e-13 and np.linalg.norm(dth) < 1e-13:
            break
    Pt = s * ps @ T[:3, :3].T + T[:3, 3]
    res = pr - Pt
    A = np.zeros((3 * n, npar))
    Wb = np.zeros((3 * n, 3 * n))
    for i in range(n):
        A[3 * i:3 * i + 3, :3] = np.eye(3)
        A[3 * i:3 * i + 3, 3:6] = -skew(Pt[i])
        if with_scale:
            A[3 * i:3 * i + 3, 6] = Pt[i]
        Rs = s * T[:3, :3]
        Wb[3 * i:3 * i + 3, 3 * i:3 * i + 3] = np.linalg.inv(Rs @ Cs[i] @ Rs.T + Cr[i])
    N = A.T @ Wb @ A
    cov_bw = np.linalg.inv(N)
    # (dt_bw, dtheta) about the origin of r  ->  boxplus (dt, dtheta): dt = dt_bw - [t]x dth
    G = np.eye(npar)
    G[:3, 3:6] = -skew(T[:3, 3])
    cov = G @ cov_bw @ G.T
    r = res.reshape(-1)
    chi2 = float(r @ Wb @ r)
    # the rigid transform that agrees with the similarity at the points' centroid
    c_s = ps.mean(axis=0)
    Rc = T[:3, :3] @ c_s
    T_rigid = make_transform(T[:3, :3], T[:3, 3] + (s - 1.0) * Rc)
    Jr = np.zeros((6, npar))
    Jr[:6, :6] = np.eye(6)
    if with_scale:
        Jr[:3, 6] = Rc
    cov_rigid = Jr @ cov @ Jr.T
    return BursaWolf(T_r_s=T, scale=float(s), cov=0.5 * (cov + cov.T),
                     cov_pose=0.5 * (cov[:6, :6] + cov[:6, :6].T), residuals=res, chi2=chi2,
                     dof=3 * n - npar, iterations=it, T_r_s_rigid=T_rigid,
                     cov_rigid=0.5 * (cov_rigid + cov_rigid.T))
