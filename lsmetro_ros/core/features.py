"""Key local features: the centre of a circular hole in a plane patch (RLSHS §5.5).

:func:`fit_hole` takes the scan of a plane patch with one circular hole (points in the
scanner frame, metres), fits the plane (RANSAC then total least squares), projects the
points into it, finds the hole as the largest empty circle, takes the points on its edge
and fits the circle by geometric least squares.  The centre comes back in 3D with its
3x3 covariance (in-plane from the circle fit, along the normal from the plane fit).

The edge of a sampled hole is the ring of the points nearest to it; with a sample spacing
``h`` its radius is biased by about ``+h/2`` but the centre is not (by symmetry).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lsmetro_ros.core.se3 import as_points
from lsmetro_ros.errors import DegenerateError, InputError

__all__ = ['HoleFit', 'fit_plane', 'fit_circle_2d', 'fit_hole']


@dataclass
class HoleFit:
    """A hole: centre (3,) m, unit normal (3,), radius m, cov_centre (3, 3) m^2, the number
    of edge points, their RMS circle residual (m) and the plane's RMS (m)."""

    centre: np.ndarray
    normal: np.ndarray
    radius: float
    cov_centre: np.ndarray
    n_edge: int
    rms: float
    plane_rms: float


def fit_plane(points):
    """Total-least-squares plane of (N, 3) points: (centroid (3,), unit normal (3,), rms m,
    cov of the centroid offset along the normal (m^2))."""
    p = as_points(points, 'points')
    if p.shape[0] < 3:
        raise DegenerateError(f'plane fit: too few points ({p.shape[0]})')
    m = p.mean(axis=0)
    _, sv, Vt = np.linalg.svd(p - m, full_matrices=False)
    if sv[1] < 1e-9 * sv[0]:
        raise DegenerateError('plane fit: points are collinear')
    n = Vt[2]
    rms = float(sv[2] / np.sqrt(p.shape[0]))
    return m, n, rms, rms ** 2 / p.shape[0]


def fit_circle_2d(uv, *, radius: float | None = None, max_iter: int = 50):
    """Geometric circle fit of (N, 2) points: (centre (2,), radius, cov (2, 2), rms)."""
    uv = np.asarray(uv, dtype=np.float64)
    n = uv.shape[0]
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise InputError('uv', 'an (N, 2) array', uv.shape)
    if n < 4:
        raise DegenerateError(f'circle fit: too few edge points ({n})')
    m = uv.mean(axis=0)
    q = uv - m
    A = np.c_[2 * q, np.ones(n)]
    sol, *_ = np.linalg.lstsq(A, np.sum(q * q, axis=1), rcond=None)
    c = sol[:2] + m
    r = float(np.sqrt(max(sol[2] + sol[:2] @ sol[:2], 0.0))) if radius is None else radius
    npar = 2 if radius is not None else 3
    for _ in range(max_iter):
        d = uv - c
        dist = np.linalg.norm(d, axis=1)
        e = dist - r
        J = np.c_[-d / dist[:, None], -np.ones(n)][:, :npar]
        step = np.linalg.lstsq(J, -e, rcond=None)[0]
        c = c + step[:2]
        if npar == 3:
            r = r + step[2]
        if np.linalg.norm(step) < 1e-13:
            break
    d = uv - c
    dist = np.linalg.norm(d, axis=1)
    e = dist - r
    J = np.c_[-d / dist[:, None], -np.ones(n)][:, :npar]
    H = J.T @ J
    if np.linalg.cond(H) > 1e10:
        raise DegenerateError('circle fit: centre undetermined (edge points on a short arc)')
    s0 = float(e @ e) / max(n - npar, 1)
    cov = s0 * np.linalg.inv(H)
    return c, float(r), cov[:2, :2], float(np.sqrt(np.mean(e * e)))


def fit_hole(points, *, nominal_radius: float | None = None, plane_threshold: float = 1e-4,
             edge_width: float | None = None, min_edge_points: int = 12,
             seed: int = 0) -> HoleFit:
    """Centre of the circular hole in a scanned plane patch (N, 3), metres.

    nominal_radius : expected hole radius (m); if given, a hole more than 30 % off is
        refused, and the circle radius stays free (the edge bias is reported in it).
    plane_threshold : RANSAC plane inlier distance (m).
    edge_width : ring width (m) beyond the empty circle taken as edge points; default
        twice the median sample spacing.
    """
    import open3d as o3d
    from scipy.spatial import ConvexHull, cKDTree

    p = as_points(points, 'points')
    if p.shape[0] < 50:
        raise DegenerateError(f'hole fit: too few points ({p.shape[0]})')
    o3d.utility.random.seed(int(seed))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    _, inl = pcd.segment_plane(distance_threshold=plane_threshold, ransac_n=3,
                               num_iterations=300)
    pl = p[np.asarray(inl)]
    m, nrm, prms, var_n = fit_plane(pl)
    # in-plane basis
    a = np.eye(3)[np.argmin(np.abs(nrm))]
    e1 = np.cross(nrm, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(nrm, e1)
    uv = (pl - m) @ np.stack([e1, e2], axis=1)
    tree = cKDTree(uv)
    spacing = float(np.median(tree.query(uv, k=2)[0][:, 1]))
    # largest empty circle inside the patch: grid search then local refinement
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    g = max(spacing, np.min(hi - lo) / 200.0)
    gu, gv = np.meshgrid(np.arange(lo[0], hi[0], g), np.arange(lo[1], hi[1], g))
    cand = np.c_[gu.ravel(), gv.ravel()]
    dist, _ = tree.query(cand)
    # exclude candidates whose empty circle reaches the patch border (its convex hull)
    hull = ConvexHull(uv)
    margin = -(cand @ hull.equations[:, :2].T + hull.equations[:, 2]).max(axis=1)
    dist = np.where(dist < margin - spacing, dist, 0.0)
    k = int(np.argmax(dist))
    c0, r_empty = cand[k], float(dist[k])
    if r_empty < 3 * spacing:
        raise DegenerateError('hole fit: no hole found in the plane patch')
    width = edge_width if edge_width is not None else 2.0 * spacing
    d0 = np.linalg.norm(uv - c0, axis=1)
    edge = uv[d0 < r_empty + width]
    c2, r2, cov2, rms = fit_circle_2d(edge)
    # second pass around the fitted circle
    d1 = np.linalg.norm(uv - c2, axis=1)
    edge = uv[d1 < (d1.min() + width)]
    if edge.shape[0] < min_edge_points:
        raise DegenerateError(f'hole fit: too few edge points ({edge.shape[0]} < '
                              f'{min_edge_points})')
    c2, r2, cov2, rms = fit_circle_2d(edge)
    if nominal_radius is not None and abs(r2 - nominal_radius) > 0.3 * nominal_radius:
        raise DegenerateError(f'hole fit: radius {r2 * 1e3:.3f} mm far from nominal '
                              f'{nominal_radius * 1e3:.3f} mm')
    B = np.stack([e1, e2], axis=1)
    centre = m + B @ c2
    cov = B @ cov2 @ B.T + var_n * np.outer(nrm, nrm)
    return HoleFit(centre=centre, normal=nrm, radius=r2, cov_centre=0.5 * (cov + cov.T),
                   n_edge=int(edge.shape[0]), rms=rms, plane_rms=prms)
