"""Geometric primitives of the scene and vectorised ray casting (numpy only).

Every surface lives in one frame (the caller's, usually ``world``), lengths in metres.
``Sphere``, ``PlanePatch`` (a rectangle with circular through-holes of a given plate
thickness) and ``Cylinder`` (open lateral surface) each provide

* ``intersect(origins, dirs) -> t`` (N,) ray parameter of the first hit with ``t > 0``
  (``inf`` where the ray misses), for unit ``dirs``;
* ``normal_at(points) -> (N, 3)`` the outward unit normal.

:func:`ray_cast` finds the first hit over a list of surfaces (occlusion);
:func:`segment_clear` tells whether a line of sight is free.  The loops run over
surfaces, never over points.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ['Sphere', 'PlanePatch', 'Hole', 'Cylinder', 'ray_cast', 'segment_clear',
           'orthonormal_frame']

_EPS = 1e-9


def orthonormal_frame(normal, x_hint=None) -> np.ndarray:
    """A 3x3 rotation whose third column is ``normal`` and first is closest to ``x_hint``."""
    n = np.asarray(normal, dtype=np.float64).reshape(3)
    n = n / np.linalg.norm(n)
    hint = np.array([1.0, 0.0, 0.0]) if x_hint is None else np.asarray(x_hint, float)
    if abs(hint @ n) > 0.95 * np.linalg.norm(hint):
        hint = np.array([0.0, 1.0, 0.0]) if abs(n[1]) < 0.9 else np.array([0.0, 0.0, 1.0])
    ex = hint - (hint @ n) * n
    ex /= np.linalg.norm(ex)
    return np.column_stack([ex, np.cross(n, ex), n])


@dataclass
class Sphere:
    """A sphere: ``centre`` (3,) m, ``radius`` m."""

    centre: np.ndarray
    radius: float
    name: str = ''
    albedo: float = 0.8

    def __post_init__(self):
        self.centre = np.asarray(self.centre, dtype=np.float64).reshape(3)

    def bounds(self):
        """Axis-aligned bounding box ``(min, max)``."""
        return self.centre - self.radius, self.centre + self.radius

    def intersect(self, origins, dirs) -> np.ndarray:
        """Distance along each ray to the first hit (inf where it misses)."""
        oc = np.asarray(origins, dtype=np.float64) - self.centre
        b = np.einsum('ij,ij->i', oc, dirs) if oc.ndim == 2 else dirs @ oc
        c = np.einsum('...j,...j->...', oc, oc) - self.radius ** 2
        disc = b * b - c
        with np.errstate(invalid='ignore'):
            sq = np.sqrt(disc)
        t0 = -b - sq
        t1 = -b + sq
        t = np.where(t0 > _EPS, t0, np.where(t1 > _EPS, t1, np.inf))
        return np.where(disc >= 0, t, np.inf)

    def normal_at(self, points) -> np.ndarray:
        """Unit outward normals at surface ``points``."""
        d = np.asarray(points) - self.centre
        return d / np.linalg.norm(d, axis=-1, keepdims=True)


@dataclass
class Hole:
    """A circular through-hole of a :class:`PlanePatch`: centre ``uv`` (2,) m in the patch."""

    uv: np.ndarray
    diameter: float
    id: int = 0


@dataclass
class PlanePatch:
    """A rectangle ``size`` (w, h) m centred at ``centre`` with frame ``R`` (columns ex, ey, n).

    ``holes`` are circular through-holes; the plate has ``thickness`` (m) behind the face
    (along -n), so a hole shows a cylindrical wall of that depth.
    """

    centre: np.ndarray
    R: np.ndarray
    size: tuple[float, float]
    holes: list[Hole] = field(default_factory=list)
    thickness: float = 0.0
    name: str = ''
    albedo: float = 0.6
    two_sided: bool = True

    def __post_init__(self):
        self.centre = np.asarray(self.centre, dtype=np.float64).reshape(3)
        self.R = np.asarray(self.R, dtype=np.float64).reshape(3, 3)
        self._walls = [
            Cylinder(self.centre + self.R[:, :2] @ np.asarray(h.uv) - self.thickness
                     * self.R[:, 2], self.R[:, 2], h.diameter / 2, self.thickness,
                     name=f'{self.name}/hole{h.id}', albedo=0.3)
            for h in self.holes if self.thickness > 0]

    @property
    def normal(self) -> np.ndarray:
        """The face's unit normal (the third axis of its frame)."""
        return self.R[:, 2]

    def bounds(self):
        """Axis-aligned bounding box ``(min, max)``."""
        half = np.abs(self.R[:, 0]) * self.size[0] / 2 + np.abs(self.R[:, 1]) * self.size[1] / 2
        return self.centre - half, self.centre + half

    def hole_centres(self) -> np.ndarray:
        """(H, 3) hole centres on the face, in the scene frame."""
        if not self.holes:
            return np.zeros((0, 3))
        uv = np.array([h.uv for h in self.holes], dtype=np.float64)
        return self.centre + uv @ self.R[:, :2].T

    def _plane_local(self, origins, dirs, offset: float = 0.0):
        """Ray parameter and local (u, v) of each ray's hit with the face plane shifted by
        ``offset`` along the normal (``inf`` / 0 where parallel or behind)."""
        n = self.R[:, 2]
        denom = dirs @ n
        num = (self.centre + offset * n - origins) @ n
        with np.errstate(divide='ignore', invalid='ignore'):
            t = num / denom
        ok = (np.abs(denom) > _EPS) & (t > _EPS)
        if not self.two_sided:
            ok &= denom < 0
        t = np.where(ok, t, np.inf)
        hit = origins + np.where(ok, t, 0.0)[:, None] * dirs
        return t, (hit - self.centre) @ self.R[:, :2]

    def intersect(self, origins, dirs) -> np.ndarray:
        """Distance along each ray to the first hit (inf where it misses)."""
        origins = np.asarray(origins, dtype=np.float64)
        t, local = self._plane_local(origins, dirs)
        inside = (np.abs(local[:, 0]) <= self.size[0] / 2) & \
            (np.abs(local[:, 1]) <= self.size[1] / 2)
        in_hole = [((local - np.asarray(h.uv)) ** 2).sum(1) <= (h.diameter / 2) ** 2
                   for h in self.holes]
        for m in in_hole:
            inside &= ~m
        t = np.where(inside, t, np.inf)
        if self._walls:
            _, local_back = self._plane_local(origins, dirs, -self.thickness)
            for h, w, m in zip(self.holes, self._walls, in_hole, strict=True):
                # only rays that cross the hole's disc on the front or back plane can meet
                # its wall
                cand = m | (((local_back - np.asarray(h.uv)) ** 2).sum(1)
                            <= (h.diameter / 2) ** 2)
                if cand.any():
                    idx = np.flatnonzero(cand)
                    o = origins if origins.ndim == 1 else origins[idx]
                    t[idx] = np.minimum(t[idx], w.intersect(o, dirs[idx]))
        return t

    def normal_at(self, points) -> np.ndarray:
        """Unit normals at surface ``points`` (the hole walls where they are hit)."""
        pts = np.asarray(points, dtype=np.float64)
        nrm = np.broadcast_to(self.R[:, 2], pts.shape).copy()
        if not self._walls:
            return nrm
        local = (pts - self.centre) @ self.R
        for h, w in zip(self.holes, self._walls, strict=True):
            r = h.diameter / 2
            near = (((local[:, :2] - np.asarray(h.uv)) ** 2).sum(1) <= (r * 1.001) ** 2) & \
                (local[:, 2] < 1e-9)
            if near.any():
                rel = pts[near] - w.base
                radial = rel - (rel @ w.axis)[:, None] * w.axis
                nrm[near] = -radial / np.linalg.norm(radial, axis=1, keepdims=True)
        return nrm


