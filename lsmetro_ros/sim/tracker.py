"""Laser tracker model: range + azimuth + elevation of one target at a time.

Spherical coordinates in the station frame ``tracker_<k>`` (z up, azimuth from +x
towards +y, elevation from the xy-plane)::

    x = r cos(el) cos(az),  y = r cos(el) sin(az),  z = r sin(el)

Noise (instrument file, spec read as MPE = ``coverage_k`` sigma, k = 2 by default):

* range: ``sigma_r = (range.mpe_const_m + range.mpe_per_m * r) / k``
* angles: ``sigma_az = sigma_el = angle.mpe_arcsec / k`` (arcsec, converted to rad), or,
  where the file gives a transverse spec, ``(angle.mpe_const_m + angle.mpe_per_m r) / (k r)``.

Each measurement carries its per-observation sigmas and the first-order 3x3 Cartesian
covariance ``J diag(sigma_r^2, sigma_az^2, sigma_el^2) J^T``.  :func:`fit_pose` gives the
pose of the ICS from its measured nests (Umeyama) with the 6x6 covariance of that
estimator (first order, REP 103 order, parent-frame perturbation).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lsmetro_ros.core.network import (
    cartesian_covariance,
    cartesian_from_spherical,
    spherical_from_cartesian,
)
from lsmetro_ros.core.registration import umeyama
from lsmetro_ros.core.se3 import make_transform
from lsmetro_ros.io.schema import Reader as _Reader
from lsmetro_ros.sim.instruments import InstrumentSpec, instrument_spec

ARCSEC = np.pi / (180.0 * 3600.0)

#: field names and dtypes of one /tracker/measurements row (docs/interfaces.md)
MEASUREMENT_FIELDS = (
    [(n, 'f8') for n in ('x', 'y', 'z', 'range', 'az', 'el', 'cov_xx', 'cov_xy', 'cov_xz',
                          'cov_yy', 'cov_yz', 'cov_zz', 'sigma_range', 'sigma_az',
                          'sigma_el')]
    + [('target_id', 'u4'), ('station', 'u4'), ('kind', 'u1')])


@dataclass
class TrackerNoise:
    """Noise parameters of a tracker (k = 1 values derived from the instrument file)."""

    range_const: float          # m (1 sigma)
    range_per_m: float          # m/m (1 sigma)
    angle_rad: float            # rad (1 sigma), used when angle_const is None
    angle_const: float | None   # m (1 sigma, transverse)
    angle_per_m: float | None
    min_range: float
    max_range: float
    max_elevation: float        # rad

    def sigmas(self, r) -> tuple[np.ndarray, np.ndarray]:
        """Range and angle sigmas (m, rad) at ranges ``r`` (m)."""
        r = np.asarray(r, dtype=np.float64)
        s_r = self.range_const + self.range_per_m * r
        if self.angle_const is None:
            s_a = np.full_like(r, self.angle_rad)
        else:
            s_a = (self.angle_const + self.angle_per_m * r) / np.maximum(r, 1e-6)
        return s_r, s_a


class LaserTracker:
    """A laser tracker built from an instrument file (``type: laser_tracker``)."""

    def __init__(self, spec: InstrumentSpec | str, *, noise_scale: float = 1.0):
        self.spec = spec = instrument_spec(spec, 'laser_tracker')
        rd = _Reader(spec.path)
        p = spec.params
        k = spec.coverage_k
        rng_ = rd.mapping(p, 'range')
        ang = rd.mapping(p, 'angle')
        lim = rd.mapping(p, 'limits', required=False)
        tim = rd.mapping(p, 'timing', required=False)
        self.range_mode = rd.string(rng_, 'range.mode', default='adm', choices=['adm', 'ifm'])
        rc = rd.number(rng_, 'range.mpe_const_m', min=0.0, max=1e-2)
        rp = rd.number(rng_, 'range.mpe_per_m', min=0.0, max=1e-3)
        if rc + rp <= 0:
            rd.fail('range', 'a non-zero range accuracy', {'mpe_const_m': rc, 'mpe_per_m': rp})
        if 'mpe_arcsec' in ang:
            a = rd.number(ang, 'angle.mpe_arcsec', positive=True, max=100.0)
            angle_rad, ac, ap = a * ARCSEC / k, None, None
        elif 'mpe_const_m' in ang:
            ac = rd.number(ang, 'angle.mpe_const_m', min=0.0, max=1e-2) / k
            ap = rd.number(ang, 'angle.mpe_per_m', min=0.0, max=1e-3) / k
            angle_rad = None
        else:
            rd.fail('angle', 'mpe_arcsec, or mpe_const_m and mpe_per_m (transverse)')
        self.noise = TrackerNoise(
            range_const=rc / k * noise_scale, range_per_m=rp / k * noise_scale,
            angle_rad=(angle_rad or 0.0) * noise_scale,
            angle_const=None if ac is None else ac * noise_scale,
            angle_per_m=None if ap is None else ap * noise_scale,
            min_range=rd.number(lim, 'limits.min_range_m', default=0.5, min=0.0),
            max_range=rd.number(lim, 'limits.max_range_m', default=80.0, positive=True),
            max_elevation=np.deg2rad(rd.number(lim, 'limits.max_elevation_deg', default=145.0,
                                               positive=True)))
        self.point_time_s = rd.number(tim, 'timing.point_time_s', default=2.0, positive=True)
        self.ics_point_time_s = rd.number(tim, 'timing.ics_point_time_s', default=0.5,
                                          positive=True)
        self.slew_s = rd.number(tim, 'timing.slew_s', default=0.5, min=0.0)

    def in_range(self, points_tracker) -> np.ndarray:
        """(N,) bool: range within the limits and elevation inside the head's tilt range."""
        r, _, el = spherical_from_cartesian(points_tracker).T
        return (r >= self.noise.min_range) & (r <= self.noise.max_range) & \
            (np.abs(el) <= self.noise.max_elevation)

    def measure(self, points_tracker, rng: np.random.Generator, *, target_id=None,
                station: int = 1, kind=0, gross=None) -> dict[str, np.ndarray]:
        """Measure the true target centres ``points_tracker`` (N, 3) m in ``tracker_<k>``.

        ``gross`` is an optional (N,) range offset (m) added to model gross errors.
        Returns a dict of (N,) arrays named as the PointCloud2 fields of
        ``/tracker/measurements``.
        """
        p = np.asarray(points_tracker, dtype=np.float64).reshape(-1, 3)
        n = p.shape[0]
        r0, az0, el0 = spherical_from_cartesian(p).T
        s_r, s_a = self.noise.sigmas(r0)
        r = r0 + s_r * rng.standard_normal(n)
        az = az0 + s_a * rng.standard_normal(n)
        el = el0 + s_a * rng.standard_normal(n)
        if gross is not None:
            r = r + np.asarray(gross, dtype=np.float64).reshape(n)
        xyz = cartesian_from_spherical(np.stack([r, az, el], axis=1))
        C = cartesian_covariance(xyz, np.stack(np.broadcast_arrays(s_r, s_a, s_a), axis=1))
        out = {'x': xyz[:, 0], 'y': xyz[:, 1], 'z': xyz[:, 2], 'range': r, 'az': az,
               'el': el, 'cov_xx': C[:, 0, 0], 'cov_xy': C[:, 0, 1], 'cov_xz': C[:, 0, 2],
               'cov_yy': C[:, 1, 1], 'cov_yz': C[:, 1, 2], 'cov_zz': C[:, 2, 2],
               'sigma_range': s_r, 'sigma_az': s_a, 'sigma_el': s_a.copy(),
               'target_id': np.broadcast_to(np.asarray(
                   0 if target_id is None else target_id, dtype=np.uint32), (n,)).copy(),
               'station': np.full(n, station, dtype=np.uint32),
               'kind': np.broadcast_to(np.asarray(kind, dtype=np.uint8), (n,)).copy()}
        return out


