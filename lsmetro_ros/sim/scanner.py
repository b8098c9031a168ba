"""Structured-light area scanner: frustum, vectorised ray casting, noise and outliers.

Scanner frame ``scanner`` (as the Gocator's and RLSHS Table 1): origin at the middle of the
depth range, +z towards the sensor, x along the long side of the field of view.  Rays
leave a virtual projection centre at ``(0, 0, standoff_m)`` through a regular grid on the
z = 0 plane (spacing ``grid_spacing_m``), so the field of view is ``fov_m`` at z = 0 and the
frustum narrows towards the sensor.  A point is kept where its ray's first hit (occlusion)
lies within ``|z| <= depth_range_m / 2`` and the incidence angle is below
``max_incidence_deg``.

Error model (docs/sim.md, "Scanner error model"):

* per-point noise along the ray, ``sigma = accuracy.vde_m / coverage_k``: the probing-form
  dispersion (the VDI/VDE figure read as 2 sigma of a sphere fit's radial residuals);
* a systematic error of each exposure, the residual of the scanner's intrinsic calibration:
  a random symmetric strain ``E`` of the scanner frame about its origin, ``p -> (I + E) p``
  (``accuracy.per_scan_strain``: 1 sigma of ``u^T E u`` for any unit ``u``; isotropic,
  diagonal sigma ``s``, off-diagonal ``s / sqrt 2``; 0 or absent = off, no draws).  It
  is what makes a sphere-spacing error: ``SD = L u^T E u``, so its size follows from the
  data sheet's VDI/VDE 2634-2 figure, read as 2 sigma of SD at the standard's length
  ``L = 0.3 x`` the diagonal of the measuring volume (:func:`sphere_spacing_length`,
  :func:`vdi2634_test` measures it);
* an optional rigid error of each exposure (``accuracy.per_scan_translation_m``,
  ``accuracy.per_scan_rotation_deg``, 1 sigma per axis, off by default: no spec gives it);
* ``outlier_fraction`` sparse points spread uniformly in the frustum (RLSHS Fig. 3: "sparse
  spatial discrete points"); the dense background plane of Fig. 3-4 is a real surface of
  the scene (the plate the balls sit on) and is hit like any other.

The native Gocator spacing (0.025 mm) gives over 1e6 points per 27 x 45 mm view; the
default simulated spacing is coarser (``grid_spacing_m`` in the file, 0.1 mm) and
``max_points`` caps a cloud by a seeded random subset (small golden bags).
"""
from __future__ import annotations

import numpy as np

from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.io.schema import Reader as _Reader
from lsmetro_ros.sim.instruments import InstrumentSpec, instrument_spec
from lsmetro_ros.sim.scene import ray_cast

