"""Rigid transforms, similarity transforms and their uncertainty.

Conventions (docs/conventions.md):

* ``T_a_b`` is a 4x4 homogeneous matrix mapping coordinates in frame ``b`` into frame
  ``a``: ``p_a = T_a_b @ p_b``; ``T_a_c = T_a_b @ T_b_c``.
* Quaternions are ``q_xyzw`` (scalar last, as ROS and scipy).
* Pose perturbations and 6x6 pose covariances are ordered as REP 103: translation
  x, y, z then rotation about x, y, z, both expressed in the *parent* frame ``a``:
  ``T_a_b(true) = [[exp(dtheta) R, t + dt], [0, 1]]``.  This is the covariance a
  ``geometry_msgs/PoseWithCovariance`` carries.
* Units: metres and radians.
"""
from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from lsmetro_ros.errors import InputError

__all__ = [
    'as_points', 'check_transform', 'make_transform', 'invert', 'transform_points',
    'skew', 'exp_so3', 'log_so3', 'R_from_q_xyzw', 'q_xyzw_from_R', 'pose_from_xi',
    'xi_from_pose', 'boxplus', 'boxminus', 'interpolate_pose', 'compose_covariance',
    'invert_covariance', 'point_covariance_from_pose', 'rotation_angle',
]

#: A float64 array: what every function here returns (4x4, (N, 3), 6-vectors, 6x6 ...).
Array = npt.NDArray[np.float64]


def as_points(points: npt.ArrayLike, name: str = 'points') -> Array:
    """Coerce to a float64 (N, 3) array or raise an :class:`InputError` naming ``name``."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == 3:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(name, 'an (N, 3) array', f'shape {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise InputError(name, 'finite values', 'NaN or infinity')
    return arr


def check_transform(T: npt.ArrayLike, name: str = 'T', *, tol: float = 1e-6) -> Array:
    """Return ``T`` as a float64 4x4 rigid transform; raise naming ``name`` otherwise."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise InputError(name, 'a 4x4 matrix', f'shape {T.shape}')
    if not np.all(np.isfinite(T)):
        raise InputError(name, 'finite values', 'NaN or infinity')
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > tol or np.linalg.det(R) < 0:
        raise InputError(name, 'a proper rotation in T[:3, :3]', 'a non-orthonormal block')
    if np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]).max() > tol:
        raise InputError(name, 'last row [0, 0, 0, 1]', T[3].tolist())
    return T


