"""Covariance-weighted fusion of repeated measurements of one point.

The matrix-weighted linear minimum-variance estimate (Chen eq. 12-14; RLSHS §4):
``x = (sum C_k^-1)^-1 sum C_k^-1 x_k`` with covariance ``(sum C_k^-1)^-1``.
"""
from __future__ import annotations

import numpy as np

from lsmetro_ros.errors import InputError


def fuse_points(points, covariances):
    """Fuse K estimates of one point.

    Parameters
    ----------
    points : (K, 3) estimates, metres, all in one frame.
    covariances : (K, 3, 3) their covariances (m^2), positive definite.

    Returns
    -------
    x : (3,) fused point; cov : (3, 3) its covariance.
    """
    x = np.asarray(points, dtype=np.float64)
    C = np.asarray(covariances, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 1:
        raise InputError('points', 'a (K, 3) array with K >= 1', x.shape)
    if C.shape != (x.shape[0], 3, 3):
        raise InputError('covariances', f'shape ({x.shape[0]}, 3, 3)', C.shape)
    try:
        W = np.linalg.inv(C)
    except np.linalg.LinAlgError:
        raise InputError('covariances', 'positive-definite matrices', 'a singular one') from None
    info = W.sum(axis=0)
    cov = np.linalg.inv(info)
    xf = cov @ np.einsum('kij,kj->i', W, x)
    return xf, 0.5 * (cov + cov.T)


def measurement_covariance(jacobians, cov_params) -> np.ndarray:
    """First-order covariance of sensor measurements (Chen eq. 9-11): ``J_i V[dtheta_i] J_i^T``.

    jacobians : (K, 3, p) ``dM_i / dtheta_i`` of each sensor's measurement function at its
        parameters (e.g. range, azimuth, elevation of a tracker: p = 3).
    cov_params : (K, p, p) or (p, p) covariance of the parameters' noise.
    Returns (K, 3, 3) in the measurement's units squared.
    """
    J = np.asarray(jacobians, dtype=np.float64)
    if J.ndim == 2:
        J = J[None]
    if J.ndim != 3 or J.shape[1] != 3:
        raise InputError('jacobians', 'a (K, 3, p) array', J.shape)
    V = np.asarray(cov_params, dtype=np.float64)
    if V.shape == (J.shape[2], J.shape[2]):
        V = np.broadcast_to(V, (J.shape[0],) + V.shape)
    if V.shape != (J.shape[0], J.shape[2], J.shape[2]):
        raise InputError('cov_params', f'shape ({J.shape[0]}, {J.shape[2]}, {J.shape[2]})',
                         V.shape)
    C = J @ V @ np.transpose(J, (0, 2, 1))
    return 0.5 * (C + np.transpose(C, (0, 2, 1)))


def fuse_sensor_measurements(points, jacobians, cov_params):
    """Chen eq. 8-14: K sensors' measurements of one point, each covariance propagated from
    its parameters' noise (eq. 11), fused with the matrix weights of eq. 13.

    Returns the fused point (3,) and its covariance (3, 3) (eq. 14).
    """
    return fuse_points(points, measurement_covariance(jacobians, cov_params))
