"""The calibration pipelines: ``calibrate_bag`` (T_ics_scanner from a calibration bag) and
``study`` (every method over simulated seeds).  The methods, inputs and outputs:
``lsmetro calibrate --help`` (cli/calibrate.py).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from lsmetro_ros.errors import FileFormatError, InputError
from lsmetro_ros.io import topics as tp


def load_certificates(bag, *, certificates=None, scenario=None) -> tuple[dict, str]:
    """Certificate data and its source (see the module docstring for the order)."""
    from lsmetro_ros.io.configs import load_certificates as load_checked

    if certificates is not None:
        return load_checked(certificates), str(certificates)
    p = Path(bag) / 'certificates.yaml'
    if p.exists():
        return load_checked(p), str(p)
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
    topics = [tp.TRACKER_MEASUREMENTS, tp.TRACKER_ICS_POSE, tp.SCANNER_POINTS,
              tp.SCANNER_INFO, tp.ROBOT_MOVING, tp.IGPS_RECEIVERS, tp.IGPS_SENSOR_POSE]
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

    arts = certs.get('artifacts', {}) if isinstance(certs, dict) else {}
    if any(a.get('type') == 'sphere_board' for a in arts.values()) and \
            certs.get('rig', {}).get('igps_receivers'):
        return igps_data_from_events(events, certs, smr_radius=smr_radius,
                                     frame_points=frame_points, progress=progress,
                                     streams=tp.CALIBRATION_STREAMS)
    return mnct_data_from_events(events, certs, progress=progress,
                                 streams=tp.CALIBRATION_STREAMS)


def calibrate_bag(method: str, bag, out, *, report=None, certificates=None, scenario=None,
                  truth: bool = True, smr_radius: float = 0.00635, frame_points: int = 4,
                  progress=None, accept_poorly_determined: bool = False) -> dict:
    """Calibrate ``T_ics_scanner`` by ``method`` from the run recorded in ``bag``; write the
    calibration file ``out`` (and the report JSON ``report``); returns the report.  A poorly
    determined result raises PoorlyDetermined (nothing written) unless
    ``accept_poorly_determined``: then it is written with ``poorly_determined``."""
    from lsmetro_ros.core.calibration import calibrate
    from lsmetro_ros.io.extrinsics import write_calibration
    from lsmetro_ros.io.fileio import load_yaml, provenance, write_json_atomic
    from lsmetro_ros.io.outputs import check_files, staged_files

    check_files(out, report, inputs=(bag, certificates))
    say = progress or (lambda *a: None)
    bag = Path(bag)
    if not bag.exists():
        raise FileFormatError(bag, 'no such bag directory')
    certs, src = load_certificates(bag, certificates=certificates, scenario=scenario)
    say(f'reading {bag}')
    t0 = time.perf_counter()
    events = read_events(bag)
    say(f'{len(events)} messages; fitting sphere centres')
    data = run_data(events, certs, progress=lambda i, n: say(f'  scan {i}/{n}'),
                    smr_radius=smr_radius, frame_points=frame_points)
    truth_data = None
    truth_path = bag / 'truth.yaml'
    if truth_path.exists() and truth:
        truth_data = load_yaml(truth_path)
    res = calibrate(method, data, truth=truth_data,
                    accept_poorly_determined=accept_poorly_determined)
    if res.poorly_determined:
        print(f'warning: writing a poorly determined calibration (--accept-poorly-determined):'
              f' {res.poorly_determined}', file=sys.stderr)
    res.report['time_s'] = time.perf_counter() - t0
    res.report['certificates'] = src
    prov = provenance(f'lsmetro calibrate {method}', {'bag': bag})
    with staged_files(out, report, inputs=(bag, certificates)) as (tmp_out, tmp_report):
        write_calibration(tmp_out, calibration_file(res, prov))
        if tmp_report is not None:
            write_json_atomic(tmp_report, {**res.report, 'provenance': prov})
    return res.report


# ------------------------------------------------------------------ study

PAPER = {  # RLSHS Fig. 11 (mm, mean calibration error) and iGPS Table 2 (mm, mean)
    'rlshs-mnct': {'conventional': (0.023, 0.028), 'rlshs-mnct': (0.013, 0.016)},
    'igps-cal': {'igps-tracker': (0.0708, 0.0708), 'igps-no-tracker': (0.1140, 0.1140)},
}


def _igps_heldout(seed, Ts, reports, grid_spacing, max_points) -> None:
    """iGPS §5.1: the paper measure on the seed's verification run (the board elsewhere), not
    on the probed sphere the calibration was fitted to (kept as ``..._in_sample_mm``)."""
    from lsmetro_ros.reproduce.igps import heldout_calibration_errors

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
