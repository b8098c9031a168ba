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
