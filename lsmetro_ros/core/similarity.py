"""Chen's 7-parameter similarity by the improved Gauss-Newton method (Chen et al. eq. 1-7).

Model (eq. 1): ``xi_W = k R xi_L + T`` with ``R = r(omega) r(phi) r(kappa)``::

    r(omega) = [[cos w, sin w, 0], [-sin w, cos w, 0], [0, 0, 1]]
    r(phi)   = [[cos p, 0, -sin p], [0, 1, 0], [sin p, 0, cos p]]
    r(kappa) = [[1, 0, 0], [0, cos k, sin k], [0, -sin k, cos k]]

and parameters ``X = [X_T, Y_T, Z_T, omega, phi, kappa, k]`` (m, rad, 1).  The improved
step (eq. 6) keeps the second-order term of the Taylor expansion (eq. 5)::

    delta = (B^T P B - [l^T P][W])^-1 B^T P l,    l = xi_W - f(X0),

i.e. a full Newton step on ``V^T P V``.  The scale is kept positive (``k < 0`` with R is
the improper, reflected solution that Newton otherwise finds from some starts).  As the
paper states, it is iterated until ``|delta| < 1e-5`` (eq. 7).  For the "converges from
any start" property this implementation adds what makes Newton globally convergent: when
the full Hessian is not positive definite it falls back to the Gauss-Newton matrix
``B^T P B``, and a step that does not lower the cost is halved (backtracking).  Both
safeguards are reported in ``SimilarityResult.safeguards``.

The covariance of the estimate is ``sigma0^2 (B^T P B)^-1`` at the solution (7x7), with
``sigma0^2`` the a-posteriori variance factor when ``P`` was built from unit weights or the
value 1 when ``P`` is the inverse covariance (``scale_covariance=False``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lsmetro_ros.core.observability import describe_direction
from lsmetro_ros.core.registration import umeyama
from lsmetro_ros.core.se3 import as_points, make_transform
from lsmetro_ros.errors import ConvergenceError, DegenerateError, InputError, PoorlyDetermined

__all__ = ['SimilarityResult', 'chen_rotation', 'chen_angles', 'chen_model', 'chen_similarity']


def _rw(a, d=0):
    c, s = np.cos(a), np.sin(a)
    if d == 0:
        return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]])
    if d == 1:
        return np.array([[-s, c, 0], [-c, -s, 0], [0, 0, 0.0]])
    return np.array([[-c, -s, 0], [s, -c, 0], [0, 0, 0.0]])


def _rp(a, d=0):
    c, s = np.cos(a), np.sin(a)
    if d == 0:
        return np.array([[c, 0, -s], [0, 1.0, 0], [s, 0, c]])
    if d == 1:
        return np.array([[-s, 0, -c], [0, 0, 0], [c, 0, -s]])
    return np.array([[-c, 0, s], [0, 0, 0], [-s, 0, -c]])


def _rk(a, d=0):
    c, s = np.cos(a), np.sin(a)
    if d == 0:
        return np.array([[1.0, 0, 0], [0, c, s], [0, -s, c]])
    if d == 1:
        return np.array([[0, 0, 0], [0, -s, c], [0, -c, -s]])
    return np.array([[0, 0, 0], [0, -c, -s], [0, s, -c]])


def chen_rotation(omega, phi, kappa, dw=0, dp=0, dk=0) -> np.ndarray:
    """``r(omega) r(phi) r(kappa)`` or its partial derivative of orders (dw, dp, dk)."""
    return _rw(omega, dw) @ _rp(phi, dp) @ _rk(kappa, dk)


def chen_angles(R) -> tuple[float, float, float]:
    """(omega, phi, kappa) with ``chen_rotation(*angles) == R`` (phi in [-pi/2, pi/2])."""
    R = np.asarray(R, dtype=np.float64)
    # third row of rw rp rk: [sin p, -cos p sin k, cos p cos k];
    # first column: [cos w cos p, -sin w cos p, sin p]
    phi = float(np.arcsin(np.clip(R[2, 0], -1.0, 1.0)))
    cp = np.cos(phi)
    if abs(cp) > 1e-12:
        kappa = float(np.arctan2(-R[2, 1], R[2, 2]))
        omega = float(np.arctan2(-R[1, 0], R[0, 0]))
    else:  # gimbal lock: put everything into omega
        kappa = 0.0
        omega = float(np.arctan2(R[0, 1], R[1, 1]))
    return omega, phi, kappa


def chen_model(X, points_l):
    """``f(X)`` (N, 3), Jacobian ``B`` (N, 3, 7) and second derivatives ``W`` (N, 3, 7, 7)."""
    X = np.asarray(X, dtype=np.float64)
    p = np.asarray(points_l, dtype=np.float64)
    w, ph, ka, k = X[3], X[4], X[5], X[6]
    n = p.shape[0]
    R = chen_rotation(w, ph, ka)
    dR = [chen_rotation(w, ph, ka, 1, 0, 0), chen_rotation(w, ph, ka, 0, 1, 0),
          chen_rotation(w, ph, ka, 0, 0, 1)]
    f = k * p @ R.T + X[:3]
    B = np.zeros((n, 3, 7))
    B[:, :, :3] = np.eye(3)
    for i in range(3):
        B[:, :, 3 + i] = k * p @ dR[i].T
    B[:, :, 6] = p @ R.T
    W = np.zeros((n, 3, 7, 7))
    orders = [(1, 0, 0), (0, 1, 0), (0, 0, 1)]
    for i in range(3):
        for j in range(i, 3):
            o = tuple(a + b for a, b in zip(orders[i], orders[j], strict=True))
            d2 = k * p @ chen_rotation(w, ph, ka, *o).T
            W[:, :, 3 + i, 3 + j] = d2
            W[:, :, 3 + j, 3 + i] = d2
        W[:, :, 3 + i, 6] = W[:, :, 6, 3 + i] = p @ dR[i].T
    return f, B, W


@dataclass
class SimilarityResult:
    """X = [X_T, Y_T, Z_T, omega, phi, kappa, k]; ``T_w_l`` the 4x4 with R and T (no scale);
    cov (7, 7) of X; sigma0_sq variance factor; iterations; safeguards used."""

    X: np.ndarray
    scale: float
    R: np.ndarray
    t: np.ndarray
    cov: np.ndarray
    sigma0_sq: float
    residuals: np.ndarray
    iterations: int
    safeguards: dict

    @property
    def T_w_l(self) -> np.ndarray:
        """The rigid part as a 4x4 ``T_w_l`` (R and T, without the scale)."""
        return make_transform(self.R, self.t)


def chen_similarity(points_l, points_w, *, X0=None, P=None, tol: float = 1e-5,
                    max_iter: int = 200, scale_covariance: bool | None = None,
                    start: str = 'given', max_condition: float = 1e6) -> SimilarityResult:
    """Estimate ``xi_W = k R xi_L + T`` from N >= 3 non-collinear correspondences.

    points_l, points_w : (N, 3), local and world coordinates (m).
    X0 : start (7,); default zeros with k = 1 (or Umeyama with ``start='umeyama'``).
    P : weight matrix (3N, 3N) or (N, 3, 3) per-point blocks; default identity.
    tol : the paper's threshold on |delta| (1e-5).
    scale_covariance : multiply the covariance by the variance factor (default: when P is
        not given).
    max_condition : ``(s1 / s2)^2`` of the centred local points above which the rotation
        about their main axis is refused as poorly determined (as core.registration).
    """
    pl = as_points(points_l, 'points_l')
    pw = as_points(points_w, 'points_w')
    if pl.shape != pw.shape:
        raise InputError('points_w', f'the shape of points_l {pl.shape}', pw.shape)
    n = pl.shape[0]
    if n < 3:
        raise DegenerateError(f'7-parameter similarity needs at least 3 points, got {n}')
    _, sv, Vt = np.linalg.svd(pl - pl.mean(0), full_matrices=False)
    if sv[1] < 1e-9 * max(sv[0], 1e-300):
        raise DegenerateError('7-parameter similarity: points are collinear')
    cond = float((sv[0] / sv[1]) ** 2)
    if cond > max_condition:
        raise PoorlyDetermined('7-parameter similarity',
                               describe_direction(Vt[0], 'rotation', 'local')
                               + ' (the points are nearly collinear along it)',
                               'add points off that line',
                               detail=f'condition {cond:.3g} > {max_condition:.3g}')
    if P is None:
        Pm = np.eye(3 * n)
    else:
        P = np.asarray(P, dtype=np.float64)
        if P.shape == (n, 3, 3):
            Pm = np.zeros((3 * n, 3 * n))
            for i in range(n):
                Pm[3 * i:3 * i + 3, 3 * i:3 * i + 3] = P[i]
        elif P.shape == (3 * n, 3 * n):
            Pm = P
        else:
            raise InputError('P', f'({3 * n}, {3 * n}) or ({n}, 3, 3)', P.shape)
    if scale_covariance is None:
        scale_covariance = P is None
    if X0 is not None:
        X = np.asarray(X0, dtype=np.float64).reshape(7).copy()
    elif start == 'umeyama':
        s, R, t = umeyama(pl, pw, with_scale=True)
        X = np.r_[t, chen_angles(R), s]
    else:
        X = np.array([0, 0, 0, 0, 0, 0, 1.0])
    guards = {'gauss_newton_fallback': 0, 'backtracking': 0}

    def cost(X):
        v = (chen_model(X, pl)[0] - pw).reshape(-1)
        return float(v @ Pm @ v)

    c = cost(X)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (reported)
        f, B, W = chen_model(X, pl)
        l = (pw - f).reshape(-1)
        Bm = B.reshape(3 * n, 7)
        N = Bm.T @ Pm @ Bm
        lP = (l @ Pm).reshape(n, 3)
        H = N - np.einsum('nk,nkij->ij', lP, W)  # B^T P B - [l^T P][W]
        rhs = Bm.T @ Pm @ l
        try:
            np.linalg.cholesky(H)
            delta = np.linalg.solve(H, rhs)
        except np.linalg.LinAlgError:
            guards['gauss_newton_fallback'] += 1
            delta = np.linalg.lstsq(N, rhs, rcond=None)[0]
        step = 1.0
        while True:
            Xn = X + step * delta
            # the scale stays positive: k < 0 is the reflected (improper) solution
            c_new = cost(Xn) if Xn[6] > 0 else np.inf
            if c_new <= c or step < 1e-8:
                break
            step *= 0.5
            guards['backtracking'] += 1
        X = X + step * delta
        c = c_new
        if np.linalg.norm(step * delta) < tol:
            break
    else:
        raise ConvergenceError(f'7-parameter similarity did not converge in {max_iter} '
                               f'iterations (last |delta| {np.linalg.norm(delta):.3g})')
    # polish (the paper's threshold 1e-5 is loose for metres): Newton steps converge
    # quadratically, two more cost nothing
    for _ in range(3):
        f, B, W = chen_model(X, pl)
        l = (pw - f).reshape(-1)
        Bm = B.reshape(3 * n, 7)
        N = Bm.T @ Pm @ Bm
        H = N - np.einsum('nk,nkij->ij', (l @ Pm).reshape(n, 3), W)
        try:
            np.linalg.cholesky(H)
            X = X + np.linalg.solve(H, Bm.T @ Pm @ l)
        except np.linalg.LinAlgError:
            break
    f, B, _ = chen_model(X, pl)
    v = (f - pw).reshape(-1)
    Bm = B.reshape(3 * n, 7)
    N = Bm.T @ Pm @ Bm
    dof = 3 * n - 7
    s0 = float(v @ Pm @ v) / dof if dof > 0 else float('nan')
    cov = np.linalg.inv(N) * (s0 if scale_covariance and dof > 0 else 1.0)
    X[3:6] = (X[3:6] + np.pi) % (2 * np.pi) - np.pi
    R = chen_rotation(*X[3:6])
    return SimilarityResult(X=X, scale=float(X[6]), R=R, t=X[:3].copy(),
                            cov=0.5 * (cov + cov.T), sigma0_sq=s0,
                            residuals=(f - pw), iterations=it, safeguards=guards)