def make_transform(R: npt.ArrayLike, t: npt.ArrayLike) -> Array:
    """4x4 from a 3x3 rotation ``R`` and translation ``t`` (3,)."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64)
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert(T_a_b: npt.ArrayLike) -> Array:
    """``T_b_a`` from ``T_a_b`` (rigid)."""
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    R = T_a_b[:3, :3]
    return make_transform(R.T, -R.T @ T_a_b[:3, 3])


def transform_points(T_a_b: npt.ArrayLike, points_b: npt.ArrayLike) -> Array:
    """Map ``points_b`` (N, 3) in frame b into frame a with ``T_a_b`` (4x4, rigid or Sim3)."""
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    pts = np.asarray(points_b, dtype=np.float64)
    out: Array = pts @ T_a_b[:3, :3].T + T_a_b[:3, 3]
    return out


def skew(v: npt.ArrayLike) -> Array:
    """The 3x3 cross-product matrix ``[v]x`` (``skew(a) @ b == cross(a, b)``)."""
    x, y, z = np.asarray(v, dtype=np.float64).reshape(3)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def exp_so3(rotvec: npt.ArrayLike) -> Array:
    """Rotation matrix of a rotation vector (axis * angle, radians), (3,) or (N, 3)."""
    return Rotation.from_rotvec(np.asarray(rotvec, dtype=np.float64)).as_matrix()


def log_so3(R: npt.ArrayLike) -> Array:
    """Rotation vector (3,) of a rotation matrix (or (N, 3) of (N, 3, 3))."""
    return Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_rotvec()


def rotation_angle(R: npt.ArrayLike) -> float:
    """The angle (radians) of rotation ``R``."""
    c = (np.trace(np.asarray(R, dtype=np.float64)) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def R_from_q_xyzw(q_xyzw: npt.ArrayLike, *, tol: float = 1e-6) -> Array:
    """Rotation matrix from a unit quaternion ``q_xyzw``; a non-unit one is refused."""
    q = np.asarray(q_xyzw, dtype=np.float64).reshape(-1)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise InputError('q_xyzw', 'a finite (4,) quaternion', q)
    n = np.linalg.norm(q)
    if abs(n - 1.0) > tol:
        raise InputError('q_xyzw', 'a unit quaternion', f'norm {n:.9g}')
    return Rotation.from_quat(q / n).as_matrix()


def q_xyzw_from_R(R: npt.ArrayLike) -> Array:
    """Unit quaternion ``q_xyzw`` (w >= 0) of rotation matrix ``R``."""
    q = Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_quat()
    return q if q[3] >= 0 else -q


def pose_from_xi(xi: npt.ArrayLike) -> Array:
    """4x4 from a 6-vector ``[t_x, t_y, t_z, r_x, r_y, r_z]`` (translation, rotation vector)."""
    xi = np.asarray(xi, dtype=np.float64).reshape(6)
    return make_transform(exp_so3(xi[3:]), xi[:3])


def xi_from_pose(T: npt.ArrayLike) -> Array:
    """Inverse of :func:`pose_from_xi`."""
    T = np.asarray(T, dtype=np.float64)
    return np.concatenate([T[:3, 3], log_so3(T[:3, :3])])


def boxplus(T_a_b: npt.ArrayLike, delta: npt.ArrayLike) -> Array:
    """Apply the perturbation ``delta`` = [dt, dtheta] (parent frame, REP 103 order)."""
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    delta = np.asarray(delta, dtype=np.float64).reshape(6)
    return make_transform(exp_so3(delta[3:]) @ T_a_b[:3, :3], T_a_b[:3, 3] + delta[:3])


def boxminus(T_a_b: npt.ArrayLike, T0_a_b: npt.ArrayLike) -> Array:
    """The perturbation ``delta`` with ``boxplus(T0_a_b, delta) == T_a_b``."""
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    T0_a_b = np.asarray(T0_a_b, dtype=np.float64)
    dR = T_a_b[:3, :3] @ T0_a_b[:3, :3].T
    return np.concatenate([T_a_b[:3, 3] - T0_a_b[:3, 3], log_so3(dR)])


def interpolate_pose(T0: npt.ArrayLike, T1: npt.ArrayLike, alpha: float) -> Array:
    """Pose at fraction ``alpha`` in [0, 1] from ``T0`` to ``T1``: SLERP and linear."""
    T0 = np.asarray(T0, dtype=np.float64)
    T1 = np.asarray(T1, dtype=np.float64)
    dR = T1[:3, :3] @ T0[:3, :3].T
    R = exp_so3(alpha * log_so3(dR)) @ T0[:3, :3]
    t = (1.0 - alpha) * T0[:3, 3] + alpha * T1[:3, 3]
    return make_transform(R, t)


def log_so3_fast(R: Array) -> Array:
    """:func:`log_so3` of one matrix by the axis-angle formula, a tenth of scipy's time per
    call (the globalizer's pose buffer; :func:`log_so3` near pi, where the formula loses
    digits). Equal to :func:`log_so3` to ~1e-12 rad, not to the bit: the simulation keeps
    :func:`log_so3`, so its recorded bags stay the same."""
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = math.sqrt(w @ w)
    th = math.atan2(s, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0))
    if th > 3.0:
        return log_so3(R)
    return w if s < 1e-300 else w * (th / s)


def exp_so3_fast(v: Array) -> Array:
    """:func:`exp_so3` of one rotation vector (Rodrigues), for the same hot path."""
    th = math.sqrt(v @ v)
    K = skew(v)
    if th < 1e-6:       # series to 3rd order: exact to double precision here
        return np.eye(3) + (1.0 - th * th / 6.0) * K + (0.5 - th * th / 24.0) * (K @ K)
    return np.eye(3) + (math.sin(th) / th) * K + ((1.0 - math.cos(th)) / (th * th)) * (K @ K)


def interpolate_pose_fast(T0: Array, T1: Array, alpha: float) -> Array:
    """:func:`interpolate_pose` on :func:`log_so3_fast` / :func:`exp_so3_fast`."""
    dR = T1[:3, :3] @ T0[:3, :3].T
    R = exp_so3_fast(alpha * log_so3_fast(dR)) @ T0[:3, :3]
    return make_transform(R, (1.0 - alpha) * T0[:3, 3] + alpha * T1[:3, 3])


def boxminus_fast(T_a_b: Array, T0_a_b: Array) -> Array:
    """:func:`boxminus` on :func:`log_so3_fast`."""
    return np.concatenate([T_a_b[:3, 3] - T0_a_b[:3, 3],
                           log_so3_fast(T_a_b[:3, :3] @ T0_a_b[:3, :3].T)])


def _compose_jacobians(T_a_b: Array, T_b_c: Array) -> tuple[Array, Array]:
    """Jacobians of ``T_a_c = T_a_b @ T_b_c`` w.r.t. the two perturbations (6x6 each)."""
    R_ab = T_a_b[:3, :3]
    t_bc = T_b_c[:3, 3]
    J1 = np.eye(6)
    J1[:3, 3:] = -skew(R_ab @ t_bc)
    J2 = np.zeros((6, 6))
    J2[:3, :3] = R_ab
    J2[3:, 3:] = R_ab
    return J1, J2


def compose_covariance(T_a_b: npt.ArrayLike, cov_a_b: npt.ArrayLike, T_b_c: npt.ArrayLike,
                       cov_b_c: npt.ArrayLike) -> tuple[Array, Array]:
    """``T_a_c = T_a_b @ T_b_c`` with its 6x6 covariance (independent inputs, first order).

    Each covariance is of the parent-frame perturbation (see module docstring).
    """
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    T_b_c = np.asarray(T_b_c, dtype=np.float64)
    J1, J2 = _compose_jacobians(T_a_b, T_b_c)
    cov = J1 @ np.asarray(cov_a_b) @ J1.T + J2 @ np.asarray(cov_b_c) @ J2.T
    return T_a_b @ T_b_c, 0.5 * (cov + cov.T)


def invert_covariance(T_a_b: npt.ArrayLike, cov_a_b: npt.ArrayLike) -> tuple[Array, Array]:
    """``T_b_a`` and its 6x6 covariance from ``T_a_b`` and its covariance (first order)."""
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    R = T_a_b[:3, :3]
    t = T_a_b[:3, 3]
    # T_b_a = [R^T, -R^T t]; delta_b = J delta_a
    J = np.zeros((6, 6))
    J[:3, :3] = -R.T
    J[:3, 3:] = -R.T @ skew(t)
    J[3:, 3:] = -R.T
    cov = J @ np.asarray(cov_a_b) @ J.T
    return invert(T_a_b), 0.5 * (cov + cov.T)


def point_covariance_from_pose(T_a_b: npt.ArrayLike, cov_a_b: npt.ArrayLike,
                               points_b: npt.ArrayLike,
                               cov_points_b: npt.ArrayLike | None = None) -> Array:
    """(N, 3, 3) covariance of ``T_a_b @ p_b`` from the pose covariance (and points').

    ``points_b`` is (N, 3) in metres; ``cov_points_b`` an optional (N, 3, 3) or (3, 3).
    """
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    pts = np.asarray(points_b, dtype=np.float64).reshape(-1, 3)
    R = T_a_b[:3, :3]
    cov_a_b = np.asarray(cov_a_b, dtype=np.float64)
    p_rot = pts @ R.T  # R p, (N, 3)
    # d(p_a) = dt - [R p]x dtheta
    S = np.zeros((pts.shape[0], 3, 3))
    S[:, 0, 1], S[:, 0, 2] = -p_rot[:, 2], p_rot[:, 1]
    S[:, 1, 0], S[:, 1, 2] = p_rot[:, 2], -p_rot[:, 0]
    S[:, 2, 0], S[:, 2, 1] = -p_rot[:, 1], p_rot[:, 0]
    J = np.concatenate([np.broadcast_to(np.eye(3), S.shape), -S], axis=2)  # (N, 3, 6)
    cov: Array = J @ cov_a_b @ np.transpose(J, (0, 2, 1))
    if cov_points_b is not None:
        C = np.asarray(cov_points_b, dtype=np.float64)
        cov = cov + R @ C @ R.T
    return cov
