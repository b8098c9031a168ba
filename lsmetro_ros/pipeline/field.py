"""The field pipelines: ``build`` (network adjustment of a survey bag), ``align-igps`` (the
iGPS frame in world from monuments) and ``study`` (the build over simulated seeds).

What each does, its inputs and outputs: ``lsmetro field --help`` (cli/field.py).  Callers:
cli/field.py, nodes/field_builder.py and the tests.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.io import topics as tp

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
    payloads = [p for _, topic, p in read_payloads(bag, [tp.TRACKER_MEASUREMENTS])
                if topic == tp.TRACKER_MEASUREMENTS]
    if not payloads:
        raise FileFormatError(bag, 'no /tracker/measurements messages (empty or truncated bag, '
                              'or not a survey recording)')
    return measurements_from_rows(rows_from_payloads(payloads), sigma_scale=sigma_scale,
                                  source=str(bag))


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
    from lsmetro_ros.io.outputs import check_files

    check_files(out, report, inputs=(bag, bars))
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
                          say, inputs=(bag, bars))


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
    from lsmetro_ros.io.outputs import check_files

    check_files(out, report, inputs=(bag,))
    say = progress or (lambda s: None)
    bag = Path(bag)
    if not (bag / 'metadata.yaml').exists():
        raise FileFormatError(bag, 'not a rosbag2 directory (no metadata.yaml)')
    say(f'reading {bag}')
    trk, igps, frames = [], [], set()
    for _t, topic, p in read_payloads(bag, [tp.TRACKER_MEASUREMENTS, tp.IGPS_RECEIVERS]):
        if topic == tp.TRACKER_MEASUREMENTS:
            trk.append(p)
            frames.add(str(p.get('frame_id', '')) if isinstance(p, dict) else '')
        else:
            igps.append(p)
    rows = rows_from_payloads(trk)
    mon_frames = {str(p.get('frame_id', '')) for p in trk if isinstance(p, dict) and np.any(
        np.asarray((p['points'] if 'points' in p else p)['kind']) == ia.KIND_MONUMENT)}
    if len(mon_frames) > 1:
        raise FileFormatError(bag, f'monuments measured from {sorted(mon_frames)}: one tracker '
                              'station (its frame is world) is expected', tp.TRACKER_MEASUREMENTS)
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
    return _write_outputs(out, fld, rep, prov, report, say, inputs=(bag,))


def _write_outputs(out, fld, rep: dict, prov: dict, report, say, inputs=()) -> dict:
    """Write the field file and (if asked) the report JSON with its provenance, together
    (both or neither; never into an input: io/outputs.py); returns the report."""
    from lsmetro_ros.io.extrinsics import write_field
    from lsmetro_ros.io.fileio import write_json_atomic
    from lsmetro_ros.io.outputs import staged_files

    rep['provenance'] = prov
    rep['field_file'] = str(out)
    with staged_files(out, report or None, inputs=inputs) as (tmp_out, tmp_report):
        write_field(tmp_out, fld)
        if tmp_report is not None:
            write_json_atomic(tmp_report, rep)
    say(f'wrote {out}' + (f' and {report}' if report else ''))
    return rep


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
                                   if e.topic == tp.TRACKER_MEASUREMENTS])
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
