"""Field builder speed: the ``lsmetro`` bundle on a simulated network of any size.

``lsmetro bench field --stations 50 --gcps 2000 --json`` prints one JSON object:

* ``adjust_s``: wall time of :func:`lsmetro_ros.core.network.adjust_bundle` (Gauss-Newton to
  convergence, covariance of every station and GCP, redundancy numbers, w-tests; data
  snooping on, which on a clean network ends after the first pass), median of ``--repeat``;
* ``peak_memory_mb``: the peak of Python allocations (tracemalloc, numpy included) during
  one adjustment; ``rss_max_mb``: the process's maximum resident set size so far;
* ``dense_normal_equations_mb``: what a dense normal matrix of the same network would need
  (8 bytes x n^2), for comparison;
* the network: stations, GCPs, observations, bar distances, parameters, iterations,
  variance factor, RMS GCP error against the generator's truth (um).

The network (:mod:`lsmetro_ros.core.network_synth`): trackers round a ``--size`` volume,
GCPs on 8-nest bars of 1 m with all their calibrated distances, AT960-MR noise (MPE read
as 2 sigma); each station sees ``--visibility`` of the GCPs.  Start values are the truth
perturbed by 0.1 mm / 20 urad.  Targets (issue 4): 4 x 40 under 1 s; 50 x 2000 under 60 s.
"""
from __future__ import annotations

import resource
import time
import tracemalloc

import numpy as np


def add_arguments(parser) -> None:
    parser.add_argument('--stations', type=int, default=4, help='tracker stations')
    parser.add_argument('--gcps', type=int, default=40, help='GCPs (on 8-nest bars)')
    parser.add_argument('--visibility', type=float, default=None,
                        help='fraction of the GCPs each station sees (default 1 for <= 8 '
                             'stations, else 0.2)')
    parser.add_argument('--size', type=float, nargs=3, default=None, metavar=('X', 'Y', 'Z'),
                        help='volume (m); default 14 6 3, or 40 30 5 for > 8 stations')
    parser.add_argument('--repeat', type=int, default=3, help='timed repeats (median)')
    parser.add_argument('--seed', type=int, default=1)


def run(args) -> dict:
    from lsmetro_ros.core import network as nw
    from lsmetro_ros.core.network_synth import make_network
    from lsmetro_ros.core.se3 import boxplus

    S, N = int(args.stations), int(args.gcps)
    vis = args.visibility if args.visibility is not None else (1.0 if S <= 8 else 0.2)
    size = args.size or ((14.0, 6.0, 3.0) if S <= 8 else (40.0, 30.0, 5.0))
    net = make_network(stations=S, gcps=N, visibility=vis, size=size, seed=args.seed)
    rng = np.random.default_rng(args.seed + 1000)
    T0 = net.T_world_tracker.copy()
    for k in range(1, S):
        T0[k] = boxplus(T0[k], np.r_[rng.normal(scale=1e-4, size=3),
                                     rng.normal(scale=2e-5, size=3)])
    X0 = net.X_world + rng.normal(scale=1e-4, size=net.X_world.shape)
    times = []
    res = None
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        res = nw.adjust_bundle(net.obs, net.bars, T0, X0)
        times.append(time.perf_counter() - t0)
    tracemalloc.start()
    nw.adjust_bundle(net.obs, net.bars, T0, X0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    n_par = 6 * (S - 1) + 3 * N
    err = np.linalg.norm(res.X_world - net.X_world, axis=1)
    return {
        'stations': S, 'gcps': N, 'visibility': vis, 'observations': int(3 * len(net.obs)),
        'bar_distances': len(net.bars), 'parameters': n_par,
        'adjust_s': float(np.median(times)), 'adjust_s_all': [float(t) for t in times],
        'peak_memory_mb': peak / 2 ** 20,
        'rss_max_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        'dense_normal_equations_mb': 8.0 * n_par ** 2 / 2 ** 20,
        'iterations': res.iterations, 'variance_factor': res.variance_factor,
        'removed_by_snooping': len(res.removed),
        'gcp_rms_error_um': float(np.sqrt(np.mean(err ** 2)) * 1e6),
        'target_s': 1.0 if (S, N) == (4, 40) else (60.0 if (S, N) == (50, 2000) else None),
    }
