"""The iGPS frame in the world frame from monuments (iGPS paper section 4.1 step 1, Table 1).

Each monument carries an iGPS receiver and an SMR nest at the same point: the laser tracker
(its frame = world, the field's datum) measures the SMRs, the iGPS measures the receivers at
its system rate.  Every monument's repeated measurements are fused (covariance-weighted
mean), then ``T_world_igps`` is the covariance-weighted rigid registration of the fused
iGPS points onto the fused tracker points (errors in both; core/registration.py), with its
6x6 covariance (REP 103 order, world-frame perturbation, m and rad).

The fusion treats the epochs as independent; errors that persist over the epochs of a
monument (an iGPS systematic, a nest offset) show as a variance factor above 1 of the
registration, and the reported covariance is scaled by ``max(1, variance_factor)`` (the
a-posteriori scaling, said so in ``covariance_scale``).  With 4 monuments the registration
has 6 degrees of freedom: that factor is itself uncertain (a chi-square of 6 dof).

Table 1's alignment error of one measurement is ``|T_world_igps p_igps - p_world|`` for a
single iGPS epoch of a monument against the monument's fused tracker position
(:func:`epoch_alignment_errors`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lsmetro_ros.core.fusion import fuse_points
from lsmetro_ros.core.registration import weighted_rigid
from lsmetro_ros.core.se3 import transform_points
from lsmetro_ros.errors import DegenerateError, InputError

#: ``kind`` of a monument row on ``/tracker/measurements`` (docs/interfaces.md)
KIND_MONUMENT = 4


@dataclass
class IgpsAlignment:
    """``T_world_igps`` (4x4, m) and its 6x6 covariance, with the registration's numbers.

    ids : monument ids used; points_world / points_igps : (N, 3) fused monument positions
    (m); cov_world / cov_igps : (N, 3, 3); residuals_world : (N, 3) ``p_world - T p_igps``;
    variance_factor, chi2, dof of the registration; covariance_scale : the factor applied
    to the a-priori covariance (``max(1, variance_factor)``).
    """

    T_world_igps: np.ndarray
    covariance: np.ndarray
    ids: list[int]
    points_world: np.ndarray
    points_igps: np.ndarray
    cov_world: np.ndarray
    cov_igps: np.ndarray
    residuals_world: np.ndarray
    variance_factor: float
    chi2: float
    dof: int
    covariance_scale: float
    info: dict = field(default_factory=dict)


def _series(name, m) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for i, (x, C) in m.items():
        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        C = np.asarray(C, dtype=np.float64).reshape(-1, 3, 3)
        if x.shape[0] != C.shape[0] or x.shape[0] == 0:
            raise InputError(f'{name}[{i}]', '(K, 3) points with (K, 3, 3) covariances, K >= 1',
                             f'{x.shape} and {C.shape}')
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(C))):
            raise InputError(f'{name}[{i}]', 'finite values', 'NaN or infinity')
        out[int(i)] = (x, C)
    return out


def align_igps(monuments_world: dict, monuments_igps: dict, *, min_monuments: int = 3,
               scale_by_variance_factor: bool = True) -> IgpsAlignment:
    """``T_world_igps`` from the monuments seen by both the tracker and the iGPS.

    monuments_world : ``{id: (points (K, 3) m, covariances (K, 3, 3) m^2)}``, the tracker's
        measurements of each monument's SMR in the world frame;
    monuments_igps : the same for the iGPS' measurements of each monument's receiver
        (igps frame), one row per epoch.
    Raises DegenerateError with fewer than ``min_monuments`` (>= 3) common monuments or
    nearly collinear ones.
    """
    if min_monuments < 3:
        raise InputError('min_monuments', 'at least 3', min_monuments)
    mw, mi = _series('monuments_world', monuments_world), _series('monuments_igps',
                                                                  monuments_igps)
    ids = sorted(set(mw) & set(mi))
    if len(ids) < min_monuments:
        raise DegenerateError(f'{len(ids)} monuments seen by both the tracker and the iGPS '
                              f'(< {min_monuments}): tracker {sorted(mw)}, iGPS {sorted(mi)}')
    fw = [fuse_points(*mw[i]) for i in ids]
    fi = [fuse_points(*mi[i]) for i in ids]
    A, CA = np.array([x for x, _ in fw]), np.array([c for _, c in fw])
    B, CB = np.array([x for x, _ in fi]), np.array([c for _, c in fi])
    reg = weighted_rigid(B, A, cov_b=CB, cov_a=CA)
    vf = float(reg.variance_factor)
    scale = max(1.0, vf) if scale_by_variance_factor and np.isfinite(vf) else 1.0
    return IgpsAlignment(
        T_world_igps=reg.T_a_b, covariance=reg.cov * scale, ids=ids, points_world=A,
        points_igps=B, cov_world=CA, cov_igps=CB, residuals_world=reg.residuals_a,
        variance_factor=vf, chi2=float(reg.chi2), dof=int(reg.dof), covariance_scale=scale,
        info={'epochs_igps': {i: int(mi[i][0].shape[0]) for i in ids},
              'shots_world': {i: int(mw[i][0].shape[0]) for i in ids},
              'condition': float(reg.condition)})


def epoch_alignment_errors(alignment: IgpsAlignment, monuments_igps: dict, *,
                           epochs_per_monument: int | None = 10) -> np.ndarray:
    """Table 1's 3D alignment errors (m): ``|T_world_igps p_igps - p_world|`` for single iGPS
    epochs of each monument (``epochs_per_monument`` spread evenly over the run; None: all)
    against the monument's fused tracker position.  Returns a flat (M,) array."""
    mi = _series('monuments_igps', monuments_igps)
    where = {i: k for k, i in enumerate(alignment.ids)}
    out = []
    for i in alignment.ids:
        x = mi[i][0]
        pick = np.arange(len(x)) if epochs_per_monument is None else \
            np.unique(np.linspace(0, len(x) - 1, min(int(epochs_per_monument), len(x)))
                      .astype(int))
        d = transform_points(alignment.T_world_igps, x[pick]) - alignment.points_world[where[i]]
        out.extend(np.linalg.norm(d, axis=1))
    return np.asarray(out, dtype=np.float64)


