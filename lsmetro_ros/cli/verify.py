"""``lsmetro verify TEST``: acceptance tests of the whole chain, with a pass criterion.

Tests:

* ``sse`` - sphere spacing error (VDI/VDE 2634-3 as RLSHS §5.4, Table 7): metric tool at
  several placements, sphere centres from globalized scans, each distance against its
  calibrated value; MPE and ME per distance; pass when every |error| <= the MPE of the config
  (``config/verify/rlshs.yaml``: 0.2 mm, as the paper).
* ``transfer`` - station transfer error of the GCPs (RLSHS Table 6); pass when every GCP's
  transfer error <= the config's MPE.
* ``lengths`` - Chen's lengths AB...AF, scanner-only and combined (Chen §3.2-3.3); pass when
  every combined-method length error <= the config's MPE.
* ``igps`` - the iGPS paper's verification experiments I-III; pass when every error <= the
  config's MPE.

Each prints its procedure, the numbers and PASS/FAIL, writes ``--json`` if asked, and exits
1 when the test fails (or on an error).  Input: ``--bag BAG_DIR`` (a simulated bag with its
``truth.yaml``) or ``--scenario NAME --seed N`` run in memory; ``--field`` / ``--calib`` the
extrinsics (default: the simulation's true ones, said so).  Example::

    lsmetro verify sse --scenario rlshs-sse --seed 3 --field out/field.yaml --calib out/cal.yaml
    lsmetro verify transfer --bag out/field_bag --method rlshs
    lsmetro verify lengths --seed 2 --json out/lengths.json
"""
from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser('verify', help='acceptance tests (sse, transfer, lengths, igps)',
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    tsub = p.add_subparsers(dest='verify_test', metavar='TEST', required=True)
    for name, helptext, scen in (
            ('sse', 'sphere spacing error (RLSHS Table 7)', 'rlshs-sse'),
            ('transfer', 'station transfer error of the GCPs (RLSHS Table 6)', 'rlshs-field'),
            ('lengths', "Chen's lengths AB..AF, scanner-only vs combined", 'chen-lengths'),
            ('igps', "the iGPS paper's experiments I-III", 'igps-cal')):
        t = tsub.add_parser(name, help=helptext, description=helptext)
        t.add_argument('--bag', metavar='BAG_DIR', help='simulated bag (with truth.yaml)')
        t.add_argument('--scenario', default=scen, help=f'scenario run in memory ({scen})')
        t.add_argument('--seed', type=int, default=1, help='simulation seed (default 1)')
        t.add_argument('--config', default=None, metavar='NAME|PATH',
                       help='verification config (config/verify/*.yaml)')
        t.add_argument('--mpe', type=float, default=None, metavar='MM',
                       help='override the pass criterion (mm)')
        t.add_argument('--json', metavar='FILE', help='write the result as JSON')
        t.add_argument('--quiet', action='store_true', help='no progress on stderr')
        if name == 'sse':
            t.add_argument('--field', metavar='FIELD.yaml', help='field file (default: true)')
            t.add_argument('--calib', metavar='CALIB.yaml',
                           help='calibration file (default: true)')
            t.add_argument('--pose-mode', choices=('dwell', 'nearest'), default='dwell',
                           help='dwell: fuse all ICS pose shots of the resting scanner '
                                '(default); nearest: the shot nearest each scan (paper)')
            t.add_argument('--no-plate-aid', action='store_true',
                           help='do not refine the pose shots with the tool plate')
            t.add_argument('--grid-spacing', type=float, default=None, metavar='M',
                           help='sim scanner grid for an in-memory run (coarser: faster)')
        if name == 'transfer':
            t.add_argument('--method', default=None,
                           choices=('lsmetro', 'rlshs', 'single-constraint', 'best-fit'))
        t.set_defaults(func=run)


def run(args) -> int:
    from lsmetro_ros.verify import acceptance as ac
    from lsmetro_ros.verify.common import progress_printer

    say = progress_printer(args.quiet)
    name = args.verify_test
    if args.json:
        from lsmetro_ros.io.outputs import check_files

        check_files(args.json, inputs=(args.bag, getattr(args, 'field', None),
                                       getattr(args, 'calib', None)),
                    option='--json')
    if name == 'sse':
        res = ac.sse_test(bag=args.bag, scenario=args.scenario, seed=args.seed,
                          field_file=args.field, calib_file=args.calib,
                          config=args.config or 'rlshs', pose_mode=args.pose_mode,
                          mpe_limit_mm=args.mpe, grid_spacing_m=args.grid_spacing,
                          plate_aid=not args.no_plate_aid, progress=say)
    elif name == 'transfer':
        res = ac.transfer_test(bag=args.bag, scenario=args.scenario, seed=args.seed,
                               method=args.method, config=args.config or 'rlshs',
                               mpe_limit_mm=args.mpe, progress=say)
    elif name == 'lengths':
        from lsmetro_ros.reproduce import chen
        res = chen.lengths_test(bag=args.bag, scenario=args.scenario, seed=args.seed,
                                config=args.config or 'chen', mpe_limit_mm=args.mpe,
                                progress=say)
    else:
        from lsmetro_ros.reproduce import igps
        res = igps.igps_test(bag=args.bag, scenario=args.scenario, seed=args.seed,
                             config=args.config or 'igps', mpe_limit_mm=args.mpe, progress=say)
    print(format_result(res))
    if args.json:
        from lsmetro_ros.io.fileio import write_json_atomic
        write_json_atomic(args.json, res)
    return 0 if res['passed'] else 1


def format_result(res: dict) -> str:
    """Human-readable summary: procedure, criterion, headline numbers, verdict."""
    r = res['results']
    lines = [f'test: {res["test"]}', f'procedure: {res["procedure"]}',
             f'criterion: {res["criterion"]}']
    for k, v in r.items():
        if isinstance(v, (int, float, str, bool)) or v is None:
            lines.append(f'  {k}: {v:.4f}' if isinstance(v, float) else f'  {k}: {v}')
    if 'per_distance_mm' in r:
        for k, v in r['per_distance_mm'].items():
            lines.append(f'  {k}: MPE {v["mpe"]:.4f} mm, ME {v["me"]:.4f} mm, n {v["n"]}')
    if 'rows' in r and r['rows'] and 'error_mm' in r['rows'][0]:
        for row in r['rows']:
            sig = '' if row.get('sigma_mm') is None else f' +- {row["sigma_mm"]:.4f}'
            lines.append(f'    {row.get("placement", "")} {row.get("distance", "")}: error '
                         f'{row["error_mm"]:+.4f}{sig} mm')
    if 'chi2' in r and isinstance(r['chi2'], dict):
        c = r['chi2']
        lines.append(f'  chi2 {c["statistic"]:.2f} on {c["dof"]} dof, p = {c["p_value"]:.3f}')
    lines.append('PASS' if res['passed'] else 'FAIL')
    return '\n'.join(lines)
