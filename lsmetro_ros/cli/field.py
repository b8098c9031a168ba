"""``lsmetro field build|study``: the large-scale measurement field by network adjustment.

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
    lsmetro field build out/field_bag --out out/field.yaml --report out/field.json \\
        --scenario rlshs-field
    lsmetro field build out/field_bag --out out/field_free.yaml --datum free --method rlshs
    lsmetro field study --seeds 20 --json
    lsmetro simulate igps-field --out out/igps_field_bag --seed 1 --rate 10
    lsmetro field align-igps out/igps_field_bag --out out/igps_field.yaml \\
        --report out/igps_field.json
    lsmetro field study --seeds 20 --gross 0.02 --json
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from lsmetro_ros.errors import FileFormatError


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


# ---------------------------------------------------------------- inputs

def certificates_from_scenario(scenario) -> dict:
    """The published certificate data of a scenario's artifacts (design coordinates in the
    artifact frame and the k = 1 uncertainty of a distance): ``Cell.certificates()``, which
    reads the scenario's design data only (no truth, no seed dependence).
    """
    from lsmetro_ros.sim.cell import Cell
    from lsmetro_ros.sim.scenario import load_scenario

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    return Cell(sc, seed=0).certificates()


def load_calibrations(bag, *, bars=None, scenario=None, warn=print):
    """Bar calibrations and their source (see the module docstring for the order)."""
    from lsmetro_ros.core.fieldbuild import calibrations_from_dict
    from lsmetro_ros.io.configs import load_certificates as load_checked

    if bars is not None:
        return calibrations_from_dict(load_checked(bars), source=str(bars)), str(bars)
    for name in ('certificates.yaml', 'bars.yaml') if bag is not None else ():
        p = Path(bag) / name
        if p.exists():
            return calibrations_from_dict(load_checked(p), source=str(p)), str(p)
    if scenario is not None:
        return (calibrations_from_dict(certificates_from_scenario(scenario),
                                       source=f'scenario {scenario}'), f'scenario {scenario}')
    where = f'{bag}/certificates.yaml, ' if bag is not None else ''
    warn(f'warning: no bar calibration (--bars, {where}or --scenario): '
         'building without length constraints and without the bar check')
    return [], None


def read_bag_measurements(bag, *, sigma_scale=1.0):
    """GCP measurements of a bag's ``/tracker/measurements``."""
    from lsmetro_ros.core.fieldbuild import measurements_from_rows, rows_from_payloads
    from lsmetro_ros.io.bag import read_payloads

    bag = Path(bag)
    if not bag.exists():
        raise FileFormatError(bag, 'no such bag directory')
    payloads = [p for _, topic, p in read_payloads(bag, ['/tracker/measurements'])
                if topic == '/tracker/measurements']
    if not payloads:
        raise FileFormatError(bag, 'no /tracker/measurements messages (empty or truncated bag, '
                              'or not a survey recording)')
    return measurements_from_rows(rows_from_payloads(payloads), sigma_scale=sigma_scale,
                                  source=str(bag))


def build_options(args) -> dict:
    return dict(method=args.method, datum=args.datum, bar_mode=args.bar_mode,
                robust=args.robust, snooping=not args.no_snooping, alpha=args.alpha,
                bar_k_sigma=args.bar_k, bar_tolerance_m=args.bar_tolerance,
                bootstrap=args.bootstrap)


def field_from_build(fb_result, provenance: dict):
    """The :class:`~lsmetro_ros.io.extrinsics.Field` of a build's chosen method."""
    from lsmetro_ros.io.extrinsics import Field, Station

    res = fb_result.result
    meas = fb_result.meas
    stations = {name: Station(name, res.T_world_tracker[k], res.cov_station[k])
                for k, name in enumerate(meas.station_names)}
    gcps = {int(g): (res.X_world[n], res.cov_gcp[n]) for n, g in enumerate(meas.gcp_ids)}
    rep = fb_result.report
    m = rep['methods'][fb_result.method]
    residuals = dict(rep.get('residuals') or {}) if fb_result.method == 'lsmetro' else {}
    residuals['transfer_error_mm'] = {'max': m['transfer_error_mm']['max'],
                                      'mean': m['transfer_error_mm']['mean']}
    vf = res.info.get('variance_factor')
    extra = {
        'covariance_scale': 'a priori (sigma0 = 1): multiply by variance_factor for the '
                            'a-posteriori covariance',
        'chi2_test_passed': res.info.get('chi2_test_passed'),
        'chi2_bounds': res.info.get('chi2_bounds'), 'dof': res.info.get('dof'),
        'rejected': [{k: v for k, v in r.items() if k != 'distances'}
                     for r in fb_result.rejected],
    }
    return Field(stations=stations, gcps=gcps, datum=fb_result.datum,
                 method=fb_result.method, variance_factor=vf, residuals=residuals,
                 provenance=provenance, extra=extra)


