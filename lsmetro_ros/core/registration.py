"""Closed-form point-set registration.

``umeyama`` is the least-squares rigid or similarity transform between corresponding
point sets (Umeyama 1991); ``horn`` the quaternion form (Horn 1987) as a cross-check;
``weighted_rigid`` the maximum-likelihood rigid transform for a full 3x3 covariance per
point in both frames (Gauss-Newton on SE(3)) with the 6x6 covariance of the estimate;
``registration_normal_matrix`` the Fisher information (its inverse at the truth is the CRLB).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from lsmetro_ros.core.observability import describe_direction
from lsmetro_ros.core.se3 import as_points, boxplus, make_transform
from lsmetro_ros.errors import DegenerateError, InputError, PoorlyDetermined


def _gate(points_b, points_a, weights):
    """The shared input gate: (N, 3) points in both frames, N >= 3, weights summing to 1."""
    pb = as_points(points_b, 'points_b')
    pa = as_points(points_a, 'points_a')
    if pb.shape != pa.shape:
        raise InputError('points_a', f'the shape of points_b {pb.shape}', pa.shape)
    n = pb.shape[0]
    if n < 3:
        raise DegenerateError(f'registration needs at least 3 common points, got {n}')
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64).reshape(n)
    if np.any(w < 0) or w.sum() <= 0:
        raise InputError('weights', 'non-negative weights with a positive sum', w)
    return pb, pa, w / w.sum()


def umeyama(points_b, points_a, *, with_scale: bool = False, weights=None):
    """Find ``(s, R, t)`` minimising ``sum w_i |points_a_i - (s R points_b_i + t)|^2``.

    Parameters
    ----------
    points_b : (N, 3) source points in frame b (metres).
    points_a : (N, 3) the same points in frame a.
    with_scale : estimate a scale (7-parameter similarity) instead of fixing s = 1.
    weights : optional (N,) non-negative scalar weights.

    Returns
    -------
    s : float, R : (3, 3), t : (3,) with ``p_a = s R p_b + t``; ``T_a_b`` is
    ``make_transform(R, t)`` when ``s == 1``.

    Raises ``DegenerateError`` when fewer than 3 points or the points are collinear.
    """
    pb, pa, w = _gate(points_b, points_a, weights)
    mb = w @ pb
    ma = w @ pa
    qb = pb - mb
    qa = pa - ma
    C = (qa * w[:, None]).T @ qb  # cross-covariance a-b
    U, S, Vt = np.linalg.svd(C)
    sv_b = np.linalg.svd(qb * np.sqrt(w)[:, None], compute_uv=False)
    if sv_b[1] < 1e-9 * max(sv_b[0], 1e-300):
        raise DegenerateError('registration points are collinear (rotation undetermined)')
    D = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[2, 2] = -1.0
    R = U @ D @ Vt
    if with_scale:
        var_b = np.sum(w * np.sum(qb * qb, axis=1))
        s = float(np.trace(np.diag(S) @ D) / var_b)
    else:
        s = 1.0
    t = ma - s * R @ mb
    return s, R, t


def rigid_transform(points_b, points_a, *, weights=None) -> np.ndarray:
    """``T_a_b`` (4x4) by :func:`umeyama` without scale."""
    _, R, t = umeyama(points_b, points_a, weights=weights)
    return make_transform(R, t)


def horn(points_b, points_a, *, with_scale: bool = False, weights=None):
    """Horn's closed-form quaternion method (1987); same contract as :func:`umeyama`.

    The rotation is the eigenvector of the largest eigenvalue of Horn's symmetric 4x4
    matrix built from the weighted cross-covariance; a cross-check of the SVD solution.
    The scale (``with_scale``) is the symmetric-free form ``sum w q_a.R q_b / sum w |q_b|^2``
    that makes it identical to Umeyama's.
    """
    pb, pa, w = _gate(points_b, points_a, weights)
    mb, ma = w @ pb, w @ pa
    qb, qa = pb - mb, pa - ma
    sv_b = np.linalg.svd(qb * np.sqrt(w)[:, None], compute_uv=False)
    if sv_b[1] < 1e-9 * max(sv_b[0], 1e-300):
        raise DegenerateError('registration points are collinear (rotation undetermined)')
    S = (qb * w[:, None]).T @ qa  # S[i, j] = sum w qb_i qa_j
    Sxx, Sxy, Sxz = S[0]
    Syx, Syy, Syz = S[1]
    Szx, Szy, Szz = S[2]
    N = np.array([
        [Sxx + Syy + Szz, Syz - Szy, Szx - Sxz, Sxy - Syx],
        [Syz - Szy, Sxx - Syy - Szz, Sxy + Syx, Szx + Sxz],
        [Szx - Sxz, Sxy + Syx, -Sxx + Syy - Szz, Syz + Szy],
        [Sxy - Syx, Szx + Sxz, Syz + Szy, -Sxx - Syy + Szz]])
    _ev, evec = np.linalg.eigh(N)
    q0, qx, qy, qz = evec[:, -1]  # scalar first (Horn)
    R = Rotation.from_quat([qx, qy, qz, q0]).as_matrix()
    if with_scale:
        s = float(np.sum(w * np.sum(qa * (qb @ R.T), axis=1)) / np.sum(w * np.sum(qb * qb, 1)))
    else:
        s = 1.0
    t = ma - s * R @ mb
    return s, R, t


@dataclass
class Registration:
    """A weighted rigid registration ``T_a_b`` with its uncertainty.

    T_a_b : (4, 4); cov : (6, 6) REP 103 order, perturbation in frame a (m, rad), first-order,
    from the given point covariances (not scaled by the variance factor).
    chi2 : sum of squared Mahalanobis residuals; dof : 3N - 6;
    variance_factor : chi2 / dof; residuals_a : (N, 3) p_a - T_a_b p_b;
    condition : ``(s1 / s2)^2`` of the singular values of the centred points in frame b
    (large = nearly collinear, rotation about their axis poorly determined).
    """

    T_a_b: np.ndarray
    cov: np.ndarray
    chi2: float
    dof: int
    variance_factor: float
    residuals_a: np.ndarray
    condition: float
    iterations: int = 0


def _point_covs(cov, n, name):
    if cov is None:
        return np.zeros((n, 3, 3))
    C = np.asarray(cov, dtype=np.float64)
    if C.shape == (3, 3):
        C = np.broadcast_to(C, (n, 3, 3)).copy()
    if C.shape != (n, 3, 3):
        raise InputError(name, f'a (3, 3) or ({n}, 3, 3) covariance', C.shape)
    if not np.all(np.isfinite(C)):
        raise InputError(name, 'finite values', 'NaN or infinity')
    return C


def registration_normal_matrix(T_a_b, points_b, cov_a=None, cov_b=None):
    """The 6x6 information matrix of ``T_a_b`` from N correspondences (Fisher information).

    Each residual ``r_i = p_a,i - T_a_b p_b,i`` has covariance ``C_a,i + R C_b,i R^T``;
    its Jacobian w.r.t. the parent-frame perturbation is ``[-I, [R p_b,i]x]``.
    Evaluated at the true ``T_a_b`` this is the inverse of the Cramer-Rao bound.
    """
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    pb = as_points(points_b, 'points_b')
    n = pb.shape[0]
    Ca, Cb = _point_covs(cov_a, n, 'cov_a'), _point_covs(cov_b, n, 'cov_b')
    R = T_a_b[:3, :3]
    Ci = Ca + R @ Cb @ R.T
    W = np.linalg.inv(Ci)
    J = registration_jacobian(T_a_b, pb)
    return np.einsum('nki,nkl,nlj->ij', J, W, J)


def registration_jacobian(T_a_b, points_b) -> np.ndarray:
    """(N, 3, 6) Jacobian of ``p_a - T_a_b p_b`` w.r.t. the parent-frame perturbation."""
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    rp = np.asarray(points_b, dtype=np.float64) @ T_a_b[:3, :3].T
    n = rp.shape[0]
    J = np.zeros((n, 3, 6))
    J[:, :, :3] = -np.eye(3)
    # d(-(exp(dth) R p)) = -dth x Rp = [Rp]x dth
    J[:, 0, 4], J[:, 0, 5] = -rp[:, 2], rp[:, 1]
    J[:, 1, 3], J[:, 1, 5] = rp[:, 2], -rp[:, 0]
    J[:, 2, 3], J[:, 2, 4] = -rp[:, 1], rp[:, 0]
    return J


def weighted_rigid(points_b, points_a, *, cov_b=None, cov_a=None, T0=None, max_iter: int = 20,
                   tol: float = 1e-12, max_condition: float = 1e6) -> Registration:
    """Rigid ``T_a_b`` minimising ``sum r_i^T (C_a,i + R C_b,i R^T)^-1 r_i`` (errors in both).

    points_b, points_a : (N, 3) corresponding points (m) in frames b and a.
    cov_b, cov_a : (N, 3, 3) or (3, 3) point covariances (m^2); at least one must be given.
    T0 : start (default: Umeyama with weights 1 / trace of the covariances).

    Gauss-Newton on SE(3) with the weights re-evaluated at each rotation (first-order
    errors-in-variables).  Raises DegenerateError for collinear points or a condition (see
    :class:`Registration`) above ``max_condition``.
    """
    pb = as_points(points_b, 'points_b')
    pa = as_points(points_a, 'points_a')
    if pb.shape != pa.shape:
        raise InputError('points_a', f'the shape of points_b {pb.shape}', pa.shape)
    n = pb.shape[0]
    if cov_a is None and cov_b is None:
        raise InputError('cov_a', 'a covariance for points_a or points_b', None)
    Ca, Cb = _point_covs(cov_a, n, 'cov_a'), _point_covs(cov_b, n, 'cov_b')
    if T0 is None:
        tr = np.trace(Ca, axis1=1, axis2=2) + np.trace(Cb, axis1=1, axis2=2)
        T = rigid_transform(pb, pa, weights=1.0 / np.maximum(tr, 1e-300))
    else:
        T = np.asarray(T0, dtype=np.float64).copy()
        umeyama(pb, pa)  # the collinearity / count gate
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (reported)
        R = T[:3, :3]
        W = np.linalg.inv(Ca + R @ Cb @ R.T)
        r = pa - (pb @ R.T + T[:3, 3])
        J = registration_jacobian(T, pb)
        H = np.einsum('nki,nkl,nlj->ij', J, W, J)
        g = np.einsum('nki,nkl,nl->i', J, W, r)
        delta = -np.linalg.solve(H, g)
        T = boxplus(T, delta)
        if np.linalg.norm(delta[:3]) < tol and np.linalg.norm(delta[3:]) < tol:
            break
    R = T[:3, :3]
    W = np.linalg.inv(Ca + R @ Cb @ R.T)
    r = pa - (pb @ R.T + T[:3, 3])
    H = registration_normal_matrix(T, pb, Ca, Cb)
    # geometric condition: the rotation about the points' main axis is undetermined as they
    # become collinear (weights' anisotropy is not a defect, so it is not counted)
    _, sv, Vt = np.linalg.svd(pb - pb.mean(0), full_matrices=False)
    cond = float((sv[0] / max(sv[1], 1e-300)) ** 2)
    if cond > max_condition:
        raise PoorlyDetermined('registration', describe_direction(Vt[0], 'rotation', 'b')
                               + ' (the points are nearly collinear along it)',
                               'add points off that line',
                               detail=f'condition {cond:.3g} > {max_condition:.3g}')
    cov = np.linalg.inv(H)
    chi2 = float(np.einsum('ni,nij,nj->', r, W, r))
    dof = 3 * n - 6
    return Registration(T_a_b=T, cov=0.5 * (cov + cov.T), chi2=chi2, dof=dof,
                        variance_factor=chi2 / dof if dof > 0 else float('nan'),
                        residuals_a=r, condition=cond, iterations=it)


def registration_covariance(T_a_b, points_b, *, cov_b=None, cov_a=None) -> np.ndarray:
    """6x6 covariance (REP 103, frame a perturbation) of a registration ``T_a_b`` estimated
    from N correspondences with the given point covariances: the inverse normal matrix.

    For an unweighted estimator (Umeyama) with unequal covariances this is the covariance
    of the *optimal* (weighted) one, i.e. a lower bound.
    """
    return np.linalg.inv(registration_normal_matrix(T_a_b, points_b, cov_a, cov_b))
