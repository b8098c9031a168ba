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

The features are correlated with each other: every one shares the calibration error, the
features seen from one station share its field error, and the features of one cloud share
its pose error.  :meth:`FeatureMap.add_cloud` keeps, per observation, the first-order
sensitivities to those parameter blocks (``shared``: name -> Jacobian into the cloud's pose
perturbation, with the block's 6x6 covariance), and :func:`joint_covariance` propagates
them through the fusion weights to the (3K, 3K) covariance of K fused features, the
covariance a joint test of their errors needs (``e^T C^-1 e`` against chi2(3K)).
"""
from __future__ import annotations

from collections.abc import Hashable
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


def point_jacobian(T_world_scanner, point_world) -> np.ndarray:
    """(3, 6) Jacobian of a world point fixed in the scanner frame w.r.t. the perturbation
    of ``T_world_scanner`` (REP 103 order, parent-frame: ``dp = dt - [R p_scanner]x dtheta``,
    as :func:`lsmetro_ros.core.se3.point_covariance_from_pose`)."""
    from lsmetro_ros.core.se3 import skew

    T = np.asarray(T_world_scanner, dtype=np.float64)
    c = np.asarray(point_world, dtype=np.float64).reshape(3)
    G = np.zeros((3, 6))
    G[:, :3] = np.eye(3)
    G[:, 3:] = -skew(c - T[:3, 3])
    return G


@dataclass
class Linearisation:
    """How one observation's error depends on the error sources (first order).

    cloud : key of the cloud it was fitted in (observations of one cloud share its pose
    error); cov_fit : (3, 3) m^2 the fit's own noise; G : (3, 6) Jacobian of the centre
    w.r.t. the cloud's pose perturbation; cov_pose_own : (6, 6) the part of the cloud's pose
    covariance not in a shared block; shared : ``{block name: (3, 6)}`` Jacobians of the
    centre w.r.t. the shared 6-parameter blocks (calibration, a station).
    """

    cloud: Hashable
    cov_fit: np.ndarray
    G: np.ndarray
    cov_pose_own: np.ndarray
    shared: dict[str, np.ndarray]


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
    links: list[Linearisation] = field(default_factory=list, repr=False)

    @property
    def n_obs(self) -> int:
        """How many observations were fused into this feature."""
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
        #: 6x6 covariance of every shared parameter block seen by add_cloud(shared=...)
        self.shared_cov: dict[str, np.ndarray] = {}
        self._n_clouds = 0

    def __len__(self) -> int:
        return len(self._features)

    def features(self) -> list[Feature]:
        """The features so far, in the order they were first seen."""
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
                  cov_common6=None, shared=None, cloud_key: Hashable | None = None
                  ) -> list[Feature]:
        """Add the fits of one world-frame cloud (``fit_cloud_features``).

        T_world_scanner / cov_world_scanner : that cloud's pose and its 6x6 covariance;
        cov_common6 : the part of it shared by every cloud (``common_pose_covariance``),
            which sets the fusion weights and the per-feature covariance;
        shared : ``{block name: (J (6, 6), cov (6, 6))}``, the shared parameter blocks
            (``shared_pose_blocks``): ``J`` maps the block's perturbation into this pose's.
            Kept per observation for :func:`joint_covariance`; when ``cov_common6`` is None
            it is ``sum J cov J^T``.  A block name must always come with one covariance.
        cloud_key : names the cloud (default: a new key per call).
        """
        T_world_scanner = np.asarray(T_world_scanner, dtype=np.float64)
        cov6 = np.asarray(cov_world_scanner, dtype=np.float64)
        blocks = {} if shared is None else dict(shared)
        shared6 = np.zeros((6, 6))
        for name, (J, P) in blocks.items():
            J, P = np.asarray(J, dtype=np.float64), np.asarray(P, dtype=np.float64)
            if J.shape != (6, 6) or P.shape != (6, 6):
                raise InputError(f'shared[{name!r}]', '(J (6, 6), cov (6, 6))',
                                 f'{J.shape}, {P.shape}')
            old = self.shared_cov.setdefault(name, P)
            if not np.allclose(old, P, rtol=1e-9, atol=0.0):
                raise InputError(f'shared[{name!r}]', 'the covariance given before', 'another')
            blocks[name] = (J, P)
            shared6 += J @ P @ J.T
        if cov_common6 is None:
            common6 = shared6
        else:
            common6 = np.asarray(cov_common6, dtype=np.float64)
        indep6 = cov6 - common6
        key = ('cloud', self._n_clouds) if cloud_key is None else cloud_key
        self._n_clouds += 1
        out = []
        for f in fits:
            G = point_jacobian(T_world_scanner, f.centre)
            cov = np.asarray(f.cov_fit, dtype=np.float64) + G @ indep6 @ G.T
            cov_common = G @ common6 @ G.T
            feat = self.add(f.kind, f.centre, cov, f.radius, cov_common=cov_common)
            feat.links.append(Linearisation(
                key, np.asarray(f.cov_fit, dtype=np.float64), G, cov6 - shared6,
                {name: G @ J for name, (J, _) in blocks.items()}))
            out.append(feat)
        return out


def joint_covariance(features, shared_cov: dict[str, np.ndarray]) -> np.ndarray:
    """(3K, 3K) joint covariance (m^2) of K fused features, first order.

    Each fused centre is ``sum_k W_k c_k`` with the fusion weights ``W_k = P C_k^-1`` of
    :meth:`FeatureMap.add` (``C_k`` the observation's independent covariance, ``P`` their
    fused covariance).  Its error is propagated through those weights from the fit noise
    (independent per observation), each cloud's own pose error (shared by the features of
    that cloud) and the shared blocks of ``shared_cov`` (calibration, stations: shared by
    every observation that names them).  Blocks in row order of ``features``.  Every
    observation must come from :meth:`FeatureMap.add_cloud`.
    """
    feats = list(features)
    n = 3 * len(feats)
    cov = np.zeros((n, n))
    per_cloud: dict[Hashable, tuple[np.ndarray, np.ndarray]] = {}
    per_block = {name: np.zeros((n, 6)) for name in shared_cov}
    for i, f in enumerate(feats):
        if len(f.links) != f.n_obs:
            raise InputError('features', 'features built by FeatureMap.add_cloud',
                             f'feature {f.feature_id}: {f.n_obs} observations, '
                             f'{len(f.links)} linearised')
        infos = [np.linalg.inv(C) for _, C in f.observations]
        P = np.linalg.inv(np.sum(infos, axis=0))
        r = slice(3 * i, 3 * i + 3)
        for info, lk in zip(infos, f.links, strict=True):
            W = P @ info
            cov[r, r] += W @ lk.cov_fit @ W.T
            B, _ = per_cloud.setdefault(lk.cloud, (np.zeros((n, 6)), lk.cov_pose_own))
            B[r] += W @ lk.G
            for name, GJ in lk.shared.items():
                if name not in per_block:
                    raise InputError('shared_cov', f'the block {name!r}', sorted(shared_cov))
                per_block[name][r] += W @ GJ
    for B, c6 in per_cloud.values():
        cov += B @ c6 @ B.T
    for name, A in per_block.items():
        cov += A @ np.asarray(shared_cov[name], dtype=np.float64) @ A.T
    return 0.5 * (cov + cov.T)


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


def shared_pose_blocks(T_world_scanner, *, T_ics_scanner=None, cov_ics_scanner=None,
                       station: str | None = None, T_world_station=None,
                       cov_world_station=None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The shared parameter blocks of ``T_world_scanner`` for :meth:`FeatureMap.add_cloud`.

    ``{'calibration': (J, cov_ics_scanner), 'station:<station>': (J, cov_world_station)}``
    where ``J`` (6, 6) maps the block's perturbation (REP 103, parent frame) into that of
    ``T_world_scanner = T_world_station @ T_station_ics @ T_ics_scanner`` (first order,
    :func:`lsmetro_ros.core.se3.compose_covariance`).  A block whose transform or covariance
    is None is left out.
    """
    from lsmetro_ros.core.se3 import _compose_jacobians

    T_ws = np.asarray(T_world_scanner, dtype=np.float64)
    out = {}
    if T_ics_scanner is not None and cov_ics_scanner is not None:
        T_ics_scanner = np.asarray(T_ics_scanner, dtype=np.float64)
        J = _compose_jacobians(T_ws @ invert(T_ics_scanner), T_ics_scanner)[1]
        out['calibration'] = (J, np.asarray(cov_ics_scanner, dtype=np.float64))
    if T_world_station is not None and cov_world_station is not None:
        T_wst = np.asarray(T_world_station, dtype=np.float64)
        J = _compose_jacobians(T_wst, invert(T_wst) @ T_ws)[0]
        out[f'station:{station or "station"}'] = (J, np.asarray(cov_world_station,
                                                                dtype=np.float64))
    return out


def common_pose_covariance(T_world_scanner, *, T_ics_scanner=None, cov_ics_scanner=None,
                           T_world_station=None, cov_world_station=None) -> np.ndarray:
    """6x6 part of the covariance of ``T_world_scanner`` shared by every cloud.

    That is the calibration (``T_ics_scanner``) and the field (``T_world_station``) errors,
    propagated first order to ``T_world_scanner`` (REP 103, world-frame perturbation).
    Either may be omitted (no contribution).
    """
    cov = np.zeros((6, 6))
    for J, P in shared_pose_blocks(T_world_scanner, T_ics_scanner=T_ics_scanner,
                                   cov_ics_scanner=cov_ics_scanner,
                                   T_world_station=T_world_station,
                                   cov_world_station=cov_world_station).values():
        cov += J @ P @ J.T
    return 0.5 * (cov + cov.T)
