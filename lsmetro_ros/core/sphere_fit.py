"""Sphere centres from raw scans and probe points (RLSHS §3.2; iGPS paper eq. 4-5).

Two entry points:

* :func:`fit_sphere` -- geometric least squares on points that all lie on one sphere
  (algebraic start, Gauss-Newton on the orthogonal distance), with free or known radius,
  the probe-radius offset of an SMR (iGPS eq. 4: ``R_sphere + R_SMR``) and the centre's
  3x3 covariance.
* :func:`fit_spheres` -- the whole RLSHS §3.2 chain on a raw scan: voxel down-sampling,
  radius outlier removal, RANSAC removal of the dense background plane(s), Euclidean
  (DBSCAN) clustering into single spheres, RANSAC sphere per cluster, then the geometric
  refinement on the *full-resolution* points of the sphere's shell with iterative 3-sigma
  trimming.  open3d does the down-sampling, outlier removal, plane segmentation and
  clustering; the sphere steps are numpy.

All points are (N, 3) float arrays in metres, in the frame of the instrument that measured
them (e.g. ``points_scanner``); centres and covariances are in the same frame.

Covariance: with ``sigma`` (the per-point noise along the surface normal, m) the centre
covariance is ``sigma^2 (J^T J)^-1`` -- the Cramer-Rao bound of the model; without it the
a-posteriori variance factor ``sum(e^2) / (n - p)`` replaces ``sigma^2``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from lsmetro_ros.core.observability import describe_direction
from lsmetro_ros.core.se3 import as_points
from lsmetro_ros.errors import DegenerateError, InputError, PoorlyDetermined

__all__ = ['SphereFit', 'fit_sphere', 'fit_probed_sphere', 'ransac_sphere', 'fit_spheres',
           'sphere_jacobian', 'sphere_crlb', 'exposure_covariance']


@dataclass
class SphereFit:
    """One fitted sphere.

    centre : (3,) m, in the frame of the input points.
    radius : m (the fitted one, or the fixed one when the radius was known).
    cov_centre : (3, 3) m^2.
    n_inliers : number of points used by the final fit.
    rms : RMS orthogonal residual of those points, m.
    sigma_radius : standard deviation of the radius, m (0 when it was fixed).
    radius_fixed : whether the radius was held at a known value.
    cov : (4, 4) or (3, 3) full covariance of (centre, radius) or centre.
    inliers : indices of the points used, into the array given to the fitter.
    """

    centre: np.ndarray
    radius: float
    cov_centre: np.ndarray
    n_inliers: int
    rms: float
    sigma_radius: float = 0.0
    radius_fixed: bool = False
    cov: np.ndarray | None = None
    inliers: np.ndarray | None = field(default=None, repr=False)


def _algebraic_sphere(p: np.ndarray):
    """Linear (Kasa) fit ``|p|^2 = 2 c.p + d``; returns centre, radius, singular values."""
    # centre the data for conditioning
    m = p.mean(axis=0)
    q = p - m
    Aq = np.hstack([2.0 * q, np.ones((q.shape[0], 1))])
    bq = np.sum(q * q, axis=1)
    sol, *_ = np.linalg.lstsq(Aq, bq, rcond=None)
    sv = np.linalg.svd(Aq[:, :3] - Aq[:, :3].mean(axis=0), compute_uv=False)
    c = sol[:3] + m
    r2 = sol[3] + sol[:3] @ sol[:3]
    return c, float(np.sqrt(max(r2, 0.0))), sv


def sphere_jacobian(points, centre, radius=None) -> np.ndarray:
    """Jacobian of the orthogonal residuals ``e_i = |p_i - c| - r``.

    Returns (N, 4) w.r.t. (c_x, c_y, c_z, r) or, when ``radius`` is None, the same; the
    caller drops the last column for a known radius.
    """
    d = np.asarray(points, dtype=np.float64) - np.asarray(centre, dtype=np.float64)
    n = np.linalg.norm(d, axis=1)
    u = d / np.maximum(n, 1e-300)[:, None]
    return np.hstack([-u, -np.ones((u.shape[0], 1))])


def sphere_crlb(points_on_sphere, centre, *, sigma: float, radius_known: bool = True):
    """Cramer-Rao bound (3, 3) of the centre for points with radial noise ``sigma`` (m)."""
    J = sphere_jacobian(points_on_sphere, centre)
    if radius_known:
        J = J[:, :3]
    cov = sigma ** 2 * np.linalg.inv(J.T @ J)
    return cov[:3, :3]


def fit_sphere(points, *, radius: float | None = None, sigma=None, centre0=None,
               max_iter: int = 50, tol: float = 1e-10,
               max_condition: float | None = None) -> SphereFit:
    """Geometric least-squares sphere through ``points`` (N, 3), metres.

    radius : known radius (m) to hold fixed; None estimates it.
    sigma : per-point noise along the normal (m), scalar or (N,); None uses the
        a-posteriori variance factor for the covariance (and unit weights).
    centre0 : optional (3,) start; default is the algebraic (Kasa) fit.

    Raises DegenerateError when the points are too few or coplanar/collinear, and
    PoorlyDetermined when they leave the centre (or the radius) undetermined: the condition
    of the normal matrix above ``max_condition`` (default 1e6 with the radius free, 1e3 with
    it known: a cap of 5 deg half-angle gives 3e6 and 5e2, one of 10 deg 2e5 and 1e2, a
    hemisphere 20 and 1).
    """
    p = as_points(points, 'points')
    n = p.shape[0]
    npar = 3 if radius is not None else 4
    if n < npar + 1:
        raise DegenerateError(f'sphere fit: too few points ({n}, need at least {npar + 1})')
    if radius is not None and not (np.isfinite(radius) and radius > 0):
        raise InputError('radius', 'a positive radius (m)', radius)
    if sigma is not None:
        s = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (n,)).copy()
        if np.any(s <= 0) or not np.all(np.isfinite(s)):
            raise InputError('sigma', 'positive finite noise (m)', 'a non-positive value')
        w = 1.0 / s
    else:
        w = np.ones(n)
    if centre0 is None:
        c, r_alg, sv = _algebraic_sphere(p)
        if sv[2] < 1e-9 * sv[0] or sv[1] < 1e-9 * sv[0]:
            raise DegenerateError('sphere fit: points are coplanar or collinear '
                                  '(centre undetermined)')
        r = r_alg if radius is None else float(radius)
        if radius is not None and r_alg > 0:
            # start the fixed-radius fit on the cap's side the algebraic fit found
            m = p.mean(axis=0)
            axis = m - c
            na = np.linalg.norm(axis)
            if na > 0 and abs(r_alg - radius) > 0.02 * radius:
                # keep the mean point at its distance from the surface
                c = m - axis / na * np.sqrt(max(radius ** 2 - np.mean(
                    np.sum((p - m) ** 2, axis=1)), 0.0) + 1e-30)
    else:
        c = np.asarray(centre0, dtype=np.float64).reshape(3).copy()
        r = float(np.mean(np.linalg.norm(p - c, axis=1))) if radius is None else float(radius)
    x = np.concatenate([c, [r]])
    lam = 1e-6
    cost = None
    for _ in range(max_iter):
        e = np.linalg.norm(p - x[:3], axis=1) - x[3]
        J = sphere_jacobian(p, x[:3])[:, :npar]
        We, WJ = w * e, w[:, None] * J
        cost_now = float(np.einsum('i,i->', We, We))
        if cost is None:
            cost = cost_now
        # einsum, not BLAS: tall-skinny products gain nothing from (oversubscribed) threads
        H = np.einsum('ni,nj->ij', WJ, WJ)
        g = np.einsum('ni,n->i', WJ, We)
        step = np.linalg.solve(H + lam * np.diag(np.diag(H)), -g)
        x_new = x.copy()
        x_new[:npar] += step
        e_new = np.linalg.norm(p - x_new[:3], axis=1) - x_new[3]
        cost_new = float(np.sum((w * e_new) ** 2))
        if cost_new <= cost_now:
            x, cost, lam = x_new, cost_new, max(lam / 10.0, 1e-12)
            if np.linalg.norm(step) < tol or cost_now - cost_new <= 1e-12 * cost_now:
                break
        else:
            lam *= 10.0
            if lam > 1e8:
                break
    e = np.linalg.norm(p - x[:3], axis=1) - x[3]
    J = sphere_jacobian(p, x[:3])[:, :npar]
    WJ = w[:, None] * J
    H = np.einsum('ni,nj->ij', WJ, WJ)
    ev, V = np.linalg.eigh(H)
    cond = ev[-1] / max(ev[0], 1e-300)
    max_cond = max_condition if max_condition is not None else (1e3 if radius is not None
                                                                 else 1e6)
    if cond > max_cond:
        v = V[:, 0]
        d = describe_direction(v[:3], 'translation').replace('translation', 'the centre')
        if npar == 4 and abs(v[3]) > 0.2:
            d = f'the radius together with {d}'
        u = p - x[:3]
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        m = u.mean(axis=0)
        half = float(np.degrees(np.arccos(np.clip(u @ (m / np.linalg.norm(m)), -1, 1)).max()))
        raise PoorlyDetermined('sphere fit', d, 'scan a wider part of the sphere'
                               + ('' if radius is not None else ' or hold its radius fixed'),
                               detail=f'a cap of {half:.3g} deg half-angle, condition '
                                      f'{cond:.3g} > {max_cond:.3g}')
    Hinv = np.linalg.inv(H)
    if sigma is None:
        s0 = float(np.einsum('i,i->', e, e)) / max(n - npar, 1)
        cov = s0 * Hinv
    else:
        cov = Hinv
    cov = 0.5 * (cov + cov.T)
    return SphereFit(
        centre=x[:3].copy(), radius=float(x[3]), cov_centre=cov[:3, :3].copy(),
        n_inliers=n, rms=float(np.sqrt(np.mean(e * e))),
        sigma_radius=0.0 if radius is not None else float(np.sqrt(cov[3, 3])),
        radius_fixed=radius is not None, cov=cov, inliers=np.arange(n))


def fit_probed_sphere(points_probe, *, sphere_radius: float, probe_radius: float,
                      sigma=None) -> SphereFit:
    """Centre of a sphere probed by an SMR (iGPS eq. 4): the SMR centres lie on a sphere
    of radius ``sphere_radius + probe_radius`` (m) around it."""
    if not probe_radius >= 0:
        raise InputError('probe_radius', 'a non-negative radius (m)', probe_radius)
    return fit_sphere(points_probe, radius=sphere_radius + probe_radius, sigma=sigma)


def ransac_sphere(points, *, radius: float | None = None, radius_tolerance: float | None = None,
                  threshold: float, iterations: int = 300, rng=None):
    """RANSAC sphere on (N, 3) points: 4-point samples, batch-solved.

    Returns ``(centre (3,), radius, inlier_mask (N,))``.  Samples whose radius differs from
    ``radius`` by more than ``radius_tolerance`` are discarded.  Raises DegenerateError when
    no sample gives a sphere.
    """
    p = as_points(points, 'points')
    n = p.shape[0]
    if n < 4:
        raise DegenerateError(f'RANSAC sphere: too few points ({n})')
    rng = np.random.default_rng(rng)
    idx = np.stack([rng.choice(n, 4, replace=False) for _ in range(iterations)])
    s = p[idx]  # (M, 4, 3)
    m0 = p.mean(axis=0)
    q = s - m0
    A = np.concatenate([2.0 * q, np.ones((iterations, 4, 1))], axis=2)
    b = np.sum(q * q, axis=2)
    det = np.linalg.det(A)
    scale = np.max(np.abs(q), axis=(1, 2)) ** 3 + 1e-300
    ok = np.abs(det) > 1e-12 * scale
    if not np.any(ok):
        raise DegenerateError('RANSAC sphere: every sample is degenerate (coplanar points)')
    sol = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]
    c = sol[:, :3] + m0
    r = np.sqrt(np.maximum(sol[:, 3] + np.sum(sol[:, :3] ** 2, axis=1), 0.0))
    if radius is not None and radius_tolerance is not None:
        keep = np.abs(r - radius) <= radius_tolerance
        if not np.any(keep):
            raise DegenerateError(f'RANSAC sphere: no sample has a radius near {radius:.6g} m '
                                  f'(tolerance {radius_tolerance:.3g} m)')
        c, r = c[keep], r[keep]
    r_eval = r if radius is None else np.full_like(r, radius)
    # score in chunks to bound memory
    best, best_count = 0, -1
    pp = np.einsum('ni,ni->n', p, p)
    for k0 in range(0, c.shape[0], 64):
        ck = c[k0:k0 + 64]
        d2 = pp[None, :] - 2.0 * np.einsum('mi,ni->mn', ck, p) + np.einsum('mi,mi->m',
                                                                           ck, ck)[:, None]
        d = np.sqrt(np.maximum(d2, 0.0))
        cnt = np.sum(np.abs(d - r_eval[k0:k0 + 64, None]) < threshold, axis=1)
        j = int(np.argmax(cnt))
        if cnt[j] > best_count:
            best, best_count = k0 + j, int(cnt[j])
    cb, rb = c[best], float(r[best])
    rb_eval = rb if radius is None else float(radius)
    mask = np.abs(np.linalg.norm(p - cb, axis=1) - rb_eval) < threshold
    return cb, rb, mask


def _trimmed_refine(pts, idx, c0, r0, *, radius, sigma, min_inliers, n_sigma=3.0, rounds=5,
                    subsample=4000, rng=None):
    """Geometric fit on ``pts[idx]`` with iterative n-sigma (MAD) trimming of residuals.

    The trimming rounds run on a random subset of at most ``subsample`` points (the robust
    scale and the centre need no more); the final fit uses every point of the shell within
    the final threshold.
    """
    rng = np.random.default_rng(rng)
    sub = idx if idx.size <= subsample else np.sort(rng.choice(idx, subsample, replace=False))
    sel = sub
    fit = None
    thr = None
    for _ in range(rounds):
        if sel.size < min(min_inliers, sub.size):
            break
        fit = fit_sphere(pts[sel], radius=radius, centre0=c0 if fit is None else fit.centre,
                         sigma=sigma)
        e = np.linalg.norm(pts[sub] - fit.centre, axis=1) - fit.radius
        robust = 1.4826 * np.median(np.abs(e - np.median(e)))
        thr = n_sigma * max(robust, 1e-9)
        new = sub[np.abs(e) < thr]
        if new.size == sel.size and np.array_equal(new, sel):
            break
        sel = new
    if fit is None:
        return None, sel
    e = np.linalg.norm(pts[idx] - fit.centre, axis=1) - fit.radius
    sel = idx[np.abs(e) < thr]
    if sel.size < min_inliers:
        return None, sel
    fit = fit_sphere(pts[sel], radius=radius, centre0=fit.centre, sigma=sigma)
    return fit, sel


def fit_spheres(points, *, nominal_radius: float, known_radius: bool = False,
                probe_radius: float = 0.0, radius_tolerance: float | None = None,
                voxel_size: float | None = None, outlier_radius: float | None = None,
                outlier_min_points: int = 6, plane_threshold: float | None = None,
                remove_planes: bool = True, max_planes: int = 3,
                plane_iterations: int = 2000, plane_subsample: int = 4000,
                cluster_eps: float | None = None, min_cluster_points: int = 30,
                ransac_threshold: float | None = None, ransac_iterations: int = 120,
                min_inliers: int = 50, sigma: float | None = None,
                expected: int | None = None, seed: int = 0,
                diagnostics: list | None = None) -> list[SphereFit]:
    """Find and fit every sphere of radius ``nominal_radius`` (m) in a raw scan (N, 3).

    The RLSHS §3.2 chain (see the module docstring).  Defaults scale with the nominal radius
    R: voxel R/20, outlier radius 3 voxels, plane and RANSAC thresholds R/50, cluster eps
    3 voxels, radius tolerance R/10.

    known_radius : hold the radius at ``nominal_radius + probe_radius`` in the refinement.
    probe_radius : for points that are SMR centres probing the sphere (iGPS eq. 4).
    sigma : per-point noise along the normal (m) for the covariance; None = a posteriori.
    expected : number of spheres that must be found, else DegenerateError.
    diagnostics : a list that receives one dict per rejected cluster (size, reason).

    Returns the fits, most inliers first.  ``SphereFit.inliers`` index ``points``.
    Raises DegenerateError naming the reason when no sphere passes (too few inliers,
    radius far from nominal).
    """
    # open3d's OpenMP threads spin-wait by default; on a shared (oversubscribed) machine
    # that makes a fit 5x slower.  Only effective before open3d's first import.
    os.environ.setdefault('OMP_WAIT_POLICY', 'PASSIVE')
    import open3d as o3d

    pts = as_points(points, 'points')
    if not nominal_radius > 0:
        raise InputError('nominal_radius', 'a positive radius (m)', nominal_radius)
    R = float(nominal_radius) + float(probe_radius)
    voxel = voxel_size if voxel_size is not None else R / 20.0
    base = voxel if voxel > 0 else R / 20.0
    out_r = outlier_radius if outlier_radius is not None else 3.0 * base
    plane_thr = plane_threshold if plane_threshold is not None else R / 50.0
    eps = cluster_eps if cluster_eps is not None else 3.0 * base
    rthr = ransac_threshold if ransac_threshold is not None else R / 50.0
    rtol = radius_tolerance if radius_tolerance is not None else R / 10.0
    diag = diagnostics if diagnostics is not None else []
    o3d.utility.random.seed(int(seed))
    rng = np.random.default_rng(seed)

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    if voxel > 0:
        pcd = pcd.voxel_down_sample(voxel)
    if outlier_min_points > 0 and len(pcd.points) > outlier_min_points:
        pcd, _ = pcd.remove_radius_outlier(nb_points=int(outlier_min_points), radius=out_r)
    if remove_planes:
        for _ in range(max_planes):
            n_now = len(pcd.points)
            if n_now < 3 * min_cluster_points:
                break
            # RANSAC on a random subset (the background may be a small fraction of the
            # points: many hypotheses are needed, and each costs one pass over the subset),
            # then the plane's inliers among all points
            allp = np.asarray(pcd.points)
            sub = pcd if n_now <= plane_subsample else pcd.select_by_index(
                np.sort(rng.choice(n_now, plane_subsample, replace=False)).tolist())
            model, _ = sub.segment_plane(distance_threshold=plane_thr, ransac_n=3,
                                         num_iterations=plane_iterations)
            model = np.asarray(model)
            inl = np.flatnonzero(np.abs(allp @ model[:3] + model[3]) < plane_thr)
            if inl.size < 0.05 * n_now:
                break
            ip = np.asarray(pcd.points)[inl]
            extent = np.ptp(ip, axis=0)
            if np.sort(extent)[-2] < 2.5 * R:
                break  # a patch no larger than the ball: not the background
            pcd = pcd.select_by_index(inl.tolist(), invert=True)
    if len(pcd.points) < min_cluster_points:
        raise DegenerateError(f'sphere scan: too few points left after denoising '
                              f'({len(pcd.points)} < {min_cluster_points})')
    labels = np.asarray(pcd.cluster_dbscan(eps=eps, min_points=4))
    dpts = np.asarray(pcd.points)
    fits: list[SphereFit] = []
    for lab in range(labels.max() + 1 if labels.size else 0):
        cl = dpts[labels == lab]
        if cl.shape[0] < min_cluster_points:
            continue
        if np.max(np.ptp(cl, axis=0)) < 0.5 * R:
            diag.append({'cluster': lab, 'points': int(cl.shape[0]),
                         'reason': 'too small to be a sphere'})
            continue
        try:
            c0, _r0, _mask = ransac_sphere(cl, radius=R, radius_tolerance=rtol, threshold=rthr,
                                         iterations=ransac_iterations, rng=rng)
        except DegenerateError as e:
            diag.append({'cluster': lab, 'points': int(cl.shape[0]), 'reason': str(e)})
            continue
        # full-resolution shell of the RANSAC sphere
        d = np.linalg.norm(pts - c0, axis=1)
        shell = np.flatnonzero(np.abs(d - R) < max(rthr, 2 * base))
        try:
            fit, sel = _trimmed_refine(pts, shell, c0, R, radius=R if known_radius else None,
                                       sigma=sigma, min_inliers=min_inliers, rng=rng)
        except DegenerateError as e:
            diag.append({'cluster': lab, 'points': int(cl.shape[0]), 'reason': str(e)})
            continue
        if fit is None:
            diag.append({'cluster': lab, 'points': int(cl.shape[0]),
                         'reason': f'too few inliers ({sel.size} < {min_inliers})'})
            continue
        r_check = fit.radius
        if known_radius:  # a flat or tiny patch also fits a sphere of a given radius
            try:
                chk = sel if sel.size <= 4000 else rng.choice(sel, 4000, replace=False)
                r_check = fit_sphere(pts[chk], centre0=fit.centre).radius
            except DegenerateError:
                r_check = np.inf
        if abs(r_check - R) > rtol:
            diag.append({'cluster': lab, 'points': int(cl.shape[0]),
                         'reason': f'radius {r_check * 1e3:.4f} mm far from nominal '
                                   f'{R * 1e3:.4f} mm (tolerance {rtol * 1e3:.4f} mm)'})
            continue
        fit.inliers = sel
        if any(np.linalg.norm(f.centre - fit.centre) < 0.5 * R for f in fits):
            continue  # the same sphere found twice (split cluster)
        fits.append(fit)
    fits.sort(key=lambda f: -f.n_inliers)
    if not fits:
        why = '; '.join(f"cluster {d_['cluster']} ({d_['points']} points): {d_['reason']}"
                        for d_ in diag) or 'no cluster large enough'
        raise DegenerateError(f'sphere scan: no sphere of radius {R * 1e3:.4f} mm found: {why}')
    if expected is not None and len(fits) < expected:
        raise DegenerateError(f'sphere scan: found {len(fits)} of {expected} expected spheres'
                              + (': ' + '; '.join(d_['reason'] for d_ in diag) if diag else ''))
    return fits


def exposure_covariance(centres, *, strain_sigma: float = 0.0, translation_sigma: float = 0.0,
                        rotation_sigma: float = 0.0) -> np.ndarray:
    """(3m, 3m) covariance of the systematic error one exposure gives the centres (m, 3).

    The scanner error model of ``sim/scanner.py`` (docs/sim.md): a random symmetric strain
    ``E`` of the scanner frame about its origin (``std(u^T E u) = strain_sigma`` for every
    unit ``u``: diagonal variance ``s^2``, off-diagonal ``s^2 / 2``), a rigid translation
    (``translation_sigma`` m per axis) and rotation (``rotation_sigma`` rad per axis).  A
    centre ``c`` moves by ``E c + t + dtheta x c``; the same draw moves every centre of the
    exposure, so the blocks between centres are not zero.  ``centres`` in the scanner frame
    (m); the result in m^2.
    """
    c = as_points(centres, 'centres')
    m = c.shape[0]
    for name, v in (('strain_sigma', strain_sigma), ('translation_sigma', translation_sigma),
                    ('rotation_sigma', rotation_sigma)):
        if not (np.isfinite(v) and v >= 0):
            raise InputError(name, 'a non-negative number', v)
    # E c = M(c) e, e = (Exx, Eyy, Ezz, Exy, Exz, Eyz)
    M = np.zeros((m, 3, 6))
    x, y, z = c[:, 0], c[:, 1], c[:, 2]
    M[:, 0, 0], M[:, 0, 3], M[:, 0, 4] = x, y, z
    M[:, 1, 1], M[:, 1, 3], M[:, 1, 5] = y, x, z
    M[:, 2, 2], M[:, 2, 4], M[:, 2, 5] = z, x, y
    S = strain_sigma ** 2 * np.diag([1.0, 1.0, 1.0, 0.5, 0.5, 0.5])
    B = M.reshape(3 * m, 6)
    C = B @ S @ B.T
    if translation_sigma > 0:
        C += translation_sigma ** 2 * np.tile(np.eye(3), (m, m))
    if rotation_sigma > 0:
        K = np.zeros((3 * m, 3))
        for i in range(m):   # dtheta x c = -[c]x dtheta
            cx = np.array([[0, -z[i], y[i]], [z[i], 0, -x[i]], [-y[i], x[i], 0]])
            K[3 * i:3 * i + 3] = -cx
        C += rotation_sigma ** 2 * K @ K.T
    return 0.5 * (C + C.T)


def plane_exposure_covariance(point, normal, *, strain_sigma: float = 0.0,
                              translation_sigma: float = 0.0, rotation_sigma: float = 0.0
                              ) -> tuple[np.ndarray, float]:
    """``(cov_normal (3, 3), var_offset)`` one exposure's systematic error gives a plane
    fitted in it (the model of :func:`exposure_covariance`): the strain ``E`` tilts the
    normal by ``-(I - n n^T) E n`` and moves the plane at ``point`` along ``n`` by
    ``n^T E p``; a rotation ``dtheta`` tilts it by ``dtheta x n`` and moves it by
    ``n . (dtheta x p)``; a translation moves it by ``n . t``.  Scanner frame, m."""
    p = np.asarray(point, dtype=np.float64).reshape(3)
    n = np.asarray(normal, dtype=np.float64).reshape(3)
    n = n / np.linalg.norm(n)

    def M(c):   # E c = M(c) e, e = (Exx, Eyy, Ezz, Exy, Exz, Eyz) as exposure_covariance
        x, y, z = c
        return np.array([[x, 0, 0, y, z, 0], [0, y, 0, x, 0, z], [0, 0, z, 0, x, y]])

    S = strain_sigma ** 2 * np.diag([1.0, 1.0, 1.0, 0.5, 0.5, 0.5])
    Jn = -(np.eye(3) - np.outer(n, n)) @ M(n)
    Jo = n @ M(p)
    cov_n = Jn @ S @ Jn.T
    var_o = float(Jo @ S @ Jo) + translation_sigma ** 2
    if rotation_sigma > 0:
        nx = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
        cov_n += rotation_sigma ** 2 * nx @ nx.T
        var_o += rotation_sigma ** 2 * float(np.sum(np.cross(p, n) ** 2))
    return 0.5 * (cov_n + cov_n.T), var_o
