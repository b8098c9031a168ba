"""The metric tool's plate as a shared plane: a better estimate of the scans' relative tilt.

Every scan of one placement of the metric tool sees, around its sphere, a patch of the same
carbon-fibre plate.  The ICS pose error of a scan is dominated by rotation (nests a few cm
apart, tracker angles at metres) and, through the lever arm to the sphere, moves the sphere
sideways - the largest term of a sphere distance's error.  A rotation about an axis in the
plate tilts the plate patch the scan sees, which the scan measures to ~1e-5 rad; so requiring
all scans of a placement to see *one* plane (normal and offset unknown) estimates their
relative tilts and heights far better than the pose shots alone (rotations about the plate
normal and shifts within the plate stay as the pose shots give them).

Model (linear, per placement): unknowns the 6-vector corrections ``delta_k`` of the pose
shots ``T_station_ics`` (prior: their covariance), the plane normal (2 tangent parameters)
and offset; per scan two normal equations and one offset equation, with noise from the
plane fit plus the plate's flatness (``flatness_rad`` tilt and ``flatness_m`` offset between
patches, config/verify/rlshs.yaml).  The posterior corrections and their *joint* covariance
replace the pose links in :func:`lsmetro_ros.core.verify.propagate_chain`.  The calibration
and field terms are left as they were (they are nearly common to the scans of a placement,
which all look at the plate from about the same direction).
"""
from __future__ import annotations

import numpy as np

from lsmetro_ros.core.se3 import boxplus, skew
from lsmetro_ros.errors import DegenerateError


def fit_plate(points_scanner, centres_scanner, *, radius: float, clearance_m: float = 0.004,
              threshold_m: float = 6e-5, min_points: int = 300, seed: int = 0):
    """The dominant plane of a scan away from its spheres (scanner frame).

    Returns ``(point (3,), normal (3,), cov_normal (3, 3), var_offset)`` or None.
    """
    import open3d as o3d

    p = np.asarray(points_scanner, dtype=np.float64)
    keep = np.ones(len(p), bool)
    for c in np.asarray(centres_scanner).reshape(-1, 3):
        keep &= np.linalg.norm(p - c, axis=1) > radius + clearance_m
    # what is left of the stem is no plane: RANSAC leaves it out
    p = p[keep]
    if len(p) < min_points:
        return None
    o3d.utility.random.seed(int(seed))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    _, inl = pcd.segment_plane(distance_threshold=threshold_m, ransac_n=3, num_iterations=300)
    q = p[np.asarray(inl)]
    if len(q) < min_points:
        return None
    m = q.mean(axis=0)
    _, sv, Vt = np.linalg.svd(q - m, full_matrices=False)
    n = Vt[2]
    sigma2 = sv[2] ** 2 / max(len(q) - 3, 1)
    cov_n = sigma2 * (np.outer(Vt[0], Vt[0]) / sv[0] ** 2 + np.outer(Vt[1], Vt[1]) / sv[1] ** 2)
    return m, n, cov_n, sigma2 / len(q)


def refine_poses(scans: list[dict], *, flatness_rad: float, flatness_m: float):
    """Posterior pose shots of one placement from the shared plate plane.

    scans : one dict per scan with ``key`` (pose-shot key), ``T_world_station`` (4x4),
        ``T_station_ics`` (4x4), ``cov_station_ics`` (6x6), ``T_ics_scanner`` (4x4) and the
        plate ``point``, ``normal``, ``cov_normal``, ``var_offset`` (scanner frame).
    Returns ``(keys, {key: T_station_ics posterior}, P (6K, 6K) joint covariance)``.
    """
    keys = list(dict.fromkeys(s['key'] for s in scans))
    if len(keys) < 2:
        raise DegenerateError('plate aid: fewer than two pose shots in the placement')
    K = len(keys)
    kidx = {k: i for i, k in enumerate(keys)}
    prior = {s['key']: np.asarray(s['cov_station_ics']) for s in scans}
    T_k = {s['key']: np.asarray(s['T_station_ics']) for s in scans}
    nw, pw = [], []
    for s in scans:
        T_ws = s['T_world_station'] @ s['T_station_ics'] @ s['T_ics_scanner']
        nw.append(T_ws[:3, :3] @ s['normal'])
        pw.append(T_ws[:3, :3] @ s['point'] + T_ws[:3, 3])
    nw, pw = np.array(nw), np.array(pw)
    nw *= np.sign(nw @ nw[0])[:, None]
    n0 = nw.mean(axis=0)
    n0 /= np.linalg.norm(n0)
    B = np.linalg.svd(np.eye(3) - np.outer(n0, n0))[0][:, :2]
    d0 = float(np.mean(pw @ n0))
    nx = 6 * K + 3                      # deltas, plane tangent (2), offset (1)
    A_rows, b_rows, w_rows = [], [], []
    for j, s in enumerate(scans):
        k = kidx[s['key']]
        R_ws = s['T_world_station'][:3, :3]
        R_si = s['T_station_ics'][:3, :3]
        T_is = s['T_ics_scanner']
        sign = 1.0 if nw[j] @ (R_ws @ R_si @ T_is[:3, :3] @ s['normal']) > 0 else -1.0
        m = R_si @ T_is[:3, :3] @ (sign * s['normal'])           # normal, station frame
        x = T_is[:3, :3] @ s['point'] + T_is[:3, 3]              # plate point, ics frame
        Rx = R_si @ x
        # normal: B^T (n_w - R_ws [m]x dtheta) - a = B^T n0 (= 0)
        An = np.zeros((2, nx))
        An[:, 6 * k + 3:6 * k + 6] = -B.T @ R_ws @ skew(m)
        An[:, 6 * K:6 * K + 2] = -np.eye(2)
        bn = -B.T @ (nw[j] - n0)
        Cn = B.T @ (R_ws @ R_si @ T_is[:3, :3]) @ s['cov_normal'] @ (
            R_ws @ R_si @ T_is[:3, :3]).T @ B + np.eye(2) * flatness_rad ** 2
        # offset: n0 . (p_w + R_ws (dt - [R x]x dtheta)) + (B a) . p_w - d = 0
        Ao = np.zeros((1, nx))
        Ao[0, 6 * k:6 * k + 3] = n0 @ R_ws
        Ao[0, 6 * k + 3:6 * k + 6] = -n0 @ R_ws @ skew(Rx)
        Ao[0, 6 * K:6 * K + 2] = B.T @ pw[j]
        Ao[0, 6 * K + 2] = -1.0
        bo = np.array([d0 - n0 @ pw[j]])
        Co = np.array([[s['var_offset'] + flatness_m ** 2]])
        for A, b, C in ((An, bn, Cn), (Ao, bo, Co)):
            W = np.linalg.inv(C)
            A_rows.append(A)
            b_rows.append(b)
            w_rows.append(W)
    N = np.zeros((nx, nx))
    g = np.zeros(nx)
    for k, key in enumerate(keys):
        Wp = np.linalg.inv(prior[key])
        N[6 * k:6 * k + 6, 6 * k:6 * k + 6] += Wp
    for A, b, W in zip(A_rows, b_rows, w_rows, strict=True):
        N += A.T @ W @ A
        g += A.T @ W @ b
    N[6 * K:, 6 * K:] += np.eye(3) * 1e-12      # the plane is free; keep N regular
    P = np.linalg.inv(N)
    x = P @ g
    post = {key: boxplus(T_k[key], x[6 * kidx[key]:6 * kidx[key] + 6]) for key in keys}
    Pd = P[:6 * K, :6 * K]
    return keys, post, 0.5 * (Pd + Pd.T)