CLOUD_DTYPE = np.dtype([('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('intensity', '<f4')])


class Scanner:
    """A structured-light scanner built from an instrument file."""

    def __init__(self, spec: InstrumentSpec | str, *, grid_spacing_m: float | None = None,
                 max_points: int | None = None):
        self.spec = spec = instrument_spec(spec, 'structured_light_scanner')
        rd = _Reader(spec.path)
        p = spec.params
        self.model = spec.model
        fov = rd.vector(p, 'fov_m', 2)
        if np.any(fov <= 0) or np.any(fov > 5):
            rd.fail('fov_m', 'two positive widths in metres (x, y)', fov.tolist())
        self.fov = fov
        self.depth_range = rd.number(p, 'depth_range_m', positive=True, max=5.0)
        self.standoff = rd.number(p, 'standoff_m', default=0.15, positive=True)
        if self.standoff <= self.depth_range / 2:
            rd.fail('standoff_m', f'more than half the depth range ({self.depth_range / 2} m)',
                    self.standoff)
        self.native_spacing = rd.number(p, 'xy_spacing_m', default=2.5e-5, positive=True)
        self.grid_spacing = grid_spacing_m or rd.number(p, 'grid_spacing_m', default=1e-4,
                                                        positive=True)
        if self.grid_spacing > min(fov) / 4:
            raise FileFormatError(spec.path, f'grid spacing {self.grid_spacing} m leaves '
                                  'fewer than 4 points across the field of view',
                                  'grid_spacing_m')
        acc = rd.mapping(p, 'accuracy')
        self.sigma = rd.number(acc, 'accuracy.vde_m', positive=True, max=1e-2) / \
            spec.coverage_k
        # per-exposure strain (1 sigma of u^T E u; 0 = off, no draws)
        self.strain_sigma = rd.number(acc, 'accuracy.per_scan_strain', default=0.0, min=0.0,
                                      max=1e-2)
        # optional per-exposure rigid error (1 sigma per axis; 0 = off, no draws)
        self.scan_sigma_t = rd.number(acc, 'accuracy.per_scan_translation_m', default=0.0,
                                      min=0.0, max=1e-3)
        self.scan_sigma_r = np.deg2rad(rd.number(acc, 'accuracy.per_scan_rotation_deg',
                                                 default=0.0, min=0.0, max=1.0))
        self.outlier_fraction = rd.number(p, 'outlier_fraction', default=0.005, min=0.0,
                                          max=0.5)
        self.max_incidence = np.deg2rad(rd.number(p, 'max_incidence_deg', default=75.0,
                                                  positive=True, max=90.0))
        self.exposure_s = rd.number(p, 'exposure_s', default=0.2, positive=True)
        mp = max_points if max_points is not None else p.get('max_points')
        self.max_points = None if mp in (None, 0) else int(mp)

    def error_model(self) -> dict:
        """The published error model (what a calibration may use; no draws): per-point
        sigma along the ray, per-exposure strain sigma, rigid sigmas (m, rad)."""
        return {'model': self.model, 'point_sigma_m': float(self.sigma),
                'per_scan_strain': float(self.strain_sigma),
                'per_scan_translation_m': float(self.scan_sigma_t),
                'per_scan_rotation_rad': float(self.scan_sigma_r)}

    @property
    def apex(self) -> np.ndarray:
        """The virtual projection centre in the scanner frame, ``(0, 0, standoff_m)``."""
        return np.array([0.0, 0.0, self.standoff])

    def ray_grid(self) -> np.ndarray:
        """(N, 3) unit ray directions in the scanner frame (through the z = 0 grid)."""
        if getattr(self, '_grid', None) is None:
            self._grid = self._make_grid()
        return self._grid

    def _make_grid(self) -> np.ndarray:
        nx = int(np.floor(self.fov[0] / self.grid_spacing)) + 1
        ny = int(np.floor(self.fov[1] / self.grid_spacing)) + 1
        xs = (np.arange(nx) - (nx - 1) / 2) * self.grid_spacing
        ys = (np.arange(ny) - (ny - 1) / 2) * self.grid_spacing
        X, Y = np.meshgrid(xs, ys, indexing='xy')
        d = np.stack([X.ravel(), Y.ravel(), np.full(X.size, -self.standoff)], axis=1)
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def in_frustum(self, points_scanner) -> np.ndarray:
        """(N,) bool: inside the depth range and the field of view (scanner frame, m)."""
        p = np.asarray(points_scanner, dtype=np.float64).reshape(-1, 3)
        scale = self.standoff / np.maximum(self.standoff - p[:, 2], 1e-9)
        u, v = p[:, 0] * scale, p[:, 1] * scale   # projected onto z = 0
        return (np.abs(p[:, 2]) <= self.depth_range / 2) & \
            (np.abs(u) <= self.fov[0] / 2 + 1e-12) & (np.abs(v) <= self.fov[1] / 2 + 1e-12)

    def scan(self, T_world_scanner, surfaces, rng: np.random.Generator, *,
             with_truth: bool = False):
        """One exposure: (N,) structured array ``CLOUD_DTYPE`` in the scanner frame.

        ``surfaces`` are scene primitives in ``world``; those outside the frustum's bounding
        box are culled.  With ``with_truth`` also returns (N,) int surface index (-1 for an
        outlier) and the (N, 3) noise-free points (scanner frame, float64).
        """
        T = np.asarray(T_world_scanner, dtype=np.float64)
        R, t = T[:3, :3], T[:3, 3]
        dirs_s = self.ray_grid()
        apex_w = R @ self.apex + t
        near = self.standoff - self.depth_range / 2
        far = self.standoff + self.depth_range / 2
        # bounding box of the frustum from the apex to the far plane (world) for culling
        corners = np.array([[sx * self.fov[0] / 2, sy * self.fov[1] / 2, 0.0]
                            for sx in (-1, 1) for sy in (-1, 1)])
        cdirs = corners - self.apex
        cdirs /= np.linalg.norm(cdirs, axis=1, keepdims=True)
        far_pts = self.apex + cdirs * (far / -cdirs[:, 2:3])
        near_pts = self.apex + cdirs * (near / -cdirs[:, 2:3])
        box_s = np.vstack([far_pts, near_pts, self.apex])  # occluders may be before `near`
        box_w = box_s @ R.T + t
        lo, hi = box_w.min(0), box_w.max(0)
        kept = []
        for s in surfaces:
            slo, shi = s.bounds()
            if np.all(shi >= lo) and np.all(slo <= hi):
                kept.append(s)
        dirs_w = dirs_s @ R.T
        tt, idx = ray_cast(apex_w, dirs_w, kept)
        hit = np.isfinite(tt)
        p_s = self.apex + tt[hit, None] * dirs_s[hit]
        ok = np.abs(p_s[:, 2]) <= self.depth_range / 2
        hit_idx = np.flatnonzero(hit)[ok]
        p_s, t_hit = p_s[ok], tt[hit][ok]
        sidx = idx[hit_idx]
        # incidence angle and intensity
        p_w = p_s @ R.T + t
        cos_inc = np.zeros(len(p_s))
        albedo = np.zeros(len(p_s))
        for k in np.unique(sidx):
            m = sidx == k
            nrm = kept[k].normal_at(p_w[m])
            cos_inc[m] = np.abs(np.einsum('ij,ij->i', nrm, dirs_w[hit_idx[m]]))
            albedo[m] = getattr(kept[k], 'albedo', 0.6)
        vis = cos_inc >= np.cos(self.max_incidence)
        p_s, t_hit, sidx, cos_inc, albedo = (a[vis] for a in (p_s, t_hit, sidx, cos_inc,
                                                               albedo))
        d_s = dirs_s[hit_idx[vis]]
        n = len(p_s)
        if self.max_points is not None and n > self.max_points:
            sel = np.sort(rng.choice(n, self.max_points, replace=False))
            p_s, t_hit, sidx, cos_inc, albedo, d_s = (a[sel] for a in (
                p_s, t_hit, sidx, cos_inc, albedo, d_s))
            n = self.max_points
        true_s = p_s.copy()
        noisy = p_s + (self.sigma * rng.standard_normal(n))[:, None] * d_s
        if self.strain_sigma > 0:
            E = draw_strain(rng, self.strain_sigma)
            noisy = noisy + noisy @ E.T
        if self.scan_sigma_t > 0 or self.scan_sigma_r > 0:
            from lsmetro_ros.core.se3 import exp_so3
            dR = exp_so3(self.scan_sigma_r * rng.standard_normal(3))
            noisy = noisy @ dR.T + self.scan_sigma_t * rng.standard_normal(3)
        intensity = np.clip(albedo * cos_inc + 0.02 * rng.standard_normal(n), 0.0, 1.0)
        # sparse outliers, uniform in the frustum
        n_out = rng.binomial(n, self.outlier_fraction) if n else 0
        if n_out:
            z = rng.uniform(-self.depth_range / 2, self.depth_range / 2, n_out)
            scale = (self.standoff - z) / self.standoff
            x = rng.uniform(-0.5, 0.5, n_out) * self.fov[0] * scale
            y = rng.uniform(-0.5, 0.5, n_out) * self.fov[1] * scale
            out_pts = np.stack([x, y, z], axis=1)
            noisy = np.vstack([noisy, out_pts])
            true_s = np.vstack([true_s, np.full((n_out, 3), np.nan)])
            intensity = np.concatenate([intensity, rng.uniform(0.0, 0.3, n_out)])
            sidx = np.concatenate([sidx, np.full(n_out, -1)])
        cloud = np.empty(len(noisy), dtype=CLOUD_DTYPE)
        cloud['x'], cloud['y'], cloud['z'] = noisy[:, 0], noisy[:, 1], noisy[:, 2]
        cloud['intensity'] = intensity
        if with_truth:
            names = np.array([getattr(kept[k], 'name', '') if k >= 0 else '' for k in sidx])
            return cloud, names, true_s
        return cloud


def draw_strain(rng: np.random.Generator, sigma: float) -> np.ndarray:
    """(3, 3) symmetric strain with ``std(u^T E u) = sigma`` for every unit ``u``.

    Diagonal N(0, sigma^2), off-diagonal N(0, sigma^2 / 2) (an isotropic ensemble:
    ``var(u^T E u) = sigma^2 (sum u_i^2)^2``).  Six draws from ``rng``.
    """
    A = sigma * rng.standard_normal((3, 3))
    return 0.5 * (A + A.T)


def sphere_spacing_length(scanner: Scanner) -> float:
    """VDI/VDE 2634-2 sphere-spacing length: 0.3 x the diagonal of the measuring volume
    (field of view at mid-depth x depth range), m."""
    return 0.3 * float(np.linalg.norm([scanner.fov[0], scanner.fov[1], scanner.depth_range]))


def vdi2634_test(scanner: Scanner, rng: np.random.Generator, *, n_placements: int = 40,
                 ball_diameter_m: float | None = None) -> dict:
    """A VDI/VDE 2634-2 style acceptance test of the scanner alone (simulated).

    A dumbbell of two balls at the standard's spacing (:func:`sphere_spacing_length`) is
    placed ``n_placements`` times at random positions and directions inside the field of
    view and measured in one exposure each; every ball is fitted with a free radius
    (geometric least squares on its own points, no outliers).  Returns the spacing errors
    ``SD`` (m, measured minus true distance), the probing size errors ``PS`` (fitted minus
    true diameter) and the probing form dispersion (RMS radial residual) per ball, and the
    2-sigma values ``SD_2sigma`` (2 x RMS), ``PS_2sigma``, ``PF_2sigma``.  The
    scanner's outlier fraction is set to 0 for the test (the standard's filtering).
    """
    from lsmetro_ros.core.sphere_fit import fit_sphere
    from lsmetro_ros.sim.scene import Sphere

    L = sphere_spacing_length(scanner)
    # the standard's ball: 0.1-0.2 x the volume diagonal (0.125: 12.7 mm for the Gocator 3)
    d = ball_diameter_m or 0.125 * L / 0.3
    r = d / 2
    sd, ps, pf = [], [], []
    T = np.eye(4)   # the scanner at the world origin: world = scanner frame
    for _ in range(n_placements):
        for _try in range(5000):
            # a direction within 20 deg of the field of view's plane (both balls seen)
            az, el = rng.uniform(0, 2 * np.pi), np.deg2rad(rng.uniform(-20, 20))
            u = np.array([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)])
            mid = np.array([rng.uniform(-0.15, 0.15) * scanner.fov[0],
                            rng.uniform(-0.15, 0.15) * scanner.fov[1],
                            rng.uniform(-0.25, 0.25) * scanner.depth_range])
            c = [mid - 0.5 * L * u, mid + 0.5 * L * u]
            # whole balls inside the frustum (their sides and tops)
            probe = np.concatenate([ci + r * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0],
                                                       [0, -1, 0], [0, 0, 1]]) for ci in c])
            if scanner.in_frustum(probe).all():
                break
        else:
            raise RuntimeError('vdi2634_test: no placement of the dumbbell fits the view')
        balls = [Sphere(c[0], r, name='a'), Sphere(c[1], r, name='b')]
        saved = scanner.outlier_fraction
        scanner.outlier_fraction = 0.0
        try:
            cloud, names, _ = scanner.scan(T, balls, rng, with_truth=True)
        finally:
            scanner.outlier_fraction = saved
        pts = np.stack([cloud['x'], cloud['y'], cloud['z']], 1).astype(np.float64)
        fits = [fit_sphere(pts[names == nm]) for nm in ('a', 'b')]
        sd.append(np.linalg.norm(fits[0].centre - fits[1].centre) - L)
        for f in fits:
            ps.append(2 * (f.radius - r))
            pf.append(f.rms)
    sd, ps, pf = np.array(sd), np.array(ps), np.array(pf)
    return {'length_m': L, 'ball_diameter_m': d, 'SD': sd, 'PS': ps, 'PF': pf,
            'SD_2sigma': 2 * float(np.sqrt(np.mean(sd ** 2))),
            'PS_2sigma': 2 * float(np.sqrt(np.mean(ps ** 2))),
            'PF_2sigma': 2 * float(np.sqrt(np.mean(pf ** 2)))}
