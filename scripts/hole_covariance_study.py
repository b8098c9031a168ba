"""Monte Carlo check of the hole-centre covariance of fit_hole / fit_holes (core/features.py).

A plane patch sampled on a regular grid (spacing hx x hy, the hole at a random offset inside
one grid cell, normal noise ``sigma_n``, optional in-plane noise ``sigma_t``), a random pose;
per case: the RMS in-plane centre error against truth, the RMS predicted in-plane sigma and
the mean in-plane z^2 per dof (1 when the covariance is right; 2 dof per trial).

    .venv/bin/python scripts/hole_covariance_study.py --trials 40

``--demo DIR`` instead splits the key-feature chi-square of a finished ``lsmetro demo --out
DIR`` by kind and gives each hole's hole-fit share of its covariance (``fit_holes`` again on
the recorded ``/global/points``; the fit's covariance over the clouds that saw the hole).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from lsmetro_ros.core.features import fit_hole, fit_holes
from lsmetro_ros.core.se3 import transform_points
from lsmetro_ros.errors import DegenerateError

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from test_calib_synth import random_pose  # noqa: E402

CASES = [dict(r=3e-3, hx=1e-4), dict(r=3e-3, hx=1e-4, on_node=True), dict(r=1e-3, hx=1e-4),
         dict(r=5e-4, hx=1e-4), dict(r=6e-3, hx=1e-4), dict(r=12.5e-3, hx=1e-4),
         dict(r=3e-3, hx=2e-4), dict(r=3e-3, hx=5e-5), dict(r=3e-3, hx=1e-4, hy=1.4e-4),
         dict(r=3e-3, hx=1e-4, sigma_t=1e-5), dict(r=3e-3, hx=1e-4, sigma_t=3e-5)]


def patch(rng, *, r, hx, hy=None, sigma_n=1e-5, sigma_t=0.0, on_node=False):
    """(points (N, 3) m, true centre (3,) m, pose 4x4) of a square patch with one hole."""
    hy = hx if hy is None else hy
    half = max(0.01, 2.5 * r)
    U, V = np.meshgrid(np.arange(-half, half, hx), np.arange(-half, half, hy))
    uv = np.c_[U.ravel(), V.ravel()]
    c = np.array([0.001, -0.002]) + (0.0 if on_node else rng.uniform(0, 1, 2) * [hx, hy])
    uv = uv[np.linalg.norm(uv - c, axis=1) > r]
    uv = uv + sigma_t * rng.standard_normal(uv.shape)
    T = random_pose(rng, t_scale=0.1, angle=0.6)
    p = np.c_[uv, rng.normal(0, sigma_n, len(uv))]
    return transform_points(T, p), transform_points(T, np.array([[c[0], c[1], 0.0]]))[0], T


def run(fn: str, trials: int, seed: int, **kw):
    rng = np.random.default_rng(seed)
    errs, covs, z2, missed = [], [], [], 0
    for _ in range(trials):
        pts, c_true, T = patch(rng, **kw)
        try:
            f = fit_hole(pts, nominal_radius=kw['r']) if fn == 'fit_hole' else \
                fit_holes(pts, max_radius=0.02)[0]
        except (DegenerateError, IndexError):
            missed += 1
            continue
        R = T[:3, :3]
        e = (R.T @ (f.centre - c_true))[:2]
        C = (R.T @ f.cov_centre @ R)[:2, :2]
        errs.append(e)
        covs.append(C)
        z2.append(e @ np.linalg.solve(C, e))
    if not errs:
        return None, missed
    E = np.array(errs)
    return (1e6 * np.sqrt(np.mean(np.sum(E ** 2, 1))),
            1e6 * np.sqrt(np.trace(np.mean(covs, 0))), float(np.mean(z2) / 2)), missed


def demo_split(out: str) -> None:
    import json

    from scipy.stats import chi2

    from lsmetro_ros.core.feature_map import fit_cloud_features
    from lsmetro_ros.verify.inspection import clouds_from_bag

    def p2(stat, k):
        cdf = chi2.cdf(stat, k)
        return 2 * min(cdf, 1 - cdf)

    res = [f for f in json.loads(Path(out, 'report', 'results.json').read_text())['features']
           if 'error' in f]
    clouds, _ = clouds_from_bag(Path(out, 'bags', 'inspection_global'))
    fits = [f for c in clouds for f in fit_cloud_features(c['points_world'], sphere_radius=None)
            if f.kind == 'hole']
    for kind in ('sphere', 'hole'):
        s = sum(f['z2'] for f in res if f['kind'] == kind)
        k = 3 * sum(f['kind'] == kind for f in res)
        print(f'{kind}s: chi2 {s:.1f} on {k} dof (two-sided p {p2(s, k):.3g})')
    share, z2_4x = [], 0.0
    holes = [f for f in res if f['kind'] == 'hole']
    for f in holes:
        near = [g.cov_fit for g in fits if np.linalg.norm(g.centre - f['centre']) < 1e-3]
        C, e = np.array(f['cov']), np.array(f['error'])
        C_fit = np.linalg.inv(sum(np.linalg.inv(c) for c in near))
        share.append(np.trace(C_fit) / np.trace(C))
        z2_4x += e @ np.linalg.solve(C + 3 * C_fit, e)
    s_all, k_all = sum(f['z2'] for f in res), 3 * len(res)
    s_4x = s_all - sum(f['z2'] for f in holes) + z2_4x
    print(f'holes: hole-fit share of the covariance trace: median {np.median(share):.4f}, '
          f'max {np.max(share):.4f}')
    print(f'all: chi2 {s_all:.1f} on {k_all} dof (p {p2(s_all, k_all):.3g}); with the hole-fit '
          f'covariance x4: {s_4x:.1f} (p {p2(s_4x, k_all):.3g})')


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--trials', type=int, default=40)
    ap.add_argument('--seed', type=int, default=5)
    ap.add_argument('--fit', choices=['fit_hole', 'fit_holes', 'both'], default='both')
    ap.add_argument('--demo', metavar='DIR', help='split a finished demo\'s key features')
    a = ap.parse_args()
    if a.demo:
        demo_split(a.demo)
        return 0
    fns = ['fit_hole', 'fit_holes'] if a.fit == 'both' else [a.fit]
    print('| fit | case | centre error rms (um) | predicted (um) | z^2 per dof | missed |')
    print('|---|---|---|---|---|---|')
    for fn in fns:
        for kw in CASES:
            got, missed = run(fn, a.trials, a.seed, **kw)
            case = ', '.join(f'{k} {v:g}' if not isinstance(v, bool) else k
                             for k, v in kw.items())
            if got is None:
                print(f'| {fn} | {case} | - | - | - | {missed} |', flush=True)
            else:
                print(f'| {fn} | {case} | {got[0]:.2f} | {got[1]:.2f} | {got[2]:.2f} | '
                      f'{missed} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
