r"""``lsmetro calibrate METHOD BAG_DIR --out CALIB.yaml``: the scanner extrinsics T_ics_scanner.

METHOD is one of ``lsmetro`` (ours: one weighted adjustment of every observation, full
6x6 covariance), ``rlshs-mnct`` (RLSHS §3: distance-constrained common points and the
Bursa-Wolf correction), ``conventional`` (the indirect SVD method of RLSHS Fig. 11),
``igps-tracker`` (iGPS paper M-A) and ``igps-no-tracker`` (M-B).

The bag is a calibration run (``rlshs-mnct``: the MNCT seen by tracker and scanner from
several positions).  The published certificate data (MNCT ball coordinates, ICS nests,
their CMM sigma) come from ``--certificates FILE``, else ``certificates.yaml`` beside the
bag, else ``--scenario NAME`` (its design data, never its truth).  The calibration file
(YAML, versioned, atomic, with provenance) holds T_ics_scanner, its covariance, residual
statistics, the method and the condition of the problem; ``--report`` writes the report
JSON: ``method``, ``calibration_error_mm`` {mean, max} (the paper's measure, RLSHS §5.2),
and, with ``truth.yaml`` beside the bag (simulated runs), ``rotation_error_deg``,
``translation_error_mm`` and ``crlb_ratio`` (``sqrt(e^T CRLB^-1 e / 6)``).

``lsmetro calibrate study`` runs the methods on ``--seeds`` simulated cells (the events the
nodes publish, no DDS) and prints the means over seeds that issue 5's targets are stated in.

Examples::

    lsmetro simulate rlshs-mnct --out out/mnct_bag --seed 1
    lsmetro calibrate lsmetro out/mnct_bag --out out/calib.yaml --report out/calib.json \
        --scenario rlshs-mnct
    lsmetro calibrate rlshs-mnct out/mnct_bag --out out/calib_rlshs.yaml --scenario rlshs-mnct
    lsmetro calibrate study --scenario rlshs-mnct --seeds 20 --json
"""
from __future__ import annotations

import argparse
import json
import sys

from lsmetro_ros.pipeline import calibrate as pipeline

METHOD_HELP = {
    'lsmetro': 'ours: one weighted adjustment of all observations (full covariance)',
    'rlshs-mnct': 'RLSHS section 3 (distance constraints + Bursa-Wolf)',
    'conventional': 'the indirect SVD method RLSHS compares against (Fig. 11)',
    'igps-tracker': 'iGPS paper M-A (with a laser tracker, eq. 1-9)',
    'igps-no-tracker': 'iGPS paper M-B (AX=YB, eq. 3, 10-12)',
}


def register(sub) -> None:
    p = sub.add_parser('calibrate', help='calibrate T_ics_scanner from a calibration bag',
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    msub = p.add_subparsers(dest='calib_method', metavar='METHOD', required=True)
    for m, h in METHOD_HELP.items():
        mp = msub.add_parser(m, help=h, description=__doc__,
                             formatter_class=argparse.RawDescriptionHelpFormatter)
        mp.add_argument('bag', metavar='BAG_DIR', help='rosbag2 directory of a calibration run')
        mp.add_argument('--out', required=True, metavar='CALIB.yaml', help='calibration file')
        mp.add_argument('--report', metavar='REPORT.json', help='report JSON to write')
        mp.add_argument('--certificates', metavar='FILE', help='certificate data (YAML)')
        mp.add_argument('--scenario', metavar='NAME',
                        help="take the certificate data from this scenario's design")
        mp.add_argument('--no-truth', action='store_true',
                        help='ignore a truth.yaml beside the bag')
        mp.add_argument('--smr-radius', type=float, default=0.00635,
                        help='SMR radius of the tracker probe, m (iGPS eq. 4; default 0.5 in)')
        mp.add_argument('--frame-points', type=int, choices=(3, 4), default=4,
                        help='i5IS sensor frame from 3 or 4 receivers (iGPS section 2.2)')
        mp.add_argument('--accept-poorly-determined', action='store_true',
                        help='write a result that fails the observability check anyway, '
                             'marked poorly_determined in the file')
        mp.add_argument('--quiet', action='store_true', help='no progress on stderr')
        mp.set_defaults(func=run_bag, method=m)
    s = msub.add_parser('study', help='all methods over many simulated seeds (issue 5 targets)')
    s.add_argument('--scenario', default='rlshs-mnct', help='scenario (default rlshs-mnct)')
    s.add_argument('--seeds', type=int, default=20, help='number of seeds (default 20)')
    s.add_argument('--first-seed', type=int, default=0)
    s.add_argument('--methods', default=None,
                   help='comma-separated methods (default: those of the scenario)')
    s.add_argument('--grid-spacing', type=float, default=None,
                   help='scanner grid override (m; coarser is faster, default the spec)')
    s.add_argument('--max-points', type=int, default=None,
                   help='cap each scan at this many points (a seeded subset; faster)')
    s.add_argument('--json', action='store_true', help='print only the JSON summary')
    s.add_argument('--out', metavar='FILE', help='also write the summary JSON here')
    s.add_argument('--quiet', action='store_true', help='no per-seed progress on stderr')
    s.set_defaults(func=run_study)


def _progress(quiet):
    if quiet:
        return lambda *a: None
    return lambda *a: print(*a, file=sys.stderr, flush=True)


def run_bag(args) -> int:
    rep = pipeline.calibrate_bag(args.method, args.bag, args.out, report=args.report,
                                 certificates=args.certificates, scenario=args.scenario,
                                 truth=not args.no_truth, smr_radius=args.smr_radius,
                                 frame_points=args.frame_points,
                                 progress=_progress(args.quiet),
                                 accept_poorly_determined=args.accept_poorly_determined)
    _progress(args.quiet)(json.dumps({k: rep[k] for k in ('method', 'calibration_error_mm')
                                      if k in rep}, default=float))
    return 0


def run_study(args) -> int:
    from lsmetro_ros.io.fileio import write_json_atomic

    say = _progress(args.quiet)
    methods = args.methods.split(',') if args.methods else None
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    out = pipeline.study(args.scenario, seeds, methods=methods, grid_spacing=args.grid_spacing,
                max_points=args.max_points, progress=say)
    if args.out:
        write_json_atomic(args.out, out)
    print(json.dumps(out, indent=None if args.json else 2, default=float))
    return 0
