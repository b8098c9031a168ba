"""Calibration speed: sphere fits on a ~200k-point scan with clutter, and each method.

One simulated ``rlshs-mnct`` cell (seed 0); the scanner grid is refined so that one scan
holds about ``--points`` points (8 balls, the MNCT's background plate, sparse outliers).
Reported, each the median over ``--trials``:

* ``sphere_fit_s``: :func:`lsmetro_ros.core.sphere_fit.fit_spheres` on that scan (open3d
  denoising + RANSAC + refinement of all 8 balls) and ``per_sphere_s``;
* ``extract_s``: gathering the calibration run (every scan's sphere fits, the tracker
  measurements) from the events;
* ``calibration_s``: each method on the gathered run, and ``lsmetro_vs_conventional``, the
  ratio to the plain SVD method in the same run (the machine is shared: ratios travel).
"""
from __future__ import annotations

import statistics
import sys
import time


def add_arguments(parser) -> None:
    parser.add_argument('--trials', type=int, default=3, help='repetitions (median reported)')
    parser.add_argument('--points', type=int, default=200_000,
                        help='target points per scan (default 200000)')


def run(args) -> dict:
    import numpy as np

    from lsmetro_ros.core.calibration import calibrate, mnct_data_from_events
    from lsmetro_ros.core.sphere_fit import fit_spheres
    from lsmetro_ros.sim.cell import Cell

    say = (lambda s: None) if getattr(args, 'json', False) else \
        (lambda s: print(s, file=sys.stderr, flush=True))
    base = Cell('rlshs-mnct', seed=0)
    n0 = None
    for e in base.events('scanner'):
        if e.topic == '/scanner/points':
            n0 = len(e.payload['cloud'])
            break
    spacing = base.scanner.grid_spacing * np.sqrt(n0 / args.points)
    cell = Cell('rlshs-mnct', seed=0, grid_spacing_m=spacing)
    events = cell.events()
    clouds = [e.payload['cloud'] for e in events if e.topic == '/scanner/points']
    pts = np.stack([clouds[0][k].astype(float) for k in ('x', 'y', 'z')], axis=1)
    say(f'scan of {len(pts)} points (grid {spacing * 1e3:.4f} mm)')
    radius = 0.00635
    fit_spheres(pts, nominal_radius=radius, known_radius=True)  # warm-up (imports open3d)
    fit_t, n_found = [], 0
    for _ in range(args.trials):
        t = time.perf_counter()
        fits = fit_spheres(pts, nominal_radius=radius, known_radius=True)
        fit_t.append(time.perf_counter() - t)
        n_found = len(fits)
    say(f'sphere fit: {statistics.median(fit_t):.3f} s for {n_found} spheres')
    t = time.perf_counter()
    data = mnct_data_from_events(events, cell.certificates())
    extract = time.perf_counter() - t
    truth = None
    cal = {}
    for m in ('conventional', 'rlshs-mnct', 'lsmetro'):
        ts = []
        for _ in range(args.trials):
            t = time.perf_counter()
            calibrate(m, data, truth=truth)
            ts.append(time.perf_counter() - t)
        cal[m] = statistics.median(ts)
        say(f'{m}: {cal[m]:.3f} s')
    return {
        'scan_points': int(len(pts)), 'spheres_found': int(n_found), 'trials': args.trials,
        'sphere_fit_s': statistics.median(fit_t),
        'per_sphere_s': statistics.median(fit_t) / max(n_found, 1),
        'extract_s': extract, 'scans_in_run': len(clouds),
        'calibration_s': cal,
        'lsmetro_vs_conventional': cal['lsmetro'] / max(cal['conventional'], 1e-12),
    }