def monuments_from_rows(tracker_rows: dict, igps_rows: list[dict]) -> tuple[dict, dict]:
    """The monument series of :func:`align_igps` from message rows.

    tracker_rows : ``/tracker/measurements`` rows as one dict of (M,) arrays (``x y z
        cov_* target_id kind``, core/fieldbuild.rows_from_payloads); the rows of kind
        :data:`KIND_MONUMENT` are used, in the tracker's frame (taken as world);
    igps_rows : the ``/igps/receivers`` payloads (dicts of (N,) arrays ``x y z cov_*
        receiver_id``, igps frame), one per epoch; receivers whose id is a monument's are
        used.
    """
    def cov(p, k):
        return np.array([[p['cov_xx'][k], p['cov_xy'][k], p['cov_xz'][k]],
                         [p['cov_xy'][k], p['cov_yy'][k], p['cov_yz'][k]],
                         [p['cov_xz'][k], p['cov_yz'][k], p['cov_zz'][k]]], dtype=np.float64)

    world: dict[int, list] = {}
    r = tracker_rows
    for k in np.flatnonzero(np.asarray(r['kind']) == KIND_MONUMENT):
        world.setdefault(int(r['target_id'][k]), []).append(
            (np.array([r['x'][k], r['y'][k], r['z'][k]], dtype=np.float64), cov(r, k)))
    igps: dict[int, list] = {i: [] for i in world}
    for p in igps_rows:
        for k, rid in enumerate(np.asarray(p['receiver_id'])):
            if int(rid) in igps:
                igps[int(rid)].append((np.array([p['x'][k], p['y'][k], p['z'][k]], float),
                                       cov(p, k)))

    def pack(m):
        return {i: (np.array([x for x, _ in v]), np.array([c for _, c in v]))
                for i, v in m.items() if v}
    return pack(world), pack(igps)


__all__ = ['KIND_MONUMENT', 'IgpsAlignment', 'align_igps', 'epoch_alignment_errors',
           'monuments_from_rows']
