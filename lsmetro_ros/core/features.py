"""Key local features: the centre of a circular hole in a plane patch (RLSHS §5.5).

:func:`fit_hole` takes the scan of a plane patch with one circular hole (points in the
scanner frame, metres), fits the plane (RANSAC then total least squares), projects the
points into it, finds the hole as the largest empty circle, takes the points on its edge
(a ring about two spacings wide, re-selected around the fitted circle until it repeats) and
fits the circle by geometric least squares.  The centre comes back in 3D with its 3x3
covariance (in-plane from the circle fit, along the normal from the plane fit).

The edge of a sampled hole is the ring of the points nearest to it; the ring's circle lies
half the ring's width outside the hole's edge (``fit_hole`` reports the edge's radius, the
fitted one less that; ``fit_holes`` the boundary ring's, about ``h/2`` outside with a sample
spacing ``h``), and the centre is not biased (by symmetry).  The edge
error is the grid's quantization, not white noise; the circle fit's a-posteriori covariance
still matches the centre's scatter (for a ring ``2h`` wide it is ``h^3 / (6 pi r)`` per axis,
an edge error uniform over one spacing and correlated over ``2h``; docs/calibration.md has
the Monte Carlo check and where it under-states: ``r / h`` of 100 and more, in-plane noise of
0.3 ``h``).

:func:`fit_holes` finds every hole of a patch from its boundary instead: the points whose
neighbours leave an angular gap are boundary points; those near the outline of the scan
(the field of view's border, which is no hole) are dropped; the rest fall into one
connected ring per hole, and each ring gets the geometric circle fit.  A hole that the
field of view cuts keeps the arc that was seen (its covariance says how well that arc
fixes the centre), where an empty-circle search would have been pulled off by the cut.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lsmetro_ros.core.se3 import as_points
from lsmetro_ros.errors import DegenerateError, InputError, PoorlyDetermined

__all__ = ['HoleFit', 'fit_plane', 'fit_circle_2d', 'fit_hole', 'fit_holes']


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
        raise PoorlyDetermined('circle fit', 'the centre across the arc (edge points on a '
                               'short arc)', 'scan more of the hole edge',
                               detail=f'condition {np.linalg.cond(H):.3g} > 1e10')
    s0 = float(e @ e) / max(n - npar, 1)
    cov = s0 * np.linalg.inv(H)
    return c, float(r), cov[:2, :2], float(np.sqrt(np.mean(e * e)))


def fit_hole(points, *, nominal_radius: float | None = None, plane_threshold: float = 1e-4,
             edge_width: float | None = None, min_edge_points: int = 12,
             max_passes: int = 30, seed: int = 0) -> HoleFit:
    """Centre of the circular hole in a scanned plane patch (N, 3), metres.

    nominal_radius : expected hole radius (m); if given, a hole more than 30 % off is
        refused (the circle radius stays free in the fit).
    plane_threshold : RANSAC plane inlier distance (m).
    edge_width : width (m) of the ring of edge points beyond the hole's edge; default
        twice the median sample spacing.
    max_passes : at most this many re-selections of the ring around the fitted circle (it
        stops when the selection repeats: 3-9, median 5, on a 3 mm hole sampled at 0.1 mm).
    """
    from scipy.spatial import ConvexHull

    if int(max_passes) < 1:
        raise InputError('max_passes', 'a positive integer', max_passes)

    m, nrm, prms, var_n, B, uv, tree, spacing = _plane_patch(
        points, plane_threshold=plane_threshold, seed=seed)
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
    # re-select the ring around the fitted circle until the selection stops changing: a
    # ring taken around a centre that is off by d pulls the next fit only about d / 2
    # back, so a fixed number of passes leaves the centre biased towards the first guess
    sel = None
    for _ in range(max_passes):
        d1 = np.linalg.norm(uv - c2, axis=1)
        new = d1 < r2 + 0.5 * width
        if sel is not None and np.array_equal(new, sel):
            break
        sel = new
        if np.count_nonzero(sel) < min_edge_points:
            raise DegenerateError(f'hole fit: too few edge points ({np.count_nonzero(sel)} '
                                  f'< {min_edge_points})')
        c2, r2, cov2, rms = fit_circle_2d(uv[sel])
    edge = uv[sel]
    # the ring fills [R, r2 + width / 2) from the hole's edge R out, so its mid-line r2 lies
    # half a ring width outside the edge
    r2 -= 0.5 * width
    if nominal_radius is not None and abs(r2 - nominal_radius) > 0.3 * nominal_radius:
        raise DegenerateError(f'hole fit: radius {r2 * 1e3:.3f} mm far from nominal '
                              f'{nominal_radius * 1e3:.3f} mm')
    centre = m + B @ c2
    cov = B @ cov2 @ B.T + var_n * np.outer(nrm, nrm)
    return HoleFit(centre=centre, normal=nrm, radius=r2, cov_centre=0.5 * (cov + cov.T),
                   n_edge=int(edge.shape[0]), rms=rms, plane_rms=prms)


def _plane_patch(points, *, plane_threshold: float, seed: int, min_plane_points: int = 0):
    """The plane of a scanned patch (RANSAC, then total least squares) and its points in
    an in-plane basis: ``(centroid, normal, plane rms, var along the normal, B (3, 2),
    uv (M, 2) m, KD-tree of uv, median sample spacing m)``."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    p = as_points(points, 'points')
    if p.shape[0] < 50:
        raise DegenerateError(f'hole fit: too few points ({p.shape[0]})')
    o3d.utility.random.seed(int(seed))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    _, inl = pcd.segment_plane(distance_threshold=plane_threshold, ransac_n=3,
                               num_iterations=300)
    pl = p[np.asarray(inl)]
    if pl.shape[0] < min_plane_points:
        raise DegenerateError(f'hole fit: too few plane points ({pl.shape[0]})')
    m, nrm, prms, var_n = fit_plane(pl)
    a = np.eye(3)[np.argmin(np.abs(nrm))]
    e1 = np.cross(nrm, a)
    e1 /= np.linalg.norm(e1)
    B = np.stack([e1, np.cross(nrm, e1)], axis=1)
    uv = (pl - m) @ B
    tree = cKDTree(uv)
    spacing = float(np.median(tree.query(uv, k=2)[0][:, 1]))
    return m, nrm, prms, var_n, B, uv, tree, spacing


