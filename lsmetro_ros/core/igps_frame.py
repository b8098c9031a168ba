"""The i5IS sensor frame (``ics``) from 3 or 4 receiver points (iGPS paper §2.2, Fig. 5-6).

Three points A, B, C (Fig. 5): origin A, z the normal of plane ABC (``(B-A) x (C-A)``),
x along AB, y = z x x (right-handed).

Four points A, B, C, D (Fig. 6): v1 = D - C, v2 = B - A; the origin is the midpoint of the
shortest segment between the lines AB and CD, z points along that segment (from line AB
to line CD), x along v1, y = z x x.

Both return ``T_igps_ics`` (4x4): the pose of the sensor frame in the frame the points are
given in (p_igps = T_igps_ics @ p_ics).  :func:`sensor_frame_covariance` propagates the
receivers' 3x3 covariances to the 6x6 covariance of that pose (REP 103, parent-frame
perturbation), with a central-difference Jacobian of the construction.
"""
from __future__ import annotations

import numpy as np

from lsmetro_ros.core.se3 import as_points, boxminus, make_transform
from lsmetro_ros.errors import DegenerateError, InputError

__all__ = ['frame_from_3_points', 'frame_from_4_points', 'sensor_frame',
           'sensor_frame_covariance']


def frame_from_3_points(A, B, C, *, min_angle_deg: float = 5.0) -> np.ndarray:
    """``T_igps_ics`` from three receiver points (3,) each, metres."""
    A, B, C = (np.asarray(v, dtype=np.float64).reshape(3) for v in (A, B, C))
    ab, ac = B - A, C - A
    if np.linalg.norm(ab) < 1e-9 or np.linalg.norm(ac) < 1e-9:
        raise DegenerateError('sensor frame: coincident points')
    z = np.cross(ab, ac)
    s = np.linalg.norm(z) / (np.linalg.norm(ab) * np.linalg.norm(ac))
    if s < np.sin(np.radians(min_angle_deg)):
        raise DegenerateError(f'sensor frame: points A, B, C are collinear '
                              f'(angle {np.degrees(np.arcsin(min(float(s), 1.0))):.3g} deg)')
    z /= np.linalg.norm(z)
    x = ab / np.linalg.norm(ab)
    y = np.cross(z, x)
    return make_transform(np.stack([x, y, z], axis=1), A)


def frame_from_4_points(A, B, C, D, *, min_angle_deg: float = 5.0,
                        min_separation: float = 1e-6) -> np.ndarray:
    """``T_igps_ics`` from four receiver points (3,) each, metres (two i5IS sensors)."""
    A, B, C, D = (np.asarray(v, dtype=np.float64).reshape(3) for v in (A, B, C, D))
    v1, v2 = D - C, B - A
    n1, n2 = np.linalg.norm(v1), np.linalg.norm(v2)
    if n1 < 1e-9 or n2 < 1e-9:
        raise DegenerateError('sensor frame: coincident points')
    cr = np.cross(v2, v1)
    s = np.linalg.norm(cr) / (n1 * n2)
    if s < np.sin(np.radians(min_angle_deg)):
        raise DegenerateError(f'sensor frame: lines AB and CD are parallel '
                              f'(angle {np.degrees(np.arcsin(min(float(s), 1.0))):.3g} deg)')
    # closest points P = A + a v2 (line AB), Q = C + c v1 (line CD)
    w0 = A - C
    M = np.array([[v2 @ v2, -(v2 @ v1)], [v2 @ v1, -(v1 @ v1)]])
    rhs = -np.array([v2 @ w0, v1 @ w0])
    a, c = np.linalg.solve(M, rhs)
    P, Q = A + a * v2, C + c * v1
    seg = Q - P
    if np.linalg.norm(seg) < min_separation:
        raise DegenerateError('sensor frame: lines AB and CD intersect (z undefined)')
    z = seg / np.linalg.norm(seg)
    x = v1 - (v1 @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_transform(np.stack([x, y, z], axis=1), 0.5 * (P + Q))


def sensor_frame(points, *, method: int | None = None) -> np.ndarray:
    """``T_igps_ics`` from (3, 3) or (4, 3) points (rows A, B, C[, D]); ``method`` 3 or 4
    (default: the number of rows; with 4 rows and method 3, A, B, C are used)."""
    p = as_points(points, 'points')
    m = method if method is not None else p.shape[0]
    if m not in (3, 4) or p.shape[0] < m:
        raise InputError('points', f'at least {m} rows for the {m}-point method', p.shape)
    return frame_from_3_points(*p[:3]) if m == 3 else frame_from_4_points(*p[:4])


def sensor_frame_covariance(points, cov_points, *, method: int | None = None,
                            h: float = 1e-7) -> np.ndarray:
    """6x6 covariance of :func:`sensor_frame` from the points' (K, 3, 3) covariances."""
    p = as_points(points, 'points')
    C = np.asarray(cov_points, dtype=np.float64)
    if C.shape != (p.shape[0], 3, 3):
        raise InputError('cov_points', f'shape ({p.shape[0]}, 3, 3)', C.shape)
    T0 = sensor_frame(p, method=method)
    k = p.shape[0]
    J = np.zeros((6, 3 * k))
    for i in range(3 * k):
        d = np.zeros(3 * k)
        d[i] = h
        Tp = sensor_frame(p + d.reshape(k, 3), method=method)
        Tm = sensor_frame(p - d.reshape(k, 3), method=method)
        J[:, i] = (boxminus(Tp, T0) - boxminus(Tm, T0)) / (2 * h)
    Cb = np.zeros((3 * k, 3 * k))
    for i in range(k):
        Cb[3 * i:3 * i + 3, 3 * i:3 * i + 3] = C[i]
    cov = J @ Cb @ J.T
    return 0.5 * (cov + cov.T)