@dataclass
class Cylinder:
    """An open finite cylinder: ``base`` (3,) m, unit ``axis``, ``radius`` and ``length`` m."""

    base: np.ndarray
    axis: np.ndarray
    radius: float
    length: float
    name: str = ''
    albedo: float = 0.6

    def __post_init__(self):
        self.base = np.asarray(self.base, dtype=np.float64).reshape(3)
        a = np.asarray(self.axis, dtype=np.float64).reshape(3)
        self.axis = a / np.linalg.norm(a)

    def bounds(self):
        """Axis-aligned bounding box ``(min, max)``."""
        ends = np.stack([self.base, self.base + self.length * self.axis])
        return ends.min(0) - self.radius, ends.max(0) + self.radius

    def intersect(self, origins, dirs) -> np.ndarray:
        """Distance along each ray to the first hit (inf where it misses)."""
        origins = np.asarray(origins, dtype=np.float64)
        a = self.axis
        oc = origins - self.base
        d_perp = dirs - (dirs @ a)[:, None] * a
        o_perp = oc - (oc @ a)[..., None] * a
        A = np.einsum('ij,ij->i', d_perp, d_perp)
        B = np.einsum('ij,...j->i', d_perp, o_perp) if o_perp.ndim == 1 else \
            np.einsum('ij,ij->i', d_perp, o_perp)
        C = np.einsum('...j,...j->...', o_perp, o_perp) - self.radius ** 2
        disc = B * B - A * C
        with np.errstate(invalid='ignore', divide='ignore'):
            sq = np.sqrt(disc)
            ts = [(-B - sq) / A, (-B + sq) / A]
        best = np.full(dirs.shape[0], np.inf)
        for t in ts[::-1]:
            axial = oc @ a + t * (dirs @ a)
            ok = (disc >= 0) & (A > _EPS) & (t > _EPS) & (axial >= 0) & (axial <= self.length)
            best = np.where(ok & (t < best), t, best)
        return best

    def normal_at(self, points) -> np.ndarray:
        """Unit radial normals at surface ``points``."""
        rel = np.asarray(points) - self.base
        radial = rel - (rel @ self.axis)[:, None] * self.axis
        return radial / np.linalg.norm(radial, axis=1, keepdims=True)