def build_bag(bag, out, *, report=None, bars=None, scenario=None, truth=True,
              sigma_scale=1.0, progress=None, **options) -> dict:
    """Build the field of ``bag`` into ``out`` (and ``report``); returns the report."""
    from lsmetro_ros.core.fieldbuild import build_field, truth_from_dict
    from lsmetro_ros.io.fileio import load_yaml, provenance

    say = progress or (lambda s: None)
    say(f'reading {bag}')
    meas = read_bag_measurements(bag, sigma_scale=sigma_scale)
    cals, cal_src = load_calibrations(bag, bars=bars, scenario=scenario,
                                      warn=lambda s: print(s, file=sys.stderr))
    tr = None
    tpath = Path(bag) / 'truth.yaml'
    if truth and tpath.exists():
        tr = truth_from_dict(load_yaml(tpath), meas.station_names, meas.gcp_ids,
                             source=str(tpath))
        say('truth.yaml found: the report compares against truth and the CRLB')
    fbr = build_field(meas, cals, truth=tr, progress=say, **options)
    inputs = {'bag': bag}
    if bars is not None:
        inputs['bars'] = bars
    prov = provenance(f'lsmetro field build --method {fbr.method} --datum {fbr.datum}', inputs)
    prov['bar_calibration'] = cal_src
    prov['options'] = {k: v for k, v in options.items()}
    prov['sigma_scale'] = sigma_scale
    return _write_outputs(out, field_from_build(fbr, prov), dict(fbr.report), prov, report,
                          say)


def _progress(quiet=False):
    t0 = time.monotonic()

    def say(msg):
        if not quiet:
            print(f'[{time.monotonic() - t0:6.1f} s] {msg}', file=sys.stderr, flush=True)
    return say


