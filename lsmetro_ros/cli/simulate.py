"""``lsmetro simulate SCENARIO --out BAG_DIR``: simulate a cell through real DDS, record a bag.

The scenario's instrument nodes (laser_tracker, igps, scanner, agv_robot), ``sim_clock``
and ``recorder`` run composed in one process (one executor) and talk over DDS; the clock
runs ``--rate`` times faster than real time and stops after the last event.  The command
waits until the recorder holds every expected message (the counts follow from the events),
then closes the bag (every topic, ``/clock`` included; bag timestamps = header stamps) and
writes beside ``metadata.yaml``, inside BAG_DIR:

* ``truth.yaml``: the ground truth of the run (read only by sim/ and the tests);
* ``calibration_true.yaml``, ``field_true.yaml``: the true extrinsics in the calibration
  and field file formats (io/extrinsics.py).

The same seed gives the same measured values.  Example::

    lsmetro simulate rlshs-field --out out/field_bag --seed 1 --rate 50
    lsmetro simulate rlshs-mnct --out bags/rlshs-mnct --seed 0 --golden --force
    lsmetro bag info out/field_bag
"""
from __future__ import annotations

import argparse

#: ``--golden``: a short plan and thin clouds, so that a bag stays well under 2 MB.
GOLDEN = {'end_time': None, 'max_points': 400, 'clock_period': 1.0, 'grid_spacing': 0.5e-3,
          'diagnostics_period': 30.0}


def register(sub) -> None:
    p = sub.add_parser('simulate', help='simulate a scenario through DDS and record a bag',
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('scenario', metavar='SCENARIO', help='built-in scenario name or YAML path')
    p.add_argument('--out', required=True, metavar='BAG_DIR', help='bag directory to write')
    p.add_argument('--seed', type=int, default=0, help='simulation seed (default 0)')
    p.add_argument('--rate', type=float, default=50.0,
                   help='sim seconds per wall second (default 50)')
    p.add_argument('--end-time', type=float, default=None, metavar='S',
                   help='simulate only the plan up to S seconds of sim time')
    p.add_argument('--max-points', type=int, default=None, metavar='N',
                   help="at most N points per scanner cloud (the sim scanner's cap)")
    p.add_argument('--grid-spacing', type=float, default=None, metavar='M',
                   help="the sim scanner's XY grid spacing in m (coarser: smaller clouds)")
    p.add_argument('--decimate', type=int, default=1, metavar='K',
                   help='keep every K-th scanner point (default 1)')
    p.add_argument('--clock-period', type=float, default=None, metavar='S',
                   help='sim time between /clock ticks (default 0.1 s; events keep exact stamps)')
    p.add_argument('--golden', action='store_true',
                   help=f'small golden bag: --max-points {GOLDEN["max_points"]} '
                        f'--grid-spacing {GOLDEN["grid_spacing"]:g} --clock-period '
                        f'{GOLDEN["clock_period"]:g} --diagnostics-period '
                        f'{GOLDEN["diagnostics_period"]:g} (explicit options win; shorten '
                        'the plan with --end-time)')
    p.add_argument('--diagnostics-period', type=float, default=None, metavar='S',
                   help='sim seconds between /diagnostics of the instruments (default 1)')
    p.add_argument('--timeout', type=float, default=120.0,
                   help='wall seconds without progress before giving up (default 120)')
    p.add_argument('--force', action='store_true', help='overwrite a non-empty BAG_DIR')
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    p.set_defaults(func=run)


def run(args) -> int:
    opts = dict(end_time=args.end_time, max_points=args.max_points,
                clock_period=args.clock_period, grid_spacing=args.grid_spacing,
                diagnostics_period=args.diagnostics_period)
    if args.golden:
        opts = {k: (GOLDEN[k] if v is None else v) for k, v in opts.items()}
    from lsmetro_ros.nodes._simgraph import simulate

    result = simulate(args.scenario, args.out, seed=args.seed, rate=args.rate,
                      decimate=args.decimate, force=args.force, timeout_s=args.timeout,
                      progress=not args.quiet, **opts)
    print(f'wrote {result["bag"]}: {result["messages"]} messages, '
          f'{result["sim_duration_s"]:.1f} s of sim time in {result["wall_s"]:.1f} s '
          f'({result["speedup"]:.1f}x real time)')
    return 0
