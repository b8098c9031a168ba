"""Helpers shared by the tests: small synthetic generators (not the simulator: just enough
to test the core without it) and the size switch of the reduced / full-size runs.

Imported as ``from _synth import ...``: pytest puts ``test/`` on ``sys.path`` (rootdir
``prepend`` import mode, no ``__init__.py``), so no test inserts paths itself.
"""
import os

import numpy as np

from lsmetro_ros.core.se3 import pose_from_xi


def ball_scan(rng, *, centre=(0.002, -0.003, 0.1), R=0.00635, sigma=12.5e-6, spacing=0.1e-3,
              max_angle_deg=70.0, plane_offset=None, plane_half=0.02, outlier_frac=0.05,
              n_balls=1, sep=0.02, radius_true=None):
    """A ball-top scan as a scanner looking along +z sees it (scanner frame, m).

    Noise ``sigma`` along the ray (z), a background plane behind the balls with their shadow
    cut out, and ``outlier_frac`` of uniform outliers in the bounding box.
    Returns (points (N, 3), true centres list, noiseless cap points list).
    """
    rt = R if radius_true is None else radius_true
    pts, cap, centres = [], [], []
    for k in range(n_balls):
        c = np.array(centre, float) + np.array([k * sep, 0, 0])
        centres.append(c)
        rho_max = rt * np.sin(np.radians(max_angle_deg))
        g = np.arange(-rho_max, rho_max + 1e-12, spacing)
        X, Y = np.meshgrid(g, g)
        X, Y = X.ravel(), Y.ravel()
        m = X ** 2 + Y ** 2 <= rho_max ** 2
        X, Y = X[m], Y[m]
        p = np.stack([X + c[0], Y + c[1], c[2] - np.sqrt(rt ** 2 - X ** 2 - Y ** 2)], axis=1)
        cap.append(p.copy())
        p[:, 2] += rng.normal(0, sigma, len(p))
        pts.append(p)
    zc = centre[2] + (plane_offset if plane_offset is not None else 1.3 * rt)
    g = np.arange(-plane_half, plane_half + 1e-12, spacing * 2)
    X, Y = np.meshgrid(g, g)
    P = np.stack([X.ravel() + centre[0], Y.ravel() + centre[1], np.full(X.size, zc)], axis=1)
    keep = np.ones(len(P), bool)
    for c in centres:
        keep &= np.hypot(P[:, 0] - c[0], P[:, 1] - c[1]) > rt
    P = P[keep]
    P[:, 2] += rng.normal(0, sigma, len(P))
    pts.append(P)
    allp = np.concatenate(pts)
    n_out = int(outlier_frac * len(allp))
    O = rng.uniform(allp.min(0), allp.max(0), (n_out, 3))
    allp = np.concatenate([allp, O])
    rng.shuffle(allp)
    return allp, centres, cap


def ray_noise_crlb(cap_points, centre, sigma):
    """CRLB (3, 3) of a known-radius centre for noise ``sigma`` along z (the ray)."""
    d = cap_points - centre
    u = d / np.linalg.norm(d, axis=1)[:, None]
    w = 1.0 / (sigma * np.abs(u[:, 2])) ** 2
    return np.linalg.inv((u * w[:, None]).T @ u)


def random_pose(rng, *, t_scale=0.5, angle=np.pi):
    """A random rigid 4x4 (rotation angle up to ``angle``)."""
    ax = rng.normal(size=3)
    ax /= np.linalg.norm(ax)
    return pose_from_xi(np.concatenate([rng.normal(0, t_scale, 3),
                                        ax * rng.uniform(0, angle)]))


def full_size() -> bool:
    """True under ``make test-full`` (``LSMETRO_FULL=1``, or ``--runslow``): the tests then use
    the paper-size runs instead of their reduced form."""
    return os.environ.get('LSMETRO_FULL') == '1'
