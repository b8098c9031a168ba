"""Hand-eye calibration: ``A_j X = B_j`` and ``A_j X = Y B_j`` (iGPS paper eq. 1-3, 9, 12).

* :func:`solve_axb` -- X from pose pairs ``A_j X = B_j`` (each pair gives X; weighted mean on
  SE(3) with covariance).  The point form of eq. 1-2/9 is a registration
  (``core.registration.weighted_rigid``).
* :func:`shah_axyb` -- Shah's closed form (2013) for ``A_j X = Y B_j``: the rotations from
  the null vector of the Kronecker system ``(I (x) R_A) vec R_X - (R_B^T (x) I) vec R_Y = 0``,
  then the translations by linear least squares.
* :func:`refine_axyb` -- the joint weighted refinement of X and Y on SE(3) x SE(3): residual
  ``r_j = boxminus(A_j X B_j^-1, Y)`` weighted by its covariance propagated from those of
  A_j and B_j; Gauss-Newton with analytic Jacobians; 12x12 covariance of (X, Y).
* :func:`solve_axyb` -- both, with the observability gate: fewer than 3 pairs raise
  DegenerateError; relative rotations about one axis only (X and Y then not determined), or
  too small to fix the translations (the information matrix's condition, correlation form,
  above ``max_information_condition``), raise PoorlyDetermined naming the direction.

Poses are 4x4 arrays (N, 4, 4); covariances 6x6 (REP 103 order, parent-frame perturbation,
see core/se3.py).  In the iGPS set-up (eq. 3): ``A_j = T_igps_ics(j)`` (i5IS sensor frame),
``X = T_ics_scanner``, ``Y = T_igps_board`` and ``B_j = T_board_scanner(j)`` (the inverse of
the board frame seen by the scanner): ``T_igps_ics T_ics_scanner = T_igps_board T_board_scanner``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lsmetro_ros.core.lsq import NotConverged, so3_left_jac_inv, solve
from lsmetro_ros.core.observability import observability
from lsmetro_ros.core.se3 import (
    _compose_jacobians,
    boxminus,
    boxplus,
    invert,
    invert_covariance,
    log_so3,
    make_transform,
    skew,
)
from lsmetro_ros.errors import DegenerateError, InputError, PoorlyDetermined

__all__ = ['HandEye', 'solve_axb', 'shah_axyb', 'refine_axyb', 'solve_axyb', 'so3_left_jac_inv',
           'axyb_residual_jacobians']


@dataclass
class HandEye:
    """Result of a hand-eye solve.

    X, Y : (4, 4) (Y is None for AX=B).
    cov : (6, 6) of X or (12, 12) of (X, Y) (REP 103 blocks, parent-frame perturbations).
    chi2, dof, variance_factor : weighted residual statistics (nan without covariances).
    condition : the gate's measure (ratio of the largest to the second-smallest singular
        value of Shah's rotation system; large = rotations nearly about one axis).
    residuals : (N, 6) per pair, [m, rad].
    """

    X: np.ndarray
    Y: np.ndarray | None
    cov: np.ndarray
    chi2: float
    dof: int
    variance_factor: float
    condition: float
    residuals: np.ndarray
    iterations: int = 0


def _poses(A, name):
    A = np.asarray(A, dtype=np.float64)
    if A.ndim != 3 or A.shape[1:] != (4, 4):
        raise InputError(name, 'an (N, 4, 4) array of poses', A.shape)
    if not np.all(np.isfinite(A)):
        raise InputError(name, 'finite values', 'NaN or infinity')
    return A


def _covs(C, n, name):
    if C is None:
        return None
    C = np.asarray(C, dtype=np.float64)
    if C.shape == (6, 6):
        C = np.broadcast_to(C, (n, 6, 6)).copy()
    if C.shape != (n, 6, 6):
        raise InputError(name, f'a (6, 6) or ({n}, 6, 6) covariance', C.shape)
    return C


def _boxminus_jacobians(Z, Y):
    """d boxminus(Z, Y) / d(delta_Z) and / d(delta_Y) (6x6 each)."""
    phi = log_so3(Z[:3, :3] @ Y[:3, :3].T)
    Jz = np.eye(6)
    Jz[3:, 3:] = so3_left_jac_inv(phi)
    Jy = -np.eye(6)
    Jy[3:, 3:] = -so3_left_jac_inv(-phi)  # right Jacobian inverse
    return Jz, Jy


def axyb_residual_jacobians(A, X, B, Y):
    """Residual ``r = boxminus(A X B^-1, Y)`` (6,) and its Jacobians w.r.t. the
    perturbations of X, Y, A and B (6x6 each)."""
    Binv = invert(B)
    AX = A @ X
    Z = AX @ Binv
    r = boxminus(Z, Y)
    Jz, Jy = _boxminus_jacobians(Z, Y)
    J1_AX, J2_Binv = _compose_jacobians(AX, Binv)   # Z = AX * Binv
    J1_A, J2_X = _compose_jacobians(A, X)           # AX = A * X
    # d Binv / d delta_B  (invert_covariance's Jacobian)
    R, t = B[:3, :3], B[:3, 3]
    Jinv = np.zeros((6, 6))
    Jinv[:3, :3] = -R.T
    Jinv[:3, 3:] = -R.T @ skew(t)
    Jinv[3:, 3:] = -R.T
    JX = Jz @ J1_AX @ J2_X
    JA = Jz @ J1_AX @ J1_A
    JB = Jz @ J2_Binv @ Jinv
    return r, JX, Jy, JA, JB


def solve_axb(A, B, *, cov_A=None, cov_B=None) -> HandEye:
    """X from ``A_j X = B_j`` (N pairs): the weighted mean of ``X_j = A_j^-1 B_j`` on SE(3)."""
    A, B = _poses(A, 'A'), _poses(B, 'B')
    n = A.shape[0]
    if B.shape[0] != n:
        raise InputError('B', f'{n} poses like A', B.shape[0])
    if n < 1:
        raise DegenerateError('AX=B needs at least 1 pose pair')
    cA, cB = _covs(cov_A, n, 'cov_A'), _covs(cov_B, n, 'cov_B')
    Xs, Cs = [], []
    for j in range(n):
        Ainv, cAinv = invert_covariance(A[j], cA[j] if cA is not None else np.zeros((6, 6)))
        Xj = Ainv @ B[j]
        J1, J2 = _compose_jacobians(Ainv, B[j])
        C = J1 @ cAinv @ J1.T + (J2 @ cB[j] @ J2.T if cB is not None else 0)
        Xs.append(Xj)
        Cs.append(C + np.eye(6) * 1e-30)
    weighted = cA is not None or cB is not None
    Ls = [np.linalg.cholesky(C) if weighted else np.eye(6) for C in Cs]

    def residuals(X):   # r_j = boxminus(X_j, X), d r_j / d delta_X ~ -I (the mean's step)
        r = np.concatenate([np.linalg.solve(L, boxminus(Xj, X)) for Xj, L in
                            zip(Xs, Ls, strict=True)])
        return np.vstack([-np.linalg.inv(L) for L in Ls]), r, np.repeat(np.arange(n), 6)

    sol = solve(residuals, boxplus, Xs[0].copy(), max_iter=20, tol=1e-14,
                max_condition=np.inf, what='AX=B')
    X = sol.state
    res = np.array([boxminus(Xj, X) for Xj in Xs])
    if weighted:
        cov = sol.cov
        chi2 = sol.chi2
    else:
        s0 = float(np.sum(res ** 2)) / max(6 * (n - 1), 1)
        cov = sol.cov * s0
        chi2 = float('nan')
    dof = 6 * (n - 1)
    return HandEye(X=X, Y=None, cov=cov, chi2=chi2, dof=dof,
                   variance_factor=chi2 / dof if dof > 0 else float('nan'),
                   condition=1.0, residuals=res)


def shah_axyb(A, B, *, max_condition: float = 1e6):
    """Shah's closed-form ``(X, Y, condition)`` for ``A_j X = Y B_j``.

    Raises DegenerateError for fewer than 3 pairs or rotations sharing one axis (the
    Kronecker system then has a null space of dimension > 1: condition > max_condition).
    """
    A, B = _poses(A, 'A'), _poses(B, 'B')
    n = A.shape[0]
    if B.shape[0] != n:
        raise InputError('B', f'{n} poses like A', B.shape[0])
    if n < 3:
        raise DegenerateError(f'AX=YB needs at least 3 pose pairs, got {n} (too few poses)')
    I3 = np.eye(3)
    K = np.concatenate([np.hstack([np.kron(I3, A[j, :3, :3]), -np.kron(B[j, :3, :3].T, I3)])
                        for j in range(n)])
    _, s, Vt = np.linalg.svd(K)
    cond = float(s[0] / max(s[-2], 1e-300))
    if cond > max_condition:
        raise PoorlyDetermined('AX=YB', 'unobservable: the rotations share one axis (the '
                               'rotation about it and the translation along it)',
                               'vary the orientation about at least two axes',
                               detail=f'condition {cond:.3g} > {max_condition:.3g}')
    v = Vt[-1]
    Rx = v[:9].reshape(3, 3, order='F')
    Ry = v[9:].reshape(3, 3, order='F')
    dx = np.linalg.det(Rx)
    alpha = np.sign(dx) / abs(dx) ** (1.0 / 3.0)
    Rx, Ry = alpha * Rx, alpha * Ry

    def proj(M):
        U, _, Wt = np.linalg.svd(M)
        D = np.diag([1, 1, np.sign(np.linalg.det(U @ Wt))])
        return U @ D @ Wt

    Rx, Ry = proj(Rx), proj(Ry)
    M = np.concatenate([np.hstack([A[j, :3, :3], -I3]) for j in range(n)])
    rhs = np.concatenate([Ry @ B[j, :3, 3] - A[j, :3, 3] for j in range(n)])
    t = np.linalg.lstsq(M, rhs, rcond=None)[0]
    return make_transform(Rx, t[:3]), make_transform(Ry, t[3:]), cond


AXYB_LABELS = [f'{p} {k} {a}' for p in 'XY' for k, a in
           [('translation along', x) for x in 'xyz'] + [('rotation about', x) for x in 'xyz']]
_REMEDY = ('vary the orientation about at least two axes, with rotations of more than a few '
           'degrees between the poses')


def refine_axyb(A, B, X0, Y0, *, cov_A=None, cov_B=None, max_iter: int = 30,
                tol: float = 1e-13, max_condition: float = 1e5, condition: float = 1.0):
    """Joint weighted Gauss-Newton refinement of (X, Y) on SE(3) x SE(3).

    cov_A, cov_B : (N, 6, 6) or (6, 6) pose covariances; both None = unit weights (then the
    covariance is scaled by the a-posteriori variance factor).
    max_condition : of the information matrix's correlation form (well spread rotations give
    ~10, rotations of 2 deg ~7e3, of 0.5 deg ~1e5, about one axis ~1e11); above it
    PoorlyDetermined names the weakest direction.
    """
    A, B = _poses(A, 'A'), _poses(B, 'B')
    n = A.shape[0]
    cA, cB = _covs(cov_A, n, 'cov_A'), _covs(cov_B, n, 'cov_B')
    weighted = cA is not None or cB is not None

    def residuals(state):
        return _axyb_whitened(A, B, *state, cA, cB, weighted)

    def retract(state, d):
        return boxplus(state[0], d[:6]), boxplus(state[1], d[6:])

    try:
        sol = solve(residuals, retract, (np.array(X0, dtype=np.float64),
                                         np.array(Y0, dtype=np.float64)),
                    max_iter=max_iter, tol=tol, max_condition=np.inf, what='AX=YB')
    except DegenerateError:
        raise PoorlyDetermined('AX=YB', 'unobservable: singular normal matrix (the '
                               'rotations share one axis?)', _REMEDY) from None
    except NotConverged as e:   # a near-singular problem wanders: say so if it is
        observability(e.H, AXYB_LABELS, max_condition=max_condition, what='AX=YB',
                      remedy=_REMEDY)
        raise
    (X, Y), it, H, chi2 = sol.state, sol.iterations, sol.H, sol.chi2
    res = np.array([axyb_residual_jacobians(A[j], X, B[j], Y)[0] for j in range(n)])
    observability(H, AXYB_LABELS, max_condition=max_condition, what='AX=YB', remedy=_REMEDY)
    dof = 6 * n - 12
    cov = sol.cov
    if not weighted:
        cov = cov * chi2 / max(dof, 1)
    return HandEye(X=X, Y=Y, cov=0.5 * (cov + cov.T), chi2=chi2 if weighted else float('nan'),
                   dof=dof, variance_factor=chi2 / dof if weighted and dof > 0 else float('nan'),
                   condition=condition, residuals=res, iterations=it)


def _axyb_whitened(A, B, X, Y, cA, cB, weighted):
    """The engine's rows of AX=YB: (J (6N, 12), r (6N,), groups), each pair's residual
    whitened by its covariance propagated from those of A_j and B_j (unit without)."""
    Js, rs = [], []
    for j in range(A.shape[0]):
        r, JX, JY, JA, JB = axyb_residual_jacobians(A[j], X, B[j], Y)
        if weighted:
            C = np.eye(6) * 1e-30
            if cA is not None:
                C += JA @ cA[j] @ JA.T
            if cB is not None:
                C += JB @ cB[j] @ JB.T
            L = np.linalg.cholesky(C)
            rs.append(np.linalg.solve(L, r))
            Js.append(np.linalg.solve(L, np.hstack([JX, JY])))
        else:
            rs.append(r)
            Js.append(np.hstack([JX, JY]))
    return np.vstack(Js), np.concatenate(rs), np.repeat(np.arange(A.shape[0]), 6)


def solve_axyb(A, B, *, cov_A=None, cov_B=None, max_condition: float = 1e6,
               max_information_condition: float = 1e5) -> HandEye:
    """``A_j X = Y B_j``: Shah's closed form, then the joint weighted refinement (its
    information's condition gated by ``max_information_condition``, see
    :func:`refine_axyb`)."""
    X0, Y0, cond = shah_axyb(A, B, max_condition=max_condition)
    return refine_axyb(A, B, X0, Y0, cov_A=cov_A, cov_B=cov_B, condition=cond,
                       max_condition=max_information_condition)
