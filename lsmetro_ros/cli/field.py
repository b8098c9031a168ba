r"""``lsmetro field build|study``: the large-scale measurement field by network adjustment.

``build`` reads the tracker measurements (``/tracker/measurements``, GCP rows) of a recorded
bag, rejects gross errors with the bar (MDCC) distances, orients the stations (Umeyama),
fuses the GCPs and adjusts the network by ``--method`` (default ``lsmetro``, the weighted
bundle); it also runs the three baselines (``rlshs``, ``single-constraint``, ``best-fit``)
for the comparison table of the report.  It writes the field file (every station pose and
GCP with its covariance, atomically, with provenance) and, with ``--report``, the report
JSON.  With ``truth.yaml`` beside the bag (simulated bags), the report adds GCP errors
against truth and the Cramer-Rao bound.

The bar calibration (nest ids and calibrated distances with their uncertainty, the CMM
certificate) is read from ``--bars FILE`` (``format: lsmetro-bars`` or a certificates file),
else from ``certificates.yaml`` or ``bars.yaml`` beside the bag, else from the published
certificate data of ``--scenario NAME`` (the design coordinates of its artifacts, never its
truth); without any, the field is built without length constraints (a warning says so).

``align-igps`` makes the field of an iGPS cell (iGPS paper section 4.1 step 1, Table 1): the
tracker (its frame = world) measures the SMRs of the monuments (``/tracker/measurements``
rows of kind 4), the iGPS their receivers (``/igps/receivers``); ``T_world_igps`` is the
covariance-weighted registration of the fused monument positions (core/igps_alignment.py).
The field file holds the station ``igps`` (``T_world_igps`` and its covariance) and the
monuments as GCPs; the report gives the residuals, Table 1's single-epoch alignment errors
and, with ``truth.yaml`` beside the bag, the errors of ``T_world_igps`` against truth.

``study`` runs the whole build on ``--seeds`` simulated cells (no DDS, the same events the
nodes publish) and prints the means that issue 4's targets are stated in; ``--gross`` adds
gross range errors to a fraction of the GCP measurements and checks that all are found;
``--sigma-scale 0.333`` states the instrument noise 3x too small (the chi-square must fail).

Examples::

    lsmetro simulate rlshs-field --out out/field_bag --seed 1
    lsmetro field build out/field_bag --out out/field.yaml --report out/field.json \
        --scenario rlshs-field
    lsmetro field build out/field_bag --out out/field_free.yaml --datum free --method rlshs
    lsmetro field study --seeds 20 --json
    lsmetro simulate igps-field --out out/igps_field_bag --seed 1 --rate 10
    lsmetro field align-igps out/igps_field_bag --out out/igps_field.yaml \
        --report out/igps_field.json
    lsmetro field study --seeds 20 --gross 0.02 --json
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from lsmetro_ros.pipeline import field as pipeline


def register(sub) -> None:
    p = sub.add_parser('field', help='build the measurement field (network adjustment)',
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    fsub = p.add_subparsers(dest='field_command', metavar='COMMAND', required=True)
    b = fsub.add_parser('build', help='build a field file from a bag',
                        description=__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    b.add_argument('bag', metavar='BAG_DIR', help='rosbag2 directory with /tracker/measurements')
    b.add_argument('--out', required=True, metavar='FIELD.yaml', help='field file to write')
    b.add_argument('--report', metavar='REPORT.json', help='report to write')
    _common_options(b)
    b.add_argument('--bars', metavar='FILE', help='bar calibration (lsmetro-bars/certificates)')
    b.add_argument('--scenario', metavar='NAME',
                   help='take the bar calibration from this scenario\'s certificate data')
    b.add_argument('--no-truth', action='store_true', help='ignore a truth.yaml beside the bag')
    b.add_argument('--quiet', action='store_true', help='no progress on stderr')
    b.set_defaults(func=run_build)
    a = fsub.add_parser('align-igps', help='the iGPS frame in world from monuments '
                        '(iGPS paper section 4.1, Table 1)', description=__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument('bag', metavar='BAG_DIR',
                   help='rosbag2 directory with /tracker/measurements and /igps/receivers')
    a.add_argument('--out', required=True, metavar='FIELD.yaml', help='field file to write')
    a.add_argument('--report', metavar='REPORT.json', help='report to write')
    a.add_argument('--epochs-per-point', type=int, default=10, metavar='N',
                   help='single iGPS epochs per monument for the Table 1 errors (default 10)')
    a.add_argument('--no-truth', action='store_true', help='ignore a truth.yaml beside the bag')
    a.add_argument('--quiet', action='store_true', help='no progress on stderr')
    a.set_defaults(func=run_align_igps)
    s = fsub.add_parser('study', help='the build over many simulated seeds (issue 4 targets)',
                        description=__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument('--scenario', default='rlshs-field')
    s.add_argument('--seeds', type=int, default=20)
    s.add_argument('--first-seed', type=int, default=0)
    s.add_argument('--gross', type=float, default=0.0, metavar='FRACTION',
                   help='fraction of GCP measurements given a 1-10 mm range error')
    s.add_argument('--json', action='store_true', help='print only the JSON object')
    s.add_argument('--out', metavar='FILE.json', help='also write the JSON here')
    _common_options(s)
    s.set_defaults(func=run_study)


#: core.fieldbuild's METHODS and DATUMS (a test keeps them equal); not imported here, so
#: that ``lsmetro --help`` does not load scipy.stats
METHODS = ('lsmetro', 'rlshs', 'single-constraint', 'best-fit')
DATUMS = ('station1', 'free')


def _common_options(p) -> None:
    p.add_argument('--method', default='lsmetro', choices=METHODS,
                   help='the method whose result goes to the field file')
    p.add_argument('--datum', default='station1', choices=DATUMS)
    p.add_argument('--bar-mode', default='observation', choices=['observation', 'constraint'],
                   help='lsmetro: bar lengths as weighted observations or exact constraints')
    p.add_argument('--robust', default=None, choices=['huber'], help='lsmetro: IRLS Huber')
    p.add_argument('--no-snooping', action='store_true', help='lsmetro: no data snooping')
    p.add_argument('--alpha', type=float, default=None,
                   help='w-test significance per observation (default 0.05 / n)')
    p.add_argument('--bar-k', type=float, default=4.0,
                   help='bar check: tolerance in standard deviations of a distance')
    p.add_argument('--bar-tolerance', type=float, default=None, metavar='M',
                   help='bar check: a fixed tolerance (m) instead of --bar-k')
    p.add_argument('--bootstrap', type=int, default=60, metavar='N',
                   help='rlshs/single-constraint: bootstrap runs for their covariances')
    p.add_argument('--sigma-scale', type=float, default=1.0,
                   help='multiply every reported sigma (what-if; 0.333 understates 3x)')


def build_options(args) -> dict:
    return dict(method=args.method, datum=args.datum, bar_mode=args.bar_mode,
                robust=args.robust, snooping=not args.no_snooping, alpha=args.alpha,
                bar_k_sigma=args.bar_k, bar_tolerance_m=args.bar_tolerance,
                bootstrap=args.bootstrap)


def _progress(quiet=False):
    t0 = time.monotonic()

    def say(msg):
        if not quiet:
            print(f'[{time.monotonic() - t0:6.1f} s] {msg}', file=sys.stderr, flush=True)
    return say


def run_build(args) -> int:
    rep = pipeline.build_bag(args.bag, args.out, report=args.report, bars=args.bars,
                    scenario=args.scenario, truth=not args.no_truth,
                    sigma_scale=args.sigma_scale, progress=_progress(args.quiet),
                    **build_options(args))
    m = rep['methods'][rep['method']]
    chi2 = 'passed' if rep['chi2_test_passed'] else 'FAILED'
    line = (f'{rep["method"]}: {rep["stations"]} stations, {rep["gcps"]} GCPs, '
            f'lsmetro variance factor {rep["variance_factor"]:.3f} (chi2 {chi2}), '
            f'{len(rep["rejected"])} rejected, transfer error mean '
            f'{m["transfer_error_mm"]["mean"]:.4f} mm')
    if 'gcp_rms_error_mm' in m:
        line += (f', GCP RMS error {m["gcp_rms_error_mm"] * 1e3:.1f} um '
                 f'(CRLB ratio {m["crlb_ratio"]:.3f})')
    print(line)
    return 0


def run_align_igps(args) -> int:
    rep = pipeline.align_igps_bag(args.bag, args.out, report=args.report,
                         epochs_per_point=args.epochs_per_point, truth=not args.no_truth,
                         progress=_progress(args.quiet))
    a = rep['alignment_error_mm']
    line = (f'T_world_igps from {len(rep["monuments"])} monuments: residual RMS '
            f'{rep["residual_rms_mm"]:.4f} mm, variance factor {rep["variance_factor"]:.2f}; '
            f'alignment error (Table 1) mean {a["mean"]:.4f} mm, max {a["max"]:.4f} mm')
    if 'truth' in rep:
        line += (f'; against truth {rep["truth"]["point_error_mm"]["max"] * 1e3:.1f} um '
                 f'(largest at the monuments), {rep["truth"]["rotation_error_deg"] * 3600:.2f} '
                 'arcsec')
    print(line)
    return 0


def run_study(args) -> int:
    from lsmetro_ros.io.fileio import write_json_atomic

    opts = build_options(args)
    res = pipeline.study(scenario=args.scenario, seeds=args.seeds, first_seed=args.first_seed,
                gross=args.gross, sigma_scale=args.sigma_scale,
                progress=_progress(args.json), **opts)
    if args.out:
        write_json_atomic(args.out, res)
    print(json.dumps(res, indent=None if args.json else 2, default=float))
    return 0