def ray_cast(origin, dirs, surfaces) -> tuple[np.ndarray, np.ndarray]:
    """First hit of each ray over ``surfaces`` (occlusion included).

    Parameters
    ----------
    origin : (3,) or (N, 3) ray origins (m); dirs : (N, 3) unit directions.
    surfaces : sequence of primitives with ``intersect``.

    Returns
    -------
    t : (N,) distance to the first hit (``inf`` for a miss);
    index : (N,) int index into ``surfaces`` (-1 for a miss).
    """
    dirs = np.asarray(dirs, dtype=np.float64)
    origins = np.asarray(origin, dtype=np.float64)
    if origins.ndim == 2 and origins.shape != dirs.shape:
        raise ValueError(f'origin: expected (3,) or {dirs.shape}, got {origins.shape}')
    t_best = np.full(dirs.shape[0], np.inf)
    idx = np.full(dirs.shape[0], -1, dtype=np.int64)
    for k, s in enumerate(surfaces):
        t = s.intersect(origins, dirs)
        closer = t < t_best
        t_best = np.where(closer, t, t_best)
        idx = np.where(closer, k, idx)
    return t_best, idx


def segment_clear(p0, p1, surfaces, *, margin: float = 0.02) -> np.ndarray:
    """True where the segments p0 -> p1 ((N, 3) or (3,)) meet none of ``surfaces``.

    The last ``margin`` metres before ``p1`` are ignored (the target's own nest or plate).
    """
    p1 = np.atleast_2d(np.asarray(p1, dtype=np.float64))
    p0 = np.broadcast_to(np.asarray(p0, dtype=np.float64), p1.shape)
    d = p1 - p0
    length = np.linalg.norm(d, axis=1)
    dirs = d / length[:, None]
    t, _ = ray_cast(p0, dirs, surfaces)
    return t >= length - margin