def run_build(args) -> int:
    rep = build_bag(args.bag, args.out, report=args.report, bars=args.bars,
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


# ---------------------------------------------------------------- align-igps

def align_igps_bag(bag, out, *, report=None, epochs_per_point: int = 10, truth: bool = True,
                   progress=None) -> dict:
    """Align the iGPS of ``bag`` to world (the tracker's frame) and write the field file
    ``out`` (station ``igps``) and the report; returns the report."""
    import numpy as np

    from lsmetro_ros.core import igps_alignment as ia
    from lsmetro_ros.core.fieldbuild import rows_from_payloads
    from lsmetro_ros.core.se3 import boxminus, invert, rotation_angle, transform_points
    from lsmetro_ros.io.bag import read_payloads
    from lsmetro_ros.io.extrinsics import Field, Station
    from lsmetro_ros.io.fileio import load_yaml, provenance

    say = progress or (lambda s: None)
    bag = Path(bag)
    if not (bag / 'metadata.yaml').exists():
        raise FileFormatError(bag, 'not a rosbag2 directory (no metadata.yaml)')
    say(f'reading {bag}')
    trk, igps, frames = [], [], set()
    for _t, topic, p in read_payloads(bag, ['/tracker/measurements', '/igps/receivers']):
        if topic == '/tracker/measurements':
            trk.append(p)
            frames.add(str(p.get('frame_id', '')) if isinstance(p, dict) else '')
        else:
            igps.append(p)
    rows = rows_from_payloads(trk)
    mon_frames = {str(p.get('frame_id', '')) for p in trk if isinstance(p, dict) and np.any(
        np.asarray((p['points'] if 'points' in p else p)['kind']) == ia.KIND_MONUMENT)}
    if len(mon_frames) > 1:
        raise FileFormatError(bag, f'monuments measured from {sorted(mon_frames)}: one tracker '
                              'station (its frame is world) is expected', '/tracker/measurements')
    world, ig = ia.monuments_from_rows(rows, igps)
    say(f'{len(world)} monuments measured by the tracker, {len(ig)} seen by the iGPS '
        f'({len(igps)} epochs)')
    al = ia.align_igps(world, ig)
    e3 = ia.epoch_alignment_errors(al, ig, epochs_per_monument=epochs_per_point)
    sig = np.sqrt(np.diag(al.covariance))
    rep = {'method': 'lsmetro (weighted rigid registration of the fused monuments)',
           'tracker_frame': next(iter(mon_frames), None), 'monuments': al.ids,
           'epochs': al.info['epochs_igps'], 'tracker_shots': al.info['shots_world'],
           'variance_factor': al.variance_factor, 'chi2': al.chi2, 'dof': al.dof,
           'covariance_scale': al.covariance_scale,
           'residuals_mm': {int(i): (al.residuals_world[k] * 1e3).tolist()
                            for k, i in enumerate(al.ids)},
           'residual_rms_mm': float(np.sqrt(np.mean(np.sum(al.residuals_world ** 2, 1))) * 1e3),
           'sigma_translation_mm': (sig[:3] * 1e3).tolist(),
           'sigma_rotation_deg': np.rad2deg(sig[3:]).tolist(),
           'alignment_error_mm': {'mean': float(e3.mean() * 1e3), 'max': float(e3.max() * 1e3),
                                  'n': int(e3.size), 'epochs_per_monument': epochs_per_point,
                                  'measure': 'iGPS paper Table 1, 3D: |T_world_igps p_igps '
                                             '- p_tracker| of single iGPS epochs'}}
    tpath = bag / 'truth.yaml'
    if truth and tpath.exists():
        T_true = np.asarray(load_yaml(tpath)['frames']['T_world_igps'], dtype=np.float64)
        d = boxminus(al.T_world_igps, T_true)
        # the error where it matters: at the monuments (the origin of igps is in a corner)
        p_igps = transform_points(invert(T_true), al.points_world)
        pe = np.linalg.norm(transform_points(al.T_world_igps, p_igps) - al.points_world, axis=1)
        rep['truth'] = {'point_error_mm': {'max': float(pe.max() * 1e3),
                                           'mean': float(pe.mean() * 1e3)},
                        'translation_error_mm': float(np.linalg.norm(d[:3]) * 1e3),
                        'rotation_error_deg': float(np.rad2deg(rotation_angle(
                            al.T_world_igps[:3, :3] @ T_true[:3, :3].T))),
                        'mahalanobis_sq': float(d @ np.linalg.solve(al.covariance, d)),
                        'note': 'chi-square with 6 dof expected (mean 6)'}
        say('truth.yaml found: the report compares T_world_igps against truth')
    prov = provenance('lsmetro field align-igps', {'bag': bag})
    fld = Field(stations={'igps': Station('igps', al.T_world_igps, al.covariance)},
                gcps={int(i): (al.points_world[k], al.cov_world[k])
                      for k, i in enumerate(al.ids)},
                datum='station1', method='igps-alignment', variance_factor=al.variance_factor,
                residuals={'rms_m': rep['residual_rms_mm'] * 1e-3,
                           'alignment_error_mm': rep['alignment_error_mm']},
                provenance=prov,
                extra={'covariance_scale': 'a priori x max(1, variance_factor) = '
                                           f'{al.covariance_scale:.3f}',
                       'gcps_are': 'the monuments (tracker SMR positions, fused)'})
    return _write_outputs(out, fld, rep, prov, report, say)


def _write_outputs(out, fld, rep: dict, prov: dict, report, say) -> dict:
    """Write the field file and (if asked) the report JSON with its provenance; returns the
    report."""
    from lsmetro_ros.io.extrinsics import write_field
    from lsmetro_ros.io.fileio import write_json_atomic

    write_field(out, fld)
    say(f'wrote {out}')
    rep['provenance'] = prov
    rep['field_file'] = str(out)
    if report:
        write_json_atomic(report, rep)
        say(f'wrote {report}')
    return rep


def run_align_igps(args) -> int:
    rep = align_igps_bag(args.bag, args.out, report=args.report,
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


# ---------------------------------------------------------------- study

def study(*, scenario='rlshs-field', seeds=20, first_seed=0, gross=0.0, sigma_scale=1.0,
          progress=None, **options) -> dict:
    """The build on ``seeds`` simulated cells; the means issue 4's targets are stated in."""
    import numpy as np

    from lsmetro_ros.core.fieldbuild import (
        build_field,
        calibrations_from_dict,
        measurements_from_rows,
        rows_from_payloads,
        truth_from_dict,
    )
    from lsmetro_ros.core.network_synth import inject_gross_errors
    from lsmetro_ros.sim.cell import Cell
    from lsmetro_ros.sim.scenario import load_scenario

    say = progress or (lambda s: None)
    sc = load_scenario(scenario)
    cals = calibrations_from_dict(certificates_from_scenario(sc), source=scenario)
    runs = []
    for seed in range(first_seed, first_seed + seeds):
        t0 = time.perf_counter()
        cell = Cell(sc, seed=seed)
        rows = rows_from_payloads([e.payload for e in cell.events(instrument='tracker')
                                   if e.topic == '/tracker/measurements'])
        meas = measurements_from_rows(rows, sigma_scale=sigma_scale)
        truth = truth_from_dict(cell.truth(), meas.station_names, meas.gcp_ids)
        rep = build_field(meas, cals, truth=truth, **options).report
        run = {'seed': seed, 'report': rep, 'seconds': time.perf_counter() - t0}
        if gross > 0:
            bad_rows, bad = inject_gross_errors(rows, fraction=gross, seed=seed)
            mg = measurements_from_rows(bad_rows, sigma_scale=sigma_scale)
            rg = build_field(mg, cals, truth=truth, **options).report
            injected = {(f'tracker_{int(rows["station"][i])}', int(rows['target_id'][i]))
                        for i in bad}
            found = {(r['station'], int(r['gcp'])) for r in rg['rejected']}
            m = options.get('method', 'lsmetro')
            run['gross'] = {
                'injected': len(injected), 'found': len(injected & found),
                'false_rejections': len(found - injected),
                'gcp_rms_error_ratio_to_clean': (rg['methods'][m]['gcp_rms_error_mm']
                                                 / rep['methods'][m]['gcp_rms_error_mm']),
                'missed': sorted(injected - found)}
        runs.append(run)
        say(f'seed {seed}: variance factor {rep["variance_factor"]:.3f}, '
            f'lsmetro {rep["methods"]["lsmetro"]["gcp_rms_error_mm"] * 1e3:.1f} um'
            + (f', gross {run["gross"]["found"]}/{run["gross"]["injected"]} found'
               if gross > 0 else ''))
    methods = list(runs[0]['report']['methods'])
    out: dict = {'scenario': scenario, 'seeds': seeds, 'first_seed': first_seed,
                 'sigma_scale': sigma_scale, 'options': options, 'methods': {}}
    for m in methods:
        vals = [r['report']['methods'][m] for r in runs]
        out['methods'][m] = {
            'gcp_rms_error_mm': float(np.mean([v['gcp_rms_error_mm'] for v in vals])),
            'gcp_max_error_mm': float(np.mean([v['gcp_max_error_mm'] for v in vals])),
            'crlb_ratio': float(np.mean([v['crlb_ratio'] for v in vals])),
            'transfer_error_mm': {
                'max': float(np.mean([v['transfer_error_mm']['max'] for v in vals])),
                'mean': float(np.mean([v['transfer_error_mm']['mean'] for v in vals]))}}
    lm = out['methods'].get('lsmetro')
    per_seed_best = [min(r['report']['methods'], key=lambda k: r['report']['methods'][k]
                         ['gcp_rms_error_mm']) for r in runs]
    out['lsmetro_lowest_gcp_rms_in_seeds'] = sum(b == 'lsmetro' for b in per_seed_best)
    out['variance_factor_mean'] = float(np.mean([r['report']['variance_factor'] for r in runs]))
    out['chi2_pass_rate'] = float(np.mean([r['report']['chi2_test_passed'] for r in runs]))
    out['crlb_gcp_rms_mm'] = float(np.mean([r['report']['crlb_gcp_rms_mm'] for r in runs]))
    te = {m: out['methods'][m]['transfer_error_mm']['mean'] for m in methods}
    out['checks'] = {
        'lsmetro_crlb_ratio_le_1.10': bool(lm and lm['crlb_ratio'] <= 1.10),
        'lsmetro_lowest_mean_gcp_rms': bool(lm and all(
            lm['gcp_rms_error_mm'] <= out['methods'][m]['gcp_rms_error_mm'] for m in methods)),
        'best_fit_worst_transfer_error': bool('best-fit' in te and
                                              te['best-fit'] == max(te.values())),
        'best_fit_transfer_error_tens_of_um': bool(
            'best-fit' in te and 0.01 <= te['best-fit'] < 0.1),
    }
    if gross > 0:
        g = [r['gross'] for r in runs]
        out['gross'] = {
            'fraction': gross, 'injected': sum(x['injected'] for x in g),
            'found': sum(x['found'] for x in g),
            'false_rejections': sum(x['false_rejections'] for x in g),
            'gcp_rms_error_ratio_to_clean_mean': float(np.mean(
                [x['gcp_rms_error_ratio_to_clean'] for x in g])),
            'gcp_rms_error_ratio_to_clean_max': float(np.max(
                [x['gcp_rms_error_ratio_to_clean'] for x in g])),
            'missed': [(r['seed'], x['missed']) for r, x in zip(runs, g, strict=True)
                       if x['missed']]}
        out['checks']['all_gross_errors_found'] = out['gross']['found'] == \
            out['gross']['injected']
        out['checks']['within_10_percent_of_clean'] = \
            out['gross']['gcp_rms_error_ratio_to_clean_max'] <= 1.10
    out['seconds_per_seed'] = float(np.mean([r['seconds'] for r in runs]))
    return out


def run_study(args) -> int:
    from lsmetro_ros.io.fileio import write_json_atomic

    opts = build_options(args)
    res = study(scenario=args.scenario, seeds=args.seeds, first_seed=args.first_seed,
                gross=args.gross, sigma_scale=args.sigma_scale,
                progress=_progress(args.json), **opts)
    if args.out:
        write_json_atomic(args.out, res)
    print(json.dumps(res, indent=None if args.json else 2, default=float))
    return 0
