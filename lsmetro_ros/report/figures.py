"""PNG figures of the verification reports (matplotlib, Agg backend, no display needed).

Every function takes the output path and plain arrays in SI units (the axes print m or mm,
labelled) and returns the path.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _ellipse(ax, centre_xy, cov_xy, *, scale: float, k: float = 2.0, **kw):
    from matplotlib.patches import Ellipse
    w, V = np.linalg.eigh(np.asarray(cov_xy, dtype=np.float64))
    w = np.clip(w, 0, None)
    ang = np.degrees(np.arctan2(V[1, 1], V[0, 1]))
    ax.add_patch(Ellipse(centre_xy, 2 * k * scale * np.sqrt(w[1]), 2 * k * scale * np.sqrt(w[0]),
                         angle=ang, fill=False, **kw))


def layout(path, *, stations: dict, gcps: dict | None = None, spheres: dict | None = None,
           scale: float | None = None, title: str = 'Layout') -> Path:
    """Top (x-y) and side (x-z) views of stations and points with 2-sigma ellipses.

    stations : ``{name: (T_world_station 4x4, cov 6x6)}``; gcps / spheres : ``{id: (xyz (3,),
    cov (3, 3))}`` in world (m).  The ellipses are magnified ``scale`` times (default: the
    largest becomes ~0.25 m), as printed in the title.
    """
    plt = _plt()
    pts = [(n, T[:3, 3], C[:3, :3]) for n, (T, C) in stations.items()]
    g = [(i, np.asarray(x), np.asarray(c)) for i, (x, c) in (gcps or {}).items()]
    s = [(i, np.asarray(x), np.asarray(c)) for i, (x, c) in (spheres or {}).items()]
    sig = [np.sqrt(np.max(np.linalg.eigvalsh(c))) for _, _, c in pts + g + s]
    sig = [v for v in sig if v > 0]
    if scale is None:
        scale = 0.125 / max(max(sig) if sig else 1e-5, 1e-9)
    fig, axes = plt.subplots(2, 1, figsize=(10, 7.5), gridspec_kw={'height_ratios': [2, 1]})
    for ax, (a, b), lab in ((axes[0], (0, 1), 'y'), (axes[1], (0, 2), 'z')):
        ix = np.ix_([a, b], [a, b])
        for n, p, C in pts:
            ax.plot(p[a], p[b], 'k^', ms=9)
            ax.annotate(n, (p[a], p[b]), textcoords='offset points', xytext=(5, 5), fontsize=8)
            _ellipse(ax, (p[a], p[b]), C[ix], scale=scale, color='k')
        for _, p, C in g:
            ax.plot(p[a], p[b], 'o', color='tab:blue', ms=3)
            _ellipse(ax, (p[a], p[b]), C[ix], scale=scale, color='tab:blue', lw=0.8)
        for _, p, C in s:
            ax.plot(p[a], p[b], 's', color='tab:red', ms=4)
            _ellipse(ax, (p[a], p[b]), C[ix], scale=scale, color='tab:red', lw=0.8)
        ax.set_xlabel('x (m)')
        ax.set_ylabel(f'{lab} (m)')
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(alpha=0.3)
    axes[0].set_title(f'{title}: stations (black), GCPs (blue), spheres (red); '
                      f'2-sigma ellipses x {scale:.0f}')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def error_bars(path, series: dict, *, limit_m: float | None = None,
               title: str = 'Sphere spacing errors') -> Path:
    """Errors with 2-sigma bars per distance for several methods.

    series : ``{label: [(tick label, error m, sigma m or None), ...]}`` (same ticks each).
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 4.5))
    n = len(series)
    for k, (lab, items) in enumerate(series.items()):
        x = np.arange(len(items)) + (k - (n - 1) / 2) * 0.25
        e = np.array([it[1] for it in items]) * 1e3
        s = np.array([it[2] if it[2] is not None else np.nan for it in items]) * 1e3
        ax.errorbar(x, e, yerr=2 * s, fmt='o', capsize=3, label=lab)
    ticks = [it[0] for it in next(iter(series.values()))] if series else []
    ax.set_xticks(range(len(ticks)), ticks, rotation=45, ha='right', fontsize=8)
    if limit_m is not None:
        for v in (limit_m, -limit_m):
            ax.axhline(v * 1e3, color='r', ls='--', lw=1)
    ax.axhline(0, color='k', lw=0.5)
    ax.set_ylabel('error (mm), bars 2 sigma predicted')
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def error_map(path, points_world, errors_m, *, title: str = 'Error over the volume',
              sigmas_m=None) -> Path:
    """Points (N, 3) m on the x-y plane coloured by their 3D error (mm); the side panel
    plots error against x (with the predicted 1-sigma if given)."""
    plt = _plt()
    p = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    e = np.asarray(errors_m, dtype=np.float64).ravel() * 1e3
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={'width_ratios': [2, 1]})
    sc = a0.scatter(p[:, 0], p[:, 1], c=e, s=20 + 40 * (p[:, 2] - p[:, 2].min() + 0.1),
                    cmap='viridis')
    fig.colorbar(sc, ax=a0, label='3D error (mm)')
    a0.set_xlabel('x (m)')
    a0.set_ylabel('y (m)')
    a0.set_title(title + ' (marker size ~ height)')
    a0.set_aspect('equal', adjustable='datalim')
    a1.plot(p[:, 0], e, 'o', ms=4, label='error')
    if sigmas_m is not None:
        a1.plot(p[:, 0], np.asarray(sigmas_m) * 1e3, 'x', ms=5, label='predicted 1 sigma')
    a1.set_xlabel('x (m)')
    a1.set_ylabel('mm')
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def normalised_histogram(path, z: dict, *, title: str = 'Normalised errors') -> Path:
    """Histograms of normalised errors per label against the N(0, 1) density."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    xs = np.linspace(-4, 4, 200)
    for lab, v in z.items():
        v = np.asarray(v, dtype=np.float64).ravel()
        ax.hist(v, bins=np.linspace(-4, 4, 17), density=True, alpha=0.45,
                label=f'{lab} (n={v.size}, rms {np.sqrt(np.mean(v ** 2)):.2f})')
    ax.plot(xs, np.exp(-xs ** 2 / 2) / np.sqrt(2 * np.pi), 'k', label='N(0, 1)')
    ax.set_xlabel('error / predicted sigma')
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def bars(path, categories, series: dict, *, ylabel: str = 'mm', title: str = '') -> Path:
    """Grouped bars: ``series = {label: values per category}`` (None drawn as missing)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4))
    n = len(series)
    w = 0.8 / max(n, 1)
    for k, (lab, vals) in enumerate(series.items()):
        v = np.array([np.nan if x is None else x for x in vals], dtype=np.float64)
        ax.bar(np.arange(len(categories)) + (k - (n - 1) / 2) * w, v, w, label=lab)
    ax.set_xticks(range(len(categories)), categories, rotation=20, ha='right', fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis='y')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
