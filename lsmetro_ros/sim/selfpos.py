"""Self-positioning of a handheld scanner on retro-reflective targets (numpy/scipy only).

A self-positioning handheld scanner (Chen et al. section 2.2: "The retro-reflective targets
(RRTs) ... are pasted on the object to facilitate the simultaneous measurement of 3-D surface
geometry and estimation of a model of positioning features for tracking") has no external
reference: every camera frame sees the RRTs near its footprint, its pose is the rigid fit of
those observations onto the target model built so far, and the targets seen for the first
time enter the model at that estimated pose.  A frame's pose error therefore carries into
the targets it adds, and the next frames are fitted onto them: the error of a point far along
the sweep is a random walk over the chain of overlapping frames, and it grows with the
distance from where the sweep started (Chen Fig. 6, 10(a): "as the distance rises, the error
grows").  Nothing here adds a length-proportional term; the growth comes out of the chain.

Model (per frame ``k`` with true pose ``T_world_frame[k]``):

* every RRT within ``view_radius_m`` of the frame's centre is observed in the frame's
  coordinates with isotropic noise ``target_sigma_m`` (1 sigma per coordinate);
* the frame's pose in the model is the least-squares rigid fit (Umeyama) of the observed
  targets that are already in the model onto their model positions (at least
  ``min_targets``, not collinear, else the tracking is lost:
  :class:`~lsmetro_ros.errors.DegenerateError`);
* every observed target's model position is the running mean of its observations mapped by
  the estimated frame poses (the model is refined as the sweep goes, no final bundle
  adjustment);
* the first frame defines the model frame: its estimated pose is its true pose, so model
  coordinates are world coordinates plus the accumulated error.

:func:`track` returns the estimated poses; ``E = T_model_frame_est @ inv(T_world_frame)``
maps a point acquired in that frame from its true world position to where the scanner
puts it (:func:`distort`, every point taking the error of the frame nearest to it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lsmetro_ros.errors import DegenerateError

__all__ = ['SelfPositioning', 'track', 'error_transforms', 'distort', 'grid_targets']


@dataclass
class SelfPositioning:
    """The self-positioning parameters of an instrument file (``self_positioning``)."""

    target_sigma_m: float
    view_radius_m: float
    frame_step_m: float
    min_targets: int = 4

    @classmethod
    def from_instrument(cls, spec, *, sigma_scale: float = 1.0) -> SelfPositioning:
        """From a scanner instrument file's ``self_positioning`` mapping; ``sigma_scale``
        multiplies the target noise (a what-if)."""
        from lsmetro_ros.io.schema import Reader as _Reader
        from lsmetro_ros.sim.instruments import instrument_spec

        spec = instrument_spec(spec, 'structured_light_scanner')
        rd = _Reader(spec.path)
        m = rd.mapping(spec.params, 'self_positioning')
        sig = rd.number(m, 'self_positioning.target_sigma_m', positive=True, max=1e-3)
        return cls(target_sigma_m=sig * float(sigma_scale),
                   view_radius_m=rd.number(m, 'self_positioning.view_radius_m', positive=True,
                                           max=2.0),
                   frame_step_m=rd.number(m, 'self_positioning.frame_step_m', positive=True,
                                          max=0.5),
                   min_targets=rd.integer(m, 'self_positioning.min_targets', default=4,
                                          min=3))


def _umeyama(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """4x4 rigid T with ``dst ~ T @ src`` (least squares), src/dst (N, 3)."""
    ms, md = src.mean(0), dst.mean(0)
    H = (src - ms).T @ (dst - md)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, md - R @ ms
    return T


def track(T_world_frame, targets_world, rng: np.random.Generator, sp: SelfPositioning
          ) -> np.ndarray:
    """Estimated poses ``T_model_frame`` (F, 4, 4) of a sweep of frames.

    Parameters
    ----------
    T_world_frame : (F, 4, 4) true frame poses (origin = the frame's footprint centre on the
        surface, metres), in sweep order.
    targets_world : (M, 3) true RRT positions (m).
    rng : the noise stream.
    sp : the scanner's self-positioning parameters.
    """
    T_wf = np.asarray(T_world_frame, dtype=np.float64)
    P = np.asarray(targets_world, dtype=np.float64)
    if T_wf.ndim != 3 or T_wf.shape[1:] != (4, 4):
        raise ValueError(f'T_world_frame: expected (F, 4, 4), got {T_wf.shape}')
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f'targets_world: expected (M, 3), got {P.shape}')
    msum = np.zeros_like(P)
    mcount = np.zeros(len(P))
    out = np.empty_like(T_wf)
    for k, T in enumerate(T_wf):
        seen = np.flatnonzero(np.linalg.norm(P - T[:3, 3], axis=1) <= sp.view_radius_m)
        R, t = T[:3, :3], T[:3, 3]
        obs = (P[seen] - t) @ R + sp.target_sigma_m * rng.standard_normal((len(seen), 3))
        if k == 0:
            T_est = T
        else:
            known = mcount[seen] > 0
            if known.sum() < sp.min_targets:
                raise DegenerateError(f'self-positioning lost at frame {k}: '
                                      f'{int(known.sum())} known targets in view '
                                      f'(< {sp.min_targets})')
            model = msum[seen[known]] / mcount[seen[known], None]
            sv = np.linalg.svd(model - model.mean(0), compute_uv=False)
            if sv[1] < 0.05 * sv[0]:
                raise DegenerateError(f'self-positioning lost at frame {k}: the known targets '
                                      'in view are (nearly) collinear')
            T_est = _umeyama(obs[known], model)
        out[k] = T_est
        msum[seen] += obs @ T_est[:3, :3].T + T_est[:3, 3]
        mcount[seen] += 1
    return out


def error_transforms(T_model_frame, T_world_frame) -> np.ndarray:
    """``E[k] = T_model_frame[k] @ inv(T_world_frame[k])`` (F, 4, 4): true world -> model."""
    from lsmetro_ros.core.se3 import invert
    return np.array([Tm @ invert(Tw) for Tm, Tw in zip(T_model_frame, T_world_frame,
                                                         strict=True)])


def distort(points_world, T_world_frame, E) -> np.ndarray:
    """Points (N, 3) placed by the scanner: each takes the error ``E`` of its nearest frame
    (by the frame's footprint centre), i.e. the frame that acquired it."""
    from scipy.spatial import cKDTree

    p = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    centres = np.asarray(T_world_frame)[:, :3, 3]
    _, k = cKDTree(centres).query(p)
    out = np.empty_like(p)
    for j in np.unique(k):
        m = k == j
        out[m] = p[m] @ E[j][:3, :3].T + E[j][:3, 3]
    return out


def grid_targets(T_world_plane, x_range, y_range, spacing_m: float) -> np.ndarray:
    """(M, 3) RRTs on a regular grid of a plane (its local x, y; metres)."""
    xs = np.arange(x_range[0], x_range[1] + 1e-9, spacing_m)
    ys = np.arange(y_range[0], y_range[1] + 1e-9, spacing_m)
    X, Y = np.meshgrid(xs, ys, indexing='ij')
    local = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size), np.ones(X.size)], axis=1)
    return (local @ np.asarray(T_world_plane).T)[:, :3]
