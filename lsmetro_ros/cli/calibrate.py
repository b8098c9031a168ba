"""``lsmetro calibrate METHOD BAG_DIR --out CALIB.yaml``: the scanner extrinsics T_ics_scanner.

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
    lsmetro calibrate lsmetro out/mnct_bag --out out/calib.yaml --report out/calib.json \\
        --scenario rlshs-mnct
    lsmetro calibrate rlshs-mnct out/mnct_bag --out out/calib_rlshs.yaml --scenario rlshs-mnct
    lsmetro calibrate study --scenario rlshs-mnct --seeds 20 --json
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from lsmetro_ros.errors import FileFormatError, InputError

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


def load_certificates(bag, *, certificates=None, scenario=None) -> tuple[dict, str]:
    """Certificate data and its source (see the module docstring for the order)."""
    from lsmetro_ros.io.fileio import load_yaml

    if certificates is not None:
        return load_yaml(certificates), str(certificates)
    p = Path(bag) / 'certificates.yaml'
    if p.exists():
        return load_yaml(p), str(p)
    if scenario is not None:
        from lsmetro_ros.sim.cell import Cell

        return Cell(scenario, seed=0).certificates(), f'scenario {scenario} (design data)'
    raise InputError('certificates', f'--certificates FILE, {p} or --scenario NAME',
                     'none of them')


def read_events(bag):
    """All payload events of a bag as ``(t_ns, topic, payload)``."""
    from lsmetro_ros.io.bag import read_payloads

    bag = Path(bag)
    if not (bag / 'metadata.yaml').exists():
        raise FileFormatError(bag, 'not a rosbag2 directory (no metadata.yaml)')
    topics = ['/tracker/measurements', '/tracker/ics_pose', '/scanner/points',
              '/scanner/info', '/robot/moving', '/igps/receivers', '/igps/sensor_pose']
    return list(read_payloads(bag, topics))


def calibration_file(result, prov) -> object:
    """The :class:`~lsmetro_ros.io.extrinsics.Calibration` of a result."""
    from lsmetro_ros.io.extrinsics import Calibration

    rep = result.report
    residuals = {'calibration_error_m': {'mean': rep['calibration_error_mm']['mean'] * 1e-3,
                                         'max': rep['calibration_error_mm']['max'] * 1e-3},
                 **{k: v for k, v in result.residuals.items()}}
    extra = {'condition': {'covariance': rep.get('covariance_condition'),
                           **({'adjustment': result.residuals['condition']}
                              if 'condition' in result.residuals else {})},
             'n_positions': rep.get('n_positions'),
             'sigma_translation_m': rep['sigma_translation_mm'] * 1e-3,
             'sigma_rotation_rad': rep['sigma_rotation_deg'] * 3.141592653589793 / 180}
    if getattr(result, 'poorly_determined', None):
        extra['poorly_determined'] = result.poorly_determined
    return Calibration(result.T_ics_scanner, result.cov, method=result.method,
                       residuals=residuals, provenance=prov, extra=extra)


def run_data(events, certs, *, progress=None, smr_radius=0.00635, frame_points=4):
    """The calibration run of ``events``: an iGPS run when the certificates hold a sphere
    board and iGPS receivers, else an MNCT run."""
    from lsmetro_ros.core.calibration import igps_data_from_events, mnct_data_from_events
    from lsmetro_ros.io.topics import CALIBRATION_STREAMS as streams

    arts = certs.get('artifacts', {}) if isinstance(certs, dict) else {}
    if any(a.get('type') == 'sphere_board' for a in arts.values()) and \
            certs.get('rig', {}).get('igps_receivers'):
        return igps_data_from_events(events, certs, smr_radius=smr_radius,
                                     frame_points=frame_points, progress=progress,
                                     streams=streams)
    return mnct_data_from_events(events, certs, progress=progress, streams=streams)


def run_bag(args) -> int:
    from lsmetro_ros.core.calibration import calibrate
    from lsmetro_ros.io.extrinsics import write_calibration
    from lsmetro_ros.io.fileio import load_yaml, provenance, write_json_atomic

    say = _progress(args.quiet)
    bag = Path(args.bag)
    if not bag.exists():
        raise FileFormatError(bag, 'no such bag directory')
    certs, src = load_certificates(bag, certificates=args.certificates, scenario=args.scenario)
    say(f'reading {bag}')
    t0 = time.perf_counter()
    events = read_events(bag)
    say(f'{len(events)} messages; fitting sphere centres')
    data = run_data(events, certs, progress=lambda i, n: say(f'  scan {i}/{n}'),
                    smr_radius=args.smr_radius, frame_points=args.frame_points)
    truth = None
    tp = bag / 'truth.yaml'
    if tp.exists() and not args.no_truth:
        truth = load_yaml(tp)
    res = calibrate(args.method, data, truth=truth,
                    accept_poorly_determined=args.accept_poorly_determined)
    if res.poorly_determined:
        print(f'warning: writing a poorly determined calibration (--accept-poorly-determined):'
              f' {res.poorly_determined}', file=sys.stderr)
    res.report['time_s'] = time.perf_counter() - t0
    res.report['certificates'] = src
    prov = provenance(f'lsmetro calibrate {args.method}', {'bag': bag})
    write_calibration(args.out, calibration_file(res, prov))
    if args.report:
        write_json_atomic(args.report, {**res.report, 'provenance': prov})
    say(json.dumps({k: res.report[k] for k in ('method', 'calibration_error_mm')
                    if k in res.report}, default=float))
    return 0


# ------------------------------------------------------------------ study

PAPER = {  # RLSHS Fig. 11 (mm, mean calibration error) and iGPS Table 2 (mm, mean)
    'rlshs-mnct': {'conventional': (0.023, 0.028), 'rlshs-mnct': (0.013, 0.016)},
    'igps-cal': {'igps-tracker': (0.0708, 0.0708), 'igps-no-tracker': (0.1140, 0.1140)},
}


def _igps_heldout(seed, Ts, reports, grid_spacing, max_points) -> None:
    """iGPS §5.1: the paper measure on the seed's verification run (the board elsewhere), not
    on the probed sphere the calibration was fitted to (kept as ``..._in_sample_mm``)."""
    from lsmetro_ros.verify.igps import heldout_calibration_errors

    ho = heldout_calibration_errors(seed, Ts, grid_spacing_m=grid_spacing,
                                    max_points=max_points)
    for m, rep in reports.items():
        rep['calibration_error_in_sample_mm'] = rep['calibration_error_mm']
        rep['calibration_error_mm'] = ho[m]
        rep['true_calibration_error_in_sample_mm'] = rep.get('true_calibration_error_mm')
        rep['true_calibration_error_mm'] = ho['true']['mean']


def study(scenario: str, seeds, *, methods=None, grid_spacing=None, max_points=None,
          progress=None) -> dict:
    """Run ``methods`` on simulated cells of ``scenario`` for each seed; the summary dict."""
    import numpy as np

    from lsmetro_ros.core.calibration import calibrate
    from lsmetro_ros.sim.cell import Cell

    say = progress or (lambda *a: None)
    if methods is None:
        methods = ['conventional', 'rlshs-mnct', 'lsmetro'] if scenario != 'igps-cal' else \
            ['igps-tracker', 'igps-no-tracker', 'lsmetro']
    runs = {m: [] for m in methods}
    t_fit, t_cal = [], {m: [] for m in methods}
    failures = []
    for seed in seeds:
        t0 = time.perf_counter()
        cell = Cell(scenario, seed=int(seed), grid_spacing_m=grid_spacing,
                    max_points=max_points)
        events = cell.events()
        truth = cell.truth()
        t1 = time.perf_counter()
        data = run_data(events, cell.certificates())
        t_fit.append(time.perf_counter() - t1)
        Ts = {}
        for m in methods:
            t2 = time.perf_counter()
            try:
                r = calibrate(m, data, truth=truth)
            except Exception as e:  # noqa: BLE001 (reported per seed)
                failures.append({'seed': int(seed), 'method': m, 'error': str(e)})
                continue
            t_cal[m].append(time.perf_counter() - t2)
            r.report['seed'] = int(seed)
            runs[m].append(r.report)
            Ts[m] = r.T_ics_scanner
        if scenario == 'igps-cal' and Ts:
            _igps_heldout(int(seed), Ts, {m: runs[m][-1] for m in Ts}, grid_spacing,
                          max_points)
        say(f'seed {seed}: ' + ', '.join(
            f"{m} {runs[m][-1]['calibration_error_mm']['mean']:.4f}/"
            f"{runs[m][-1].get('translation_error_mm', float('nan')):.4f} mm"
            for m in methods if runs[m]) + f'  ({time.perf_counter() - t0:.0f} s)')
    out = {'scenario': scenario, 'seeds': [int(s) for s in seeds], 'methods': {},
           'max_points': max_points, 'grid_spacing_m': grid_spacing,
           'time_per_run_s': {'extract_and_sphere_fits': float(np.mean(t_fit)) if t_fit else None,
                              **{m: float(np.mean(v)) if v else None for m, v in t_cal.items()}},
           'failures': failures}
    for m, reps in runs.items():
        if not reps:
            continue
        ce = np.array([r['calibration_error_mm']['mean'] for r in reps])
        cm = np.array([r['calibration_error_mm']['max'] for r in reps])
        te = np.array([r['translation_error_mm'] for r in reps])
        re_ = np.array([r['rotation_error_deg'] for r in reps])
        mah = np.array([r['mahalanobis_sq'] for r in reps])
        sig = np.array([r['sigma_translation_mm'] for r in reps])
        crlb_t = np.array([r['crlb_sigma_translation_mm'] for r in reps])
        entry = {
            'n': len(reps),
            'true_X_calibration_error_mm': float(np.mean([r['true_calibration_error_mm']
                                                          for r in reps]))
            if 'true_calibration_error_mm' in reps[0] else None,
            'calibration_error_mm': {'mean': float(ce.mean()), 'max': float(cm.max()),
                                     'std_over_seeds': float(ce.std(ddof=1)) if len(ce) > 1
                                     else None},
            'translation_error_mm': {'mean': float(te.mean()),
                                     'rms': float(np.sqrt(np.mean(te ** 2)))},
            'rotation_error_deg': {'mean': float(re_.mean()),
                                   'rms': float(np.sqrt(np.mean(re_ ** 2)))},
            'crlb_ratio': float(np.sqrt(mah.mean() / 6.0)),
            'reported_sigma_translation_mm': float(sig.mean()),
            'crlb_sigma_translation_mm': float(crlb_t.mean()),
        }
        paper = PAPER.get(scenario, {}).get(m)
        if paper:
            lo, hi = paper
            entry['paper_mm'] = list(paper)
            entry['within_2x_of_paper'] = bool(lo / 2 <= ce.mean() <= 2 * hi)
        out['methods'][m] = entry
    ms = out['methods']
    if 'lsmetro' in ms:
        others = [m for m in ms if m != 'lsmetro']
        out['lsmetro_better_than'] = {
            m: {'translation_error': ms['lsmetro']['translation_error_mm']['rms'] <
                ms[m]['translation_error_mm']['rms'],
                'rotation_error': ms['lsmetro']['rotation_error_deg']['rms'] <
                ms[m]['rotation_error_deg']['rms'],
                'calibration_error': ms['lsmetro']['calibration_error_mm']['mean'] <
                ms[m]['calibration_error_mm']['mean']} for m in others}
        out['lsmetro_crlb_ratio_ok'] = ms['lsmetro']['crlb_ratio'] <= 1.10
        out['paired_calibration_error_mm'] = _paired(runs, others)
    return out


def _paired(runs: dict, others) -> dict:
    """Seed by seed, the paper measure of ``lsmetro`` minus each other method's (and each
    method's minus that of the true calibration, the chain's floor, where known): mean and
    standard error over the seeds both ran, so a difference can be told from seed noise."""
    import numpy as np

    def by_seed(m, key='calibration_error_mm'):
        return {r['seed']: (r[key]['mean'] if isinstance(r[key], dict) else r[key])
                for r in runs.get(m, []) if r.get(key) is not None}

    def stats(d):
        d = np.asarray(d, dtype=float)
        return {'mean': float(d.mean()), 'se': float(d.std(ddof=1) / np.sqrt(d.size))
                if d.size > 1 else None, 'n': int(d.size)}

    ls = by_seed('lsmetro')
    out = {}
    for m in others:
        om = by_seed(m)
        common = sorted(set(ls) & set(om))
        if common:
            out[f'lsmetro_minus_{m}'] = stats([ls[s] - om[s] for s in common])
    for m in ['lsmetro', *others]:
        om, fl = by_seed(m), by_seed(m, 'true_calibration_error_mm')
        common = sorted(set(om) & set(fl))
        if common:
            out[f'{m}_minus_true_calibration'] = stats([om[s] - fl[s] for s in common])
    return out


def run_study(args) -> int:
    from lsmetro_ros.io.fileio import write_json_atomic

    say = _progress(args.quiet)
    methods = args.methods.split(',') if args.methods else None
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    out = study(args.scenario, seeds, methods=methods, grid_spacing=args.grid_spacing,
                max_points=args.max_points, progress=say)
    if args.out:
        write_json_atomic(args.out, out)
    print(json.dumps(out, indent=None if args.json else 2, default=float))
    return 0
