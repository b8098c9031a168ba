"""``lsmetro reproduce PAPER --out DIR [--seeds N]``: a paper's experiments in simulation.

PAPER is ``rlshs`` (Fig. 11, Table 6 / Fig. 14, Table 7 and what-ifs), ``chen`` (lengths
AB...AF scanner-only vs combined, the eq. 16 error budget) or ``igps`` (Tables 1, 2, 4, 6
and the comparison Table 7).  Each run uses the paper's instrument specs and one seed per
repetition (seeds 1..N), and writes into DIR (a new folder, or one an earlier
``lsmetro reproduce`` made: its report is replaced when the new one is complete; any other
non-empty folder is refused unless ``--force``, and even then only the report's files are
replaced):

* ``report.md`` and ``report.html``: the headline table (paper's value, ours with the
  paper's method, ours with lsmetro, CRLB or predicted value), procedure, verdicts, figures;
* ``results.json``: ``{"rows": [{"paper", "metric", "unit", "paper_value", "paper_method",
  "lsmetro", "crlb"}, ...]}`` (plus notes and details);
* PNG figures (layout with uncertainty ellipses, error bars per distance, error maps).

A number that could not be computed (a piece not available) is ``null`` with a note
``not available: ...``.  Progress goes to stderr.  Example::

    lsmetro reproduce rlshs --out out/rlshs --seeds 20
    lsmetro reproduce chen --out out/chen --seeds 10
    lsmetro reproduce rlshs --out /tmp/r --seeds 1 --quick
"""
from __future__ import annotations

import argparse
import time

PAPERS = ('rlshs', 'chen', 'igps')


def register(sub) -> None:
    p = sub.add_parser('reproduce', help="a paper's experiments in simulation, with a report",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('paper', choices=PAPERS, metavar='PAPER', help=' | '.join(PAPERS))
    p.add_argument('--out', required=True, metavar='DIR', help='report directory')
    p.add_argument('--seeds', type=int, default=5, metavar='N',
                   help='independent repetitions, seeds 1..N (default 5)')
    p.add_argument('--first-seed', type=int, default=1, metavar='S',
                   help='seeds S..S+N-1 (default 1)')
    p.add_argument('--noise-scale', type=float, default=1.0, metavar='K',
                   help='multiply the simulated tracker noise by K (what-if; default 1)')
    p.add_argument('--quick', action='store_true',
                   help='reduced form (fewer placements/scans, coarser scanner grid)')
    p.add_argument('--whatif-seeds', type=int, default=None, metavar='N',
                   help='rlshs: seeds for the what-ifs (default min(3, N); 0 = skip)')
    p.add_argument('--config', default=None, metavar='NAME|PATH',
                   help='verification config (default config/verify/PAPER.yaml)')
    p.add_argument('--force', action='store_true',
                   help='write into a non-empty DIR that reproduce did not make (only the '
                        "report's files are replaced)")
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    p.set_defaults(func=run)


def run(args) -> int:
    from lsmetro_ros.errors import InputError
    from lsmetro_ros.io.outputs import prepare_output_dir
    from lsmetro_ros.report.writer import rows_table
    from lsmetro_ros.verify.common import REPRODUCE_COMMAND, progress_printer

    if args.seeds < 1:
        raise InputError('--seeds', 'at least 1', args.seeds)
    # refused now rather than after the runs (write_report checks again when it writes)
    prepare_output_dir(args.out, command=REPRODUCE_COMMAND, force=args.force)
    t0 = time.monotonic()
    base = progress_printer(args.quiet)

    def say(msg):
        base(f'[{time.monotonic() - t0:6.1f} s] {msg}')

    cfg = args.config or args.paper
    if args.paper == 'rlshs':
        from lsmetro_ros.reproduce import rlshs
        rows = rlshs.reproduce(args.out, seeds=args.seeds, quick=args.quick,
                               whatif_seeds=args.whatif_seeds, config=cfg,
                               first_seed=args.first_seed,
                               tracker_noise_scale=args.noise_scale, say=say, force=args.force)[0]
    elif args.paper == 'chen':
        from lsmetro_ros.reproduce import chen
        rows = chen.reproduce(args.out, seeds=args.seeds, quick=args.quick, config=cfg,
                              first_seed=args.first_seed, noise_scale=args.noise_scale,
                              say=say, force=args.force)[0]
    else:
        from lsmetro_ros.reproduce import igps
        rows = igps.reproduce(args.out, seeds=args.seeds, quick=args.quick, config=cfg,
                              first_seed=args.first_seed, noise_scale=args.noise_scale,
                              say=say, force=args.force)[0]
    print(rows_table(rows))
    print(f'report: {args.out}/report.md (and report.html, results.json)')
    return 0