def covariances_from_rows(rows: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 3, 3) covariance matrices from the ``cov_*`` fields of measurement rows."""
    n = len(rows['cov_xx'])
    C = np.empty((n, 3, 3))
    C[:, 0, 0], C[:, 1, 1], C[:, 2, 2] = rows['cov_xx'], rows['cov_yy'], rows['cov_zz']
    C[:, 0, 1] = C[:, 1, 0] = rows['cov_xy']
    C[:, 0, 2] = C[:, 2, 0] = rows['cov_xz']
    C[:, 1, 2] = C[:, 2, 1] = rows['cov_yz']
    return C


def fit_pose(points_child, points_parent, cov_parent, cov_child=None):
    """``T_parent_child`` from corresponding points by Umeyama, with its 6x6 covariance.

    Parameters
    ----------
    points_child : (N, 3) known coordinates in the child frame (e.g. ICS nests, m).
    points_parent : (N, 3) the measured coordinates in the parent frame.
    cov_parent : (N, 3, 3) covariances of the measurements (m^2).
    cov_child : optional (N, 3, 3) or scalar variance of the known coordinates.

    Returns ``T`` (4x4) and ``cov`` (6x6, REP 103 order of the parent-frame perturbation):
    the first-order (sandwich) covariance of the unweighted least-squares estimator.
    """
    q = np.asarray(points_child, dtype=np.float64).reshape(-1, 3)
    p = np.asarray(points_parent, dtype=np.float64).reshape(-1, 3)
    _, R, t = umeyama(q, p)
    T = make_transform(R, t)
    Rq = q @ R.T
    n = q.shape[0]
    J = np.zeros((n, 3, 6))
    J[:, :, :3] = np.eye(3)
    x, y, z = Rq[:, 0], Rq[:, 1], Rq[:, 2]          # -[R q]x, row by row
    J[:, 0, 4], J[:, 0, 5] = z, -y
    J[:, 1, 3], J[:, 1, 5] = -z, x
    J[:, 2, 3], J[:, 2, 4] = y, -x
    C = np.asarray(cov_parent, dtype=np.float64).reshape(n, 3, 3).copy()
    if cov_child is not None:
        Cc = np.asarray(cov_child, dtype=np.float64)
        Cc = Cc * np.eye(3) if Cc.ndim == 0 else Cc
        C = C + R @ Cc @ R.T
    Jt = np.transpose(J, (0, 2, 1))
    A = (Jt @ J).sum(0)
    B = (Jt @ C @ J).sum(0)
    Ai = np.linalg.inv(A)
    cov = Ai @ B @ Ai
    return T, 0.5 * (cov + cov.T)


def fit_pose_batch(points_child, points_parent, cov_parent):
    """:func:`fit_pose` of B epochs of the same N points at once (vectorised).

    ``points_child`` (N, 3); ``points_parent`` (B, N, 3); ``cov_parent`` (B, N, 3, 3).
    Returns ``T`` (B, 4, 4) and ``cov`` (B, 6, 6).
    """
    q = np.asarray(points_child, dtype=np.float64).reshape(-1, 3)
    P = np.asarray(points_parent, dtype=np.float64)
    B, n = P.shape[0], q.shape[0]
    mq, mp = q.mean(0), P.mean(1)                                  # (3,), (B, 3)
    Cross = np.einsum('bni,nj->bij', P - mp[:, None], q - mq)      # (B, 3, 3) a-b
    U, _, Vt = np.linalg.svd(Cross)
    d = np.sign(np.linalg.det(U) * np.linalg.det(Vt))
    D = np.broadcast_to(np.eye(3), (B, 3, 3)).copy()
    D[:, 2, 2] = d
    R = U @ D @ Vt
    t = mp - np.einsum('bij,j->bi', R, mq)
    T = np.broadcast_to(np.eye(4), (B, 4, 4)).copy()
    T[:, :3, :3], T[:, :3, 3] = R, t
    Rq = np.einsum('bij,nj->bni', R, q)                            # (B, N, 3)
    J = np.zeros((B, n, 3, 6))
    J[..., :3] = np.eye(3)
    x, y, z = Rq[..., 0], Rq[..., 1], Rq[..., 2]
    J[..., 0, 4], J[..., 0, 5] = z, -y
    J[..., 1, 3], J[..., 1, 5] = -z, x
    J[..., 2, 3], J[..., 2, 4] = y, -x
    Jt = np.swapaxes(J, -1, -2)
    A = (Jt @ J).sum(1)
    Bm = (Jt @ np.asarray(cov_parent, dtype=np.float64) @ J).sum(1)
    Ai = np.linalg.inv(A)
    cov = Ai @ Bm @ Ai
    return T, 0.5 * (cov + np.swapaxes(cov, -1, -2))
