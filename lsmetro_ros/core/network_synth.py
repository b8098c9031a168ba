"""Synthetic tracker networks of any size (for tests and ``lsmetro bench field``).

Not the simulated cell (``lsmetro_ros.sim``): a minimal generator of the same measurement
model as :mod:`lsmetro_ros.core.network` (spherical observations with independent Gaussian
noise of a tracker spec), so that the adjustment can be exercised at sizes the cell does not
have (50 stations x 2000 GCPs).  Bars of ``per_bar`` GCPs each carry calibrated distances.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lsmetro_ros.core.network import Bars, TrackerObservations, spherical_from_cartesian
from lsmetro_ros.core.se3 import exp_so3, invert, make_transform

ARCSEC = np.pi / 180.0 / 3600.0


@dataclass
class SynthNetwork:
    """Truth and observations of a synthetic network (world = true station 1 frame)."""

    T_world_tracker: np.ndarray   # (S, 4, 4) true poses
    X_world: np.ndarray           # (N, 3) true GCPs, m
    obs: TrackerObservations      # noisy observations
    bars: Bars                    # calibrated lengths (noisy by their sigma)
    bar_members: list             # list of GCP index arrays, one per bar
    gross: np.ndarray             # (M, 3) bool: a gross error was added to this scalar


def at960_sigma(range_m):
    """(M, 3) sigmas of the AT960-MR spec read as MPE = 2 sigma (RLSHS §5.1).

    Range: (15 um + 6 um/m) / 2 split as the 3D spec; angles 1.7 arcsec / 2 each.
    """
    r = np.asarray(range_m, dtype=np.float64)
    s = np.empty(r.shape + (3,))
    s[..., 0] = (15e-6 + 6e-6 * r) / 2.0
    s[..., 1] = 1.7 * ARCSEC / 2.0
    s[..., 2] = 1.7 * ARCSEC / 2.0
    return s


def make_network(*, stations: int = 4, gcps: int = 40, per_bar: int = 8,
                 size=(14.0, 6.0, 3.0), bar_length: float = 1.0,
                 bar_sigma: float = 1e-6, visibility: float = 1.0,
                 max_range: float | None = None, gross_fraction: float = 0.0,
                 gross_range=(1e-3, 10e-3), seed: int = 0,
                 noise_seed: int | None = None) -> SynthNetwork:
    """A seeded network: trackers round a ``size`` (m) volume, GCPs on bars inside it.

    ``visibility`` is the fraction of GCPs each station sees (random, at least 6);
    ``max_range`` limits station-to-GCP distances (m).  ``gross_fraction`` of the
    (station, GCP) measurements get a gross error of uniform size in ``gross_range`` (m)
    along a random direction of the Cartesian point.  ``noise_seed`` (default ``seed``)
    seeds the measurement noise and gross errors alone: the same ``seed`` with another
    ``noise_seed`` is the same network measured again.
    """
    rng = np.random.default_rng(seed)
    size = np.asarray(size, dtype=np.float64)
    nbars = int(np.ceil(gcps / per_bar))
    X = []
    members = []
    for b in range(nbars):
        centre = rng.uniform([0.1, 0.1, 0.2], [0.9, 0.9, 0.8]) * size
        R = exp_so3(rng.normal(size=3))
        n = min(per_bar, gcps - b * per_bar)
        # nests along the bar, off-axis alternately (non-coplanar MDCC)
        s = np.linspace(-bar_length / 2, bar_length / 2, n)
        off = np.stack([s, 0.05 * np.cos(np.arange(n) * 2.1), 0.05 * np.sin(np.arange(n) * 1.3)],
                       axis=1)
        X.append(off @ R.T + centre)
        members.append(np.arange(b * per_bar, b * per_bar + n))
    X = np.concatenate(X)
    T = []
    for k in range(stations):
        ang = 2 * np.pi * k / stations + rng.normal(scale=0.2)
        pos = size / 2 + np.array([0.45 * size[0] * np.cos(ang), 0.45 * size[1] * np.sin(ang),
                                   0.0])
        pos[2] = rng.uniform(1.2, 1.8)
        R = exp_so3([rng.normal(scale=0.01), rng.normal(scale=0.01), rng.uniform(-np.pi, np.pi)])
        T.append(make_transform(R, pos))
    T = np.array(T)
    T_1_world = invert(T[0])
    T = np.einsum('ij,kjl->kil', T_1_world, T)
    X = X @ T_1_world[:3, :3].T + T_1_world[:3, 3]
    st, gc = [], []
    vis_rng = rng
    for k in range(stations):
        d = np.linalg.norm(X - T[k, :3, 3], axis=1)
        ok = np.ones(len(X), dtype=bool) if max_range is None else d <= max_range
        if visibility < 1.0:
            ok &= vis_rng.random(len(X)) < visibility
        if ok.sum() < 6:
            ok[np.argsort(d)[:6]] = True
        idx = np.flatnonzero(ok)
        st.append(np.full(idx.size, k))
        gc.append(idx)
    st, gc = np.concatenate(st), np.concatenate(gc)
    p = np.einsum('mji,mj->mi', T[st, :3, :3], X[gc] - T[st, :3, 3])
    if noise_seed is not None:
        rng = np.random.default_rng([seed, noise_seed])
    gross = np.zeros((st.size, 3), dtype=bool)
    if gross_fraction > 0:
        bad = rng.choice(st.size, size=max(1, int(round(gross_fraction * st.size))),
                         replace=False)
        u = rng.normal(size=(bad.size, 3))
        u /= np.linalg.norm(u, axis=1)[:, None]
        p[bad] += u * rng.uniform(*gross_range, size=bad.size)[:, None]
        gross[bad] = True
    rae_true = spherical_from_cartesian(p)
    sigma = at960_sigma(rae_true[:, 0])
    rae = rae_true + rng.normal(size=rae_true.shape) * sigma
    bi, bj, bl = [], [], []
    for m in members:
        for a in range(m.size):
            for b in range(a + 1, m.size):
                bi.append(m[a])
                bj.append(m[b])
                bl.append(np.linalg.norm(X[m[a]] - X[m[b]]))
    bl = np.asarray(bl) + rng.normal(size=len(bl)) * bar_sigma
    bars = Bars(bi, bj, bl, np.full(len(bl), bar_sigma))
    return SynthNetwork(T, X, TrackerObservations(st, gc, rae, sigma), bars, members, gross)


def to_rows(net: SynthNetwork, *, first_id: int = 1) -> dict[str, np.ndarray]:
    """The network's observations as ``/tracker/measurements`` rows (docs/interfaces.md).

    Stations are numbered 1..S, GCP ids ``first_id + index``; Cartesian values and
    covariances are propagated from the spherical ones as the tracker model does.
    """
    from lsmetro_ros.core.network import cartesian_covariance, cartesian_from_spherical

    o = net.obs
    p = cartesian_from_spherical(o.rae)
    C = cartesian_covariance(p, o.sigma)
    rows = {'x': p[:, 0], 'y': p[:, 1], 'z': p[:, 2], 'range': o.rae[:, 0],
            'az': o.rae[:, 1], 'el': o.rae[:, 2], 'cov_xx': C[:, 0, 0], 'cov_xy': C[:, 0, 1],
            'cov_xz': C[:, 0, 2], 'cov_yy': C[:, 1, 1], 'cov_yz': C[:, 1, 2],
            'cov_zz': C[:, 2, 2], 'sigma_range': o.sigma[:, 0], 'sigma_az': o.sigma[:, 1],
            'sigma_el': o.sigma[:, 2], 'target_id': (o.gcp + first_id).astype(np.uint32),
            'station': (o.station + 1).astype(np.uint32),
            'kind': np.zeros(len(o), dtype=np.uint8)}
    return rows


def calibrations(net: SynthNetwork, *, first_id: int = 1):
    """The bars of ``net`` as :class:`~lsmetro_ros.core.fieldbuild.BarCalibration` list."""
    from lsmetro_ros.core.fieldbuild import BarCalibration

    out = []
    b = net.bars
    for n, m in enumerate(net.bar_members):
        on = np.isin(b.i, m)
        pairs = [(int(b.i[q]) + first_id, int(b.j[q]) + first_id, float(b.length[q]),
                  float(b.sigma[q])) for q in np.flatnonzero(on)]
        out.append(BarCalibration(f'bar_{n + 1}', [int(i) + first_id for i in m], pairs))
    return out


def inject_gross_errors(rows: dict[str, np.ndarray], *, fraction: float = 0.02,
                        size_range=(1e-3, 10e-3), seed: int = 0, kind: int = 0):
    """Replace ``fraction`` of the GCP rows (kind ``kind``) by gross range errors.

    Each chosen row's range gets an offset of random sign and uniform size in ``size_range``
    (m), as the tracker model's ``gross`` option, and its Cartesian ``x y z`` follow; sigmas
    and covariances stay as reported.  Returns the new rows and the (K,) chosen row indices.
    """
    rows = {k: np.array(v, copy=True) for k, v in rows.items()}
    rng = np.random.default_rng([seed, 977])
    cand = np.flatnonzero(np.asarray(rows['kind']) == kind)
    n = max(1, int(round(fraction * cand.size))) if fraction > 0 else 0
    bad = np.sort(rng.choice(cand, size=n, replace=False)) if n else np.zeros(0, int)
    off = rng.uniform(*size_range, size=n) * rng.choice([-1.0, 1.0], size=n)
    r = rows['range'][bad] + off
    el, az = rows['el'][bad], rows['az'][bad]
    rows['range'][bad] = r
    rows['x'][bad] = r * np.cos(el) * np.cos(az)
    rows['y'][bad] = r * np.cos(el) * np.sin(az)
    rows['z'][bad] = r * np.sin(el)
    return rows, bad
