"""Closed-form point-set registration.

``umeyama`` is the least-squares rigid or similarity transform between corresponding
point sets (Umeyama 1991).  Extended by the calibration work (Horn's quaternion method,
covariance-weighted versions).
"""
from __future__ import annotations

import numpy as np

from lsmetro_ros.core.se3 import as_points, make_transform
from lsmetro_ros.errors import DegenerateError, InputError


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
    w = w / w.sum()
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