def _boundary_mask(uv: np.ndarray, tree, *, k: int = 12, min_gap: float = np.pi / 2):
    """(N,) bool: points of a 2D sample whose k nearest neighbours leave an angular gap
    wider than ``min_gap`` (rad), i.e. points on an edge of the sampled region."""
    _, idx = tree.query(uv, k=k + 1)
    d = uv[idx[:, 1:]] - uv[:, None, :]
    ang = np.sort(np.arctan2(d[..., 1], d[..., 0]), axis=1)
    gaps = np.diff(np.concatenate([ang, ang[:, :1] + 2 * np.pi], axis=1), axis=1)
    return gaps.max(axis=1) > min_gap


def fit_holes(points, *, plane_threshold: float = 1e-4, min_radius: float | None = None,
              max_radius: float = 0.0135, min_edge_points: int = 12, min_arc_deg: float = 150.0,
              seed: int = 0) -> list[HoleFit]:
    """Every circular hole in a scanned plane patch (N, 3), metres, largest first.

    The plane as :func:`fit_hole`; the holes from the boundary points (module docstring).
    min_radius / max_radius : the accepted hole radii (m; default min: 3 sample spacings);
    min_arc_deg : the angular extent of the edge that must have been seen.
    Returns an empty list when the patch has no hole; raises ``DegenerateError`` when it is
    not a plane patch (too few points).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import ConvexHull, cKDTree

    m, nrm, prms, var_n, B, uv, tree, spacing = _plane_patch(
        points, plane_threshold=plane_threshold, seed=seed, min_plane_points=50)
    r_min = 3.0 * spacing if min_radius is None else float(min_radius)
    edge = _boundary_mask(uv, tree)
    hull = ConvexHull(uv)
    to_hull = -(uv @ hull.equations[:, :2].T + hull.equations[:, 2]).max(axis=1)
    cand = np.flatnonzero(edge & (to_hull > 3.0 * spacing))
    if cand.size < min_edge_points:
        return []
    pairs = cKDTree(uv[cand]).query_pairs(3.0 * spacing, output_type='ndarray')
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(cand.size, cand.size))
    n_comp, label = connected_components(graph, directed=False)
    out = []
    for c in range(n_comp):
        ring = uv[cand[label == c]]
        if ring.shape[0] < min_edge_points:
            continue
        try:
            c2, r2, cov2, rms = fit_circle_2d(ring)
        except DegenerateError:
            continue
        if not (r_min <= r2 <= max_radius) or rms > max(0.1 * r2, 2.0 * spacing):
            continue
        ang = np.sort(np.arctan2(ring[:, 1] - c2[1], ring[:, 0] - c2[0]))
        gaps = np.diff(np.concatenate([ang, ang[:1] + 2 * np.pi]))
        if np.degrees(2 * np.pi - gaps.max()) < min_arc_deg:
            continue
        # the hole must be empty: well inside the circle at most a few stray points (sparse
        # outliers that fall on the plane), not the 1 % of a sampled disc
        r_in = max(r2 - 2.0 * spacing, 0.0)
        inside = tree.query_ball_point(c2, r_in, return_length=True)
        if inside > 2 + 0.01 * np.pi * r_in ** 2 / spacing ** 2:
            continue
        cov = B @ cov2 @ B.T + var_n * np.outer(nrm, nrm)
        out.append(HoleFit(centre=m + B @ c2, normal=nrm, radius=r2,
                           cov_centre=0.5 * (cov + cov.T), n_edge=int(ring.shape[0]), rms=rms,
                           plane_rms=prms))
    return sorted(out, key=lambda h: -h.radius)
