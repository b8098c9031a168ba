"""How many times faster than real time each built-in scenario simulates through DDS.

Runs ``lsmetro simulate`` (the same composed graph, recorder and pacing) per scenario into a
temporary directory and reports ``speedup = sim duration / wall time`` of the graph run
(clock start to last message recorded), and ``speedup_total`` with the cell's event
generation (the instrument models) included.  ``--rate`` is the clock's ceiling: a speedup
equal to it means the run was paced, not limited by the machine.

    lsmetro bench sim --json
    lsmetro bench sim --scenarios rlshs-mnct rlshs-field --max-points 2000
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path


def add_arguments(parser) -> None:
    parser.add_argument('--scenarios', nargs='*', default=None,
                        help='scenario names (default: every built-in scenario)')
    parser.add_argument('--rate', type=float, default=1000.0,
                        help='clock ceiling, sim s per wall s (default 1000)')
    parser.add_argument('--max-points', type=int, default=20000,
                        help='scanner points per cloud (default 20000; 0 = the full grid)')
    parser.add_argument('--end-time', type=float, default=None,
                        help='simulate only the first S seconds of each plan')
    parser.add_argument('--seed', type=int, default=0)


def run(args) -> dict:
    import sys

    from lsmetro_ros.nodes import _common as C
    from lsmetro_ros.nodes._simgraph import simulate
    from lsmetro_ros.sim.scenario import list_scenarios

    names = args.scenarios or list_scenarios()
    results = {}
    for name in names:
        print(f'bench sim: {name}', file=sys.stderr, flush=True)
        t0 = time.monotonic()
        cell = C.sim_cell(name, args.seed, max_points=args.max_points or None)
        for inst in getattr(cell, 'instruments', ()):
            cell.events(instrument=inst)          # the instrument models, timed apart
        t_models = time.monotonic() - t0
        with tempfile.TemporaryDirectory(prefix='lsmetro_bench_sim_') as tmp:
            r = simulate(name, Path(tmp) / 'bag', seed=args.seed, rate=args.rate,
                         end_time=args.end_time, max_points=args.max_points or None,
                         cell=cell, progress=False)
            size = sum(f.stat().st_size for f in (Path(tmp) / 'bag').iterdir())
        results[name] = {
            'sim_duration_s': round(r['sim_duration_s'], 3),
            'wall_s': round(r['wall_s'], 3),
            'speedup': round(r['speedup'], 2),
            'models_s': round(t_models, 3),
            'speedup_total': round(r['sim_duration_s'] / (r['wall_s'] + t_models), 2),
            'messages': r['messages'],
            'messages_per_s': round(r['messages'] / r['wall_s'], 1) if r['wall_s'] else None,
            'bag_bytes': size,
        }
    return {'benchmark': 'sim', 'rate_ceiling': args.rate, 'max_points': args.max_points,
            'seed': args.seed, 'scenarios': results}
