"""Least-squares cylinder (bore) fit: axis, radius, roundness (numpy/scipy only).

The geometric residual of a point ``p`` is ``|(p - c) x a| - r`` (its distance to the axis
through ``c`` with unit direction ``a``, minus the radius).  Five parameters in a frame whose
z is the starting axis: ``c = (cx, cy, 0)``, ``a ~ (ax, ay, 1)``, ``r``; Gauss-Newton
(scipy ``least_squares``), then points beyond ``n_sigma`` robust sigmas are dropped and the
fit repeated (outliers of the scanner, points of neighbouring surfaces).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lsmetro_ros.errors import DegenerateError

__all__ = ['CylinderFit', 'fit_cylinder']


@dataclass
class CylinderFit:
    """``centre`` (3,) a point of the axis (m), ``axis`` (3,) unit, ``radius`` m,
    ``sigma_radius`` m (from the residual scatter), ``rms`` m, ``roundness`` (max - min radial
    residual of the inliers, m), ``n_inliers``, ``inliers`` (N,) bool, ``residuals`` (N,) m."""

    centre: np.ndarray
    axis: np.ndarray
    radius: float
    sigma_radius: float
    rms: float
    roundness: float
    n_inliers: int
    inliers: np.ndarray
    residuals: np.ndarray

    @property
    def diameter(self) -> float:
        """Twice the fitted radius (m)."""
        return 2.0 * self.radius


def _frame(axis0) -> np.ndarray:
    """A rotation whose third column is the unit ``axis0``."""
    n = np.asarray(axis0, dtype=np.float64).reshape(3)
    n = n / np.linalg.norm(n)
    h = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    ex = h - (h @ n) * n
    ex /= np.linalg.norm(ex)
    return np.column_stack([ex, np.cross(n, ex), n])


def fit_cylinder(points, *, axis0, centre0, radius0: float, n_sigma: float = 3.0,
                 rounds: int = 3) -> CylinderFit:
    """Fit a cylinder to ``points`` (N, 3) m from a start (``axis0`` (3,), ``centre0`` (3,)
    on the axis, ``radius0`` m: the nominal geometry).  Raises ``DegenerateError`` with fewer
    than 20 points or a failed fit."""
    from scipy.optimize import least_squares

    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f'points: expected (N, 3), got {p.shape}')
    if len(p) < 20:
        raise DegenerateError(f'cylinder fit: {len(p)} points (< 20)')
    R = _frame(axis0)
    q = (p - np.asarray(centre0, dtype=np.float64)) @ R    # start axis = local z
    x = np.array([0.0, 0.0, 0.0, 0.0, float(radius0)])

    def resid(x, q):
        a = np.array([x[2], x[3], 1.0])
        a = a / np.linalg.norm(a)
        d = q - np.array([x[0], x[1], 0.0])
        return np.linalg.norm(np.cross(d, a), axis=1) - x[4]

    keep = np.ones(len(q), dtype=bool)
    for _ in range(rounds):
        sol = least_squares(resid, x, args=(q[keep],), method='lm')
        if not sol.success and sol.status <= 0:
            raise DegenerateError(f'cylinder fit failed: {sol.message}')
        x = sol.x
        r_all = resid(x, q)
        s = 1.4826 * np.median(np.abs(r_all[keep] - np.median(r_all[keep])))
        new = np.abs(r_all) <= n_sigma * max(s, 1e-9)
        if new.sum() < 20:
            raise DegenerateError('cylinder fit: fewer than 20 inliers')
        if np.array_equal(new, keep):
            break
        keep = new
    r_all = resid(x, q)
    rin = r_all[keep]
    J = np.asarray(sol.jac)     # dense: least_squares with its default 2-point jac
    sig = float(np.sqrt(np.sum(rin ** 2) / max(len(rin) - 5, 1)))
    try:
        cov = np.linalg.inv(J.T @ J) * sig ** 2
        sr = float(np.sqrt(cov[4, 4]))
    except np.linalg.LinAlgError:
        sr = float('nan')
    a = R @ (np.array([x[2], x[3], 1.0]) / np.linalg.norm([x[2], x[3], 1.0]))
    c = np.asarray(centre0, dtype=np.float64) + R @ np.array([x[0], x[1], 0.0])
    return CylinderFit(c, a, float(x[4]), sr, float(np.sqrt(np.mean(rin ** 2))),
                       float(rin.max() - rin.min()), int(keep.sum()), keep, r_all)
