"""Key local features in the world frame: per-cloud fits, association, fusion.

A feature (sphere centre, hole centre) fitted in one globalized cloud carries two kinds of
error: the scanner noise (the fit's covariance, independent between clouds) and the error
of ``T_world_scanner`` for that cloud (common to every point of the cloud, so the fit
cannot see it).  :func:`world_feature_covariance` adds the second, first order, from the
6x6 covariance of ``T_world_scanner``.  :class:`FeatureMap` associates fits of the same
physical feature seen in several clouds (nearest of the same kind within a gate) and
fuses them with covariance weights (core/fusion.py).

Observations of one feature from different clouds have independent scanner noise and
independent tracker pose errors, but share the calibration and field errors.  ``add``
takes the two apart (``cov`` independent, ``cov_common`` shared): the fused covariance is
the fusion of the independent parts plus the mean shared part, so that more looks never
make a feature look better known than the calibration and the field allow.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lsmetro_ros.core.fusion import fuse_points
from lsmetro_ros.core.se3 import invert, point_covariance_from_pose, transform_points
from lsmetro_ros.errors import InputError

KINDS = ('sphere', 'hole')


def world_feature_covariance(centre_world, cov_fit_world, T_world_scanner,
                             cov_world_scanner) -> np.ndarray:
    """(3, 3) covariance (m^2) of a feature centre fitted in a world-frame cloud.

    centre_world : (3,) m; cov_fit_world : (3, 3) the fit's own covariance (scanner noise,
    already in world axes); T_world_scanner : 4x4 pose of that cloud; cov_world_scanner :
    its 6x6 covariance (REP 103, parent-frame perturbation).
    """
    c = np.asarray(centre_world, dtype=np.float64).reshape(1, 3)
    c_scanner = transform_points(invert(T_world_scanner), c)
    cov_pose = point_covariance_from_pose(T_world_scanner, cov_world_scanner, c_scanner)[0]
    return np.asarray(cov_fit_world, dtype=np.float64) + cov_pose


@dataclass
class Feature:
    """A fused feature: id, kind, centre (3,) m in world, cov (3, 3) m^2, radius m,
    and the per-observation centres/covariances it was fused from."""

    feature_id: int
    kind: str
    centre: np.ndarray
    cov: np.ndarray
    radius: float
    observations: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list, repr=False)
    common: list[np.ndarray] = field(default_factory=list, repr=False)

    @property
    def n_obs(self) -> int:
        return len(self.observations)


class FeatureMap:
    """Associates and fuses feature observations in the world frame.

    gate_m : an observation joins the nearest feature of its kind within this distance
        (and within a 0.3 relative radius difference); otherwise it starts a new one.
    """

    def __init__(self, *, gate_m: float = 0.002):
        if not gate_m > 0:
            raise InputError('gate_m', 'a positive distance (m)', gate_m)
        self.gate_m = float(gate_m)
        self._features: list[Feature] = []

    def __len__(self) -> int:
        return len(self._features)

    def features(self) -> list[Feature]:
        return list(self._features)

    def add(self, kind: str, centre, cov, radius: float, *, cov_common=None) -> Feature:
        """Add one observation; returns the (updated or new) feature it belongs to.

        centre : (3,) m in world; cov : (3, 3) m^2, the part independent between clouds;
        cov_common : (3, 3) m^2, the part shared by every cloud (calibration, field).
        """
        if kind not in KINDS:
            raise InputError('kind', f'one of {KINDS}', kind)
        c = np.asarray(centre, dtype=np.float64).reshape(3)
        C = np.asarray(cov, dtype=np.float64).reshape(3, 3)
        Cc = np.zeros((3, 3)) if cov_common is None else np.asarray(cov_common, float)
        Cc = Cc.reshape(3, 3)
        best, best_d = None, self.gate_m
        for f in self._features:
            if f.kind != kind or abs(f.radius - radius) > 0.3 * max(f.radius, radius):
                continue
            d = float(np.linalg.norm(f.centre - c))
            if d <= best_d:
                best, best_d = f, d
        if best is None:
            best = Feature(len(self._features), kind, c, C + Cc, float(radius), [(c, C)], [Cc])
            self._features.append(best)
            return best
        best.observations.append((c, C))
        best.common.append(Cc)
        pts = np.array([o[0] for o in best.observations])
        covs = np.array([o[1] for o in best.observations])
        best.centre, cov_indep = fuse_points(pts, covs)
        best.cov = cov_indep + np.mean(best.common, axis=0)
        n = best.n_obs
        best.radius = (best.radius * (n - 1) + float(radius)) / n
        return best

    def add_cloud(self, fits, T_world_scanner, cov_world_scanner, *,
                  cov_common6=None) -> list[Feature]:
        """Add the fits of one world-frame cloud (``fit_cloud_features``).

        T_world_scanner / cov_world_scanner : that cloud's pose and its 6x6 covariance;
        cov_common6 : the part of it shared by every cloud (``common_pose_covariance``).
        """
        common6 = np.zeros((6, 6)) if cov_common6 is None else np.asarray(cov_common6)
        indep6 = np.asarray(cov_world_scanner, dtype=np.float64) - common6
        out = []
        for f in fits:
            cov = world_feature_covariance(f.centre, f.cov_fit, T_world_scanner, indep6)
            c_scanner = transform_points(invert(T_world_scanner), f.centre[None])
            cov_common = point_covariance_from_pose(T_world_scanner, common6, c_scanner)[0]
            out.append(self.add(f.kind, f.centre, cov, f.radius, cov_common=cov_common))
        return out


@dataclass
class FeatureFit:
    """One feature fitted in one cloud: kind, centre (3,) m, cov_fit (3, 3) m^2 (scanner
    noise only), radius m, n points used, RMS residual m."""

    kind: str
    centre: np.ndarray
    cov_fit: np.ndarray
    radius: float
    n_points: int
    rms: float


def fit_cloud_features(points, *, sphere_radius: float | None = None,
                       detect_holes: bool = True, hole_radius_max: float = 0.0135,
                       scanner_sigma: float | None = None) -> list[FeatureFit]:
    """Sphere centres (RLSHS §3.2) and, failing those, hole centres (§5.5) in one cloud.

    points : (N, 3) m, any frame (the result is in the same frame).
    sphere_radius : nominal sphere radius (m); None skips the sphere search.
    detect_holes : look for circular holes in a plane patch when no sphere is found.
    hole_radius_max : holes wider than this (m) are refused (RLSHS KLFs: 1-25 mm wide,
        and a sampled edge reads about half a sample spacing wide).
    scanner_sigma : per-point noise (m) for the fits' covariance; None: a posteriori.
    A cloud with no feature gives an empty list (not an error).
    """
    from lsmetro_ros.core.features import fit_holes
    from lsmetro_ros.core.sphere_fit import fit_spheres
    from lsmetro_ros.errors import DegenerateError

    out: list[FeatureFit] = []
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError('points', 'an (N, 3) array', pts.shape)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if sphere_radius:
        try:
            for s in fit_spheres(pts, nominal_radius=float(sphere_radius), sigma=scanner_sigma):
                out.append(FeatureFit('sphere', s.centre, s.cov_centre, float(s.radius),
                                      int(s.n_inliers), float(s.rms)))
        except DegenerateError:
            pass
    if not out and detect_holes and pts.shape[0] >= 50:
        try:
            holes = fit_holes(pts, max_radius=hole_radius_max)
        except DegenerateError:
            holes = []
        out += [FeatureFit('hole', h.centre, h.cov_centre, float(h.radius), int(h.n_edge),
                           float(h.rms)) for h in holes]
    return out


def common_pose_covariance(T_world_scanner, *, T_ics_scanner=None, cov_ics_scanner=None,
                           T_world_station=None, cov_world_station=None) -> np.ndarray:
    """6x6 part of the covariance of ``T_world_scanner`` shared by every cloud.

    That is the calibration (``T_ics_scanner``) and the field (``T_world_station``) errors,
    propagated first order to ``T_world_scanner`` (REP 103, world-frame perturbation).
    Either may be omitted (no contribution).
    """
    from lsmetro_ros.core.se3 import compose_covariance

    T_ws = np.asarray(T_world_scanner, dtype=np.float64)
    cov = np.zeros((6, 6))
    if T_ics_scanner is not None and cov_ics_scanner is not None:
        T_world_ics = T_ws @ invert(T_ics_scanner)
        cov += compose_covariance(T_world_ics, np.zeros((6, 6)), T_ics_scanner,
                                  cov_ics_scanner)[1]
    if T_world_station is not None and cov_world_station is not None:
        T_station_scanner = invert(T_world_station) @ T_ws
        cov += compose_covariance(T_world_station, cov_world_station, T_station_scanner,
                                  np.zeros((6, 6)))[1]
    return cov
