"""The RLSHS paper reproduced: Fig. 11 (calibration), Table 6 / Fig. 14 (transfer), Table 7 (SSE).

Each seed runs three simulated cells with the paper's instrument specs: ``rlshs-field`` (the
field survey, built by the four methods of core/fieldbuild.py), ``rlshs-mnct`` (the extrinsic
calibration, by core/calibration.py when it is there) and ``rlshs-sse`` (the metric tool at
5 placements over 14 m).  The SSE is computed twice on the same scans:

* paper's method: field ``rlshs``, calibration ``rlshs-mnct``, the ICS pose shot nearest to
  each scan;
* lsmetro: field ``lsmetro``, calibration ``lsmetro``, the covariance-weighted fusion of all
  ICS pose shots of the resting scanner (``pose_mode='dwell'``).

Where the calibration pipeline is not available both use the true ``T_ics_scanner`` and the
rows say so.  What-ifs (lsmetro only): ICS nests spread wider, longer dwell (more pose shots).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lsmetro_ros.verify import centres as ce
from lsmetro_ros.verify import common as cm
from lsmetro_ros.verify import sse as sse_mod

PAPER = 'RLSHS'
TABLE6 = {  # method: (MPE, ME) mm, RLSHS Table 6
    'best-fit': (0.185, 0.078), 'single-constraint': (0.082, 0.036), 'rlshs': (0.067, 0.033)}
FIG14 = {  # method: per local station 1-3 mean transfer error, mm (RLSHS §5.3, Fig. 14)
    'best-fit': (0.083, 0.061, 0.059), 'single-constraint': (0.032, 0.026, 0.025),
    'rlshs': (0.023, 0.022, 0.020)}
FIG11 = {'conventional': (0.026, 0.023, 0.028), 'rlshs-mnct': (0.014, 0.013, 0.016)}
TABLE7 = {('D1', 'mpe'): 0.113, ('D1', 'me'): 0.108, ('D2', 'mpe'): 0.117, ('D2', 'me'): 0.112,
          ('all', 'mpe'): 0.117, ('all', 'me'): 0.112}
METHOD_LABEL = {'best-fit': 'best-fit (SpatialAnalyzer)', 'single-constraint':
                'single-distance constraint', 'rlshs': 'proposed (RLSHS §4)'}


@dataclass
class SeedRun:
    """Everything one seed produced (numbers in SI unless the key says mm)."""

    seed: int
    field_report: dict[str, Any] | None = None
    field_build: Any = None
    calibration: dict[str, Any] = field(default_factory=dict)
    sse: dict[str, sse_mod.SseOutcome] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _calibrations(seed: int, cfg: dict, say, **kw) -> tuple[dict, list[str]]:
    """``{method: (T_ics_scanner, cov, report)}`` from the calibration pipeline, or {} and
    the reason."""
    from lsmetro_ros.verify import calib_adapter
    return calib_adapter.rlshs_calibrations(seed, cfg, say, **kw)


def sse_config(cfg: dict) -> dict:
    """The SSE settings of the config's ``sse`` section, in SI units."""
    s = cfg.get('sse', {})
    return {'mpe_limit_m': float(s.get('mpe_limit_mm', 0.2)) * 1e-3,
            'nominal_radius': float(s.get('sphere_diameter_mm', 25.4)) * 5e-4,
            'scanner_sigma': float(s.get('scanner_sigma_mm', 0.0125)) * 1e-3,
            'gate_m': float(s.get('label_gate_mm', 5.0)) * 1e-3,
            'plate_aid': s.get('plate_aid'),
            'pairs': [(p['name'], int(p['a']), int(p['b'])) for p in s.get(
                'pairs', [{'name': 'D1', 'a': 1, 'b': 2}, {'name': 'D2', 'a': 3, 'b': 4}])]}


def run_sse_cell(seed: int, cfg: dict, *, extrinsics: dict, scenario=None,
                 grid_spacing_m: float | None = None, tracker_noise_scale: float = 1.0,
                 say=None) -> dict:
    """The SSE cell of one seed under several extrinsics.

    extrinsics : ``{label: (T_world_station dict, T_ics_scanner, cov_ics, pose_mode,
    plate_aid)}`` (plate_aid: a dict of sse.sse_from_events, or None).
    Returns ``{label: SseOutcome}``; the sphere fits are shared (they do not depend on the
    extrinsics).
    """
    from lsmetro_ros.sim.cell import Cell

    say = say or (lambda m: None)
    sc = sse_config(cfg)
    cell = Cell(scenario or 'rlshs-sse', seed=seed, grid_spacing_m=grid_spacing_m,
                tracker_noise_scale=tracker_noise_scale)
    events = cell.events()
    fits = ce.fit_scans(events, nominal_radius=sc['nominal_radius'],
                        sigma=sc['scanner_sigma'],
                        plate=any(v[4] is not None for v in extrinsics.values()))
    say(f'  seed {seed}: {len(fits)} sphere views fitted')
    truth = {i: np.asarray(r['xyz']) for i, r in cell.targets.items()
             if r['type'] in ('ceramic_sphere', 'tooling_ball')}
    cert = cell.certificates()
    out = {}
    for label, (Tws, T_is, C_is, mode, plate) in extrinsics.items():
        out[label] = sse_mod.sse_from_events(
            events, cert, T_world_station=Tws, T_ics_scanner=T_is, cov_ics_scanner=C_is,
            reference=cell.setup_plan(), pairs=sc['pairs'], mpe_limit_m=sc['mpe_limit_m'],
            pose_mode=mode, nominal_radius=sc['nominal_radius'], fits=fits, truth=truth,
            calibration_sigma_m=cert['artifacts'][next(iter(cert['artifacts']))][
                'distance_sigma_m'], gate_m=sc['gate_m'], plate_aid=plate)
    return out


def run_seed(seed: int, cfg: dict, *, quick: bool = False, tracker_noise_scale: float = 1.0,
             calibrate: bool = True, say=None) -> SeedRun:
    """Field, calibration and SSE of one seed (see the module docstring).

    tracker_noise_scale : multiplies the simulated tracker noise (a what-if and a test that
    the rows are computed: the errors must grow with it).
    calibrate : run the rlshs-mnct calibration (else the true T_ics_scanner, said so).
    """
    from lsmetro_ros.sim.cell import Cell

    say = say or (lambda m: None)
    run = SeedRun(seed)
    say(f'seed {seed}: field survey (rlshs-field) and field build, 4 methods')
    b = cm.build_field_from_cell(Cell('rlshs-field', seed=seed,
                                      tracker_noise_scale=tracker_noise_scale),
                                 sigma_scale=tracker_noise_scale)
    run.field_build, run.field_report = b, b.report
    if calibrate:
        say(f'seed {seed}: calibration (rlshs-mnct), 3 methods')
        cals, why = _calibrations(seed, cfg, say, tracker_noise_scale=tracker_noise_scale,
                                  quick=quick)
    else:
        cals, why = {}, ['not available: calibration skipped (calibrate=False)']
    run.calibration = cals
    run.notes += why
    true_cal = Cell('rlshs-sse', seed=seed).true_calibration()

    def cal_for(method):
        if method in cals:
            return cals[method][0], cals[method][1]
        return true_cal.T_ics_scanner, true_cal.covariance

    ext = {}
    plate = sse_config(cfg)['plate_aid']
    for label, fm, calm, mode, pa in (('paper', 'rlshs', 'rlshs-mnct', 'nearest', None),
                                      ('lsmetro', 'lsmetro', 'lsmetro', 'dwell', plate),
                                      ('lsmetro-no-plate', 'lsmetro', 'lsmetro', 'dwell', None)):
        T_is, C_is = cal_for(calm)
        ext[label] = (cm.station_poses(cm.field_of(b, fm)), T_is, C_is, mode, pa)
    say(f'seed {seed}: SSE cell (rlshs-sse), 5 placements')
    grid = cfg.get('sse', {}).get('grid_spacing_m_quick' if quick else 'grid_spacing_m')
    scen = cm.reduced_scenario('rlshs-sse', stations=2) if quick else None
    run.sse = run_sse_cell(seed, cfg, extrinsics=ext, scenario=scen, grid_spacing_m=grid,
                           tracker_noise_scale=tracker_noise_scale, say=say)
    return run


def run_whatifs(seeds, cfg: dict, *, quick: bool = False, say=None) -> list[dict]:
    """SSE of the lsmetro chain with the true extrinsics under layout / shot what-ifs."""
    from lsmetro_ros.sim.cell import Cell

    say = say or (lambda m: None)
    cases = [('baseline (paper layout, 6 s dwell)', {}),
             ('ICS nests 2x wider', {'ics_scale': 2.0}),
             ('ICS nests 3x wider', {'ics_scale': 3.0}),
             ('3x the pose shots (18 s dwell)', {'dwell_s': 18.0}),
             ('3x the pose shots, no plate aid', {'dwell_s': 18.0, 'no_plate': True}),
             ('no plate aid (pose shots fused only)', {'no_plate': True}),
             ('one pose shot per scan, no plate aid (paper)', {'nearest': True,
                                                               'no_plate': True})]
    plate = sse_config(cfg)['plate_aid']
    grid = cfg.get('sse', {}).get('grid_spacing_m_quick' if quick else 'grid_spacing_m')
    out = []
    for name, kw in cases:
        res = []
        for s in seeds:
            opts = {k: v for k, v in kw.items() if k not in ('nearest', 'no_plate')}
            if quick:
                opts['stations'] = 2
            sc = cm.reduced_scenario('rlshs-sse', **opts)
            cell = Cell(sc, seed=s)
            fld, cal = cell.true_field(), cell.true_calibration()
            mode = 'nearest' if kw.get('nearest') else 'dwell'
            o = run_sse_cell(s, cfg, scenario=sc, grid_spacing_m=grid, extrinsics={
                'x': (cm.station_poses(fld), cal.T_ics_scanner, cal.covariance, mode,
                      None if kw.get('no_plate') else plate)})['x']
            res.append(o)
        mpe = [o.spacing.mpe_m * 1e3 for o in res]
        me = [o.spacing.me_m * 1e3 for o in res]
        sig = [float(np.sqrt(np.mean(o.sigmas_m ** 2))) * 1e3 for o in res]
        out.append({'case': name, 'mpe_mm': cm.seed_stats(mpe), 'me_mm': cm.seed_stats(me),
                    'predicted_sigma_mm': cm.seed_stats(sig)})
        say(f'what-if {name}: MPE {np.mean(mpe):.4f} mm, predicted sigma {np.mean(sig):.4f} mm')
    return out


def expected_mpe(cov_d, groups, *, draws: int = 4000, seed: int = 0) -> dict[str, float]:
    """Expected MPE (mean over draws of max |e| per group and over all) of distance errors
    drawn from N(0, cov_d) (m): what an estimator at the predicted uncertainty would show."""
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(cov_d + np.eye(len(cov_d)) * 1e-18)
    e = np.abs(rng.standard_normal((draws, len(cov_d))) @ L.T)
    g = np.asarray(groups)
    out = {name: float(e[:, g == name].max(axis=1).mean()) for name in dict.fromkeys(g)}
    out['all'] = float(e.max(axis=1).mean())
    out.update({f'me_{name}': float(e[:, g == name].mean()) for name in dict.fromkeys(g)})
    out['me_all'] = float(e.mean())
    return out


def rows_from_runs(runs: list[SeedRun]) -> list[cm.Row]:
    """The headline rows (mean over seeds) of the RLSHS reproduction."""
    rows: list[cm.Row] = []
    n = len(runs)
    # Fig. 11 calibration
    for meth, vals in FIG11.items():
        for pos, pv in enumerate(vals, start=1):
            key = f'position{pos}'
            pm = [r.calibration.get(meth, (None, None, {}))[2].get('per_position_mm', {})
                  .get(key) for r in runs]
            lm = [r.calibration.get('lsmetro', (None, None, {}))[2].get('per_position_mm', {})
                  .get(key) for r in runs]
            metric = f'Fig. 11 mean calibration error, {meth}, position {pos}'
            if all(v is None for v in pm):
                why = '; '.join(sorted({w.removeprefix('not available: ') for r in runs
                                        for w in r.notes})) or 'calibration per-position errors'
                rows.append(cm.missing(PAPER, metric, pv, why))
                continue
            rows.append(cm.Row(PAPER, metric, pv, cm.seed_stats(pm)['mean'],
                               cm.seed_stats(lm)['mean'], None,
                               detail={'seeds': n, 'paper_method_std': cm.seed_stats(pm)['std']}))
    # Table 6 transfer
    for meth, (pv_mpe, pv_me) in TABLE6.items():
        for stat, pv in (('max', pv_mpe), ('mean', pv_me)):
            ours = [r.field_report['methods'][meth]['transfer_error_mm'][stat] for r in runs]
            lm = [r.field_report['methods']['lsmetro']['transfer_error_mm'][stat] for r in runs]
            s1, s2 = cm.seed_stats(ours), cm.seed_stats(lm)
            rows.append(cm.Row(PAPER, f'Table 6 transfer error {"MPE" if stat == "max" else "ME"}'
                               f', {METHOD_LABEL[meth]}', pv, s1['mean'], s2['mean'], None,
                               detail={'seeds': n, 'paper_method_std': s1['std'],
                                       'lsmetro_std': s2['std']}))
    for meth, vals in FIG14.items():
        for k, pv in enumerate(vals):
            st = f'tracker_{k + 2}'
            ours = [r.field_report['methods'][meth]['transfer_error_mm']['per_station']
                    .get(st, {}).get('mean') for r in runs]
            lm = [r.field_report['methods']['lsmetro']['transfer_error_mm']['per_station']
                  .get(st, {}).get('mean') for r in runs]
            rows.append(cm.Row(PAPER, f'Fig. 14 mean transfer error, local station {k + 1} '
                               f'({st}), {METHOD_LABEL[meth]}', pv, cm.seed_stats(ours)['mean'],
                               cm.seed_stats(lm)['mean'], None, detail={'seeds': n}))
    gr = [r.field_report['methods']['rlshs']['gcp_rms_error_mm'] for r in runs]
    gl = [r.field_report['methods']['lsmetro']['gcp_rms_error_mm'] for r in runs]
    cr = [r.field_report['crlb_gcp_rms_mm'] for r in runs]
    rows.append(cm.Row(PAPER, 'GCP RMS error against truth (not in the paper)', None,
                       cm.seed_stats(gr)['mean'], cm.seed_stats(gl)['mean'],
                       cm.seed_stats(cr)['mean'], note='CRLB: RMS of the bound\'s sigmas',
                       detail={'seeds': n}))
    # Table 7 SSE
    cal_note = ''
    if not all(('rlshs-mnct' in r.calibration and 'lsmetro' in r.calibration) for r in runs):
        cal_note = 'calibration: true T_ics_scanner (calibration pipeline not available)'
    for (dist, stat), pv in TABLE7.items():
        vals = {}
        for lab in ('paper', 'lsmetro'):
            v = []
            for r in runs:
                o = r.sse[lab]
                if dist == 'all':
                    v.append((o.spacing.mpe_m if stat == 'mpe' else o.spacing.me_m) * 1e3)
                else:
                    v.append(o.spacing.per_distance[dist][stat] * 1e3)
            vals[lab] = cm.seed_stats(v)
        ex = []
        for r in runs:
            o = r.sse['lsmetro']
            e = expected_mpe(o.cov_d, [row.name for row in o.spacing.rows], seed=r.seed)
            key = dist if stat == 'mpe' else f'me_{dist}'
            ex.append(e[key] * 1e3)
        name = 'over 14 m (D1 and D2)' if dist == 'all' else dist
        rows.append(cm.Row(PAPER, f'Table 7 SSE {stat.upper()}, {name}', pv,
                           vals['paper']['mean'], vals['lsmetro']['mean'],
                           cm.seed_stats(ex)['mean'],
                           note='; '.join(x for x in (cal_note, 'CRLB column: expected value '
                                                      'at the predicted covariance') if x),
                           detail={'seeds': n, 'paper_method_std': vals['paper']['std'],
                                   'lsmetro_std': vals['lsmetro']['std']}))
    for stat in ('mpe', 'me'):
        v = [(r.sse['lsmetro-no-plate'].spacing.mpe_m if stat == 'mpe' else
              r.sse['lsmetro-no-plate'].spacing.me_m) * 1e3 for r in runs
             if 'lsmetro-no-plate' in r.sse]
        if v:
            rows.append(cm.Row(PAPER, f'Table 7 SSE {stat.upper()}, over 14 m, lsmetro without '
                               'the plate aid', TABLE7[('all', stat)], None,
                               cm.seed_stats(v)['mean'], None,
                               note='pose shots fused, no plate constraint',
                               detail={'seeds': n, 'std': cm.seed_stats(v)['std']}))
    # normalised errors
    z = {lab: np.concatenate([_z(r.sse[lab]) for r in runs]) for lab in ('paper', 'lsmetro')}
    from lsmetro_ros.core.verify import chi2_test
    tests = {lab: chi2_test(v) for lab, v in z.items()}
    rows.append(cm.Row(PAPER, 'SSE normalised errors: chi2 / dof over seeds (1 = consistent)',
                       None, tests['paper']['statistic'] / tests['paper']['dof'],
                       tests['lsmetro']['statistic'] / tests['lsmetro']['dof'], None, unit='1',
                       note=f"p = {tests['paper']['p_value']:.3f} (paper's), "
                            f"{tests['lsmetro']['p_value']:.3f} (lsmetro); pass at alpha 0.01: "
                            f"{tests['paper']['passed']}, {tests['lsmetro']['passed']}",
                       detail={'tests': tests}))
    return rows


def _z(o: sse_mod.SseOutcome) -> np.ndarray:
    """Whitened distance errors of one run (joint covariance)."""
    L = np.linalg.cholesky(o.cov_d)
    return np.linalg.solve(L, o.errors_m)


# ------------------------------------------------------------------ the whole reproduction

PROCEDURE = """\
Simulation with the paper's instrument specs (Leica AT960-MR: +-(15 um + 6 ppm L), 1.7" at
k = 2; Gocator 3: VDE 0.025 mm at k = 2; CMM-calibrated artifacts +-2 um at k = 2), one
independent seed per run, the mean over the seeds in the table (std in results.json).

- Table 6 / Fig. 14 (transfer error): `rlshs-field` survey (4 stations, 5 MDCC bars x 8
  nests), field built by best-fit, single-distance constraint, the paper's method (RLSHS §4)
  and lsmetro (weighted bundle); for every GCP seen from station k >= 2, the distance between
  station k's own measurement mapped with the method's T_world_tracker_k and the method's
  world coordinates (core/fieldbuild.transfer_errors); MPE = max, ME = mean.
- Fig. 11 (calibration error): `rlshs-mnct` at 3 positions, calibration by `conventional`,
  `rlshs-mnct` and `lsmetro`; error = the dispersion of the common points transformed with
  the calibration (RLSHS §5.2).
- Table 7 (sphere spacing error, VDI/VDE 2634-3 as RLSHS §5.4): `rlshs-sse`, the metric tool
  (D1 = 851.476 mm, D2 = 1007.418 mm) at 5 placements through the 14 m volume, tracker at
  station 4 following the ICS nests, one viewpoint per sphere; sphere centres fitted in each
  scan (RLSHS §3.2 chain), mapped by field x ICS pose x calibration, views fused; error =
  measured - calibrated distance; MPE = max |e| and ME = mean |e| over the placements.
  Paper's method: field `rlshs`, calibration `rlshs-mnct`, the ICS pose shot nearest each
  scan. lsmetro: field `lsmetro`, calibration `lsmetro`, every ICS pose shot of the resting
  scanner fused with covariance weights, then the pose shots of one placement refined with
  the tool's plate seen around every sphere as one plane (verify/plane_aid.py; assumed
  flatness between patches 20 urad / 20 um, config/verify/rlshs.yaml).
- Pass criterion (SSE): every |e| <= 0.2 mm (the paper's threshold, config/verify/rlshs.yaml).
- Uncertainty check: each distance's predicted sigma from the joint covariance of the centres
  (shared field and calibration terms kept); the whitened errors of all distances of all
  seeds against chi-square (two-sided, alpha = 0.01).
"""


def reproduce(out_dir, *, seeds: int = 3, quick: bool = False, whatif_seeds: int | None = None,
              config: str = 'rlshs', first_seed: int = 1, tracker_noise_scale: float = 1.0,
              say=None, force: bool = False):
    """Run the RLSHS reproduction over ``seeds`` seeds and write the report into ``out_dir``.

    quick : the reduced form (2 of the 5 SSE placements, a coarser scanner grid) for tests.
    Returns ``(rows, runs, whatifs)``.
    """
    from lsmetro_ros.report import figures as fg
    from lsmetro_ros.report.writer import write_report

    say = say or (lambda m: None)
    cfg = cm.load_config(config)
    seed_list = list(range(int(first_seed), int(first_seed) + int(seeds)))
    runs = []
    for s in seed_list:
        runs.append(run_seed(s, cfg, quick=quick, tracker_noise_scale=tracker_noise_scale,
                             say=say))
    rows = rows_from_runs(runs)
    nw = whatif_seeds if whatif_seeds is not None else (1 if quick else min(3, len(seed_list)))
    whatifs = run_whatifs(seed_list[:max(nw, 0)], cfg, quick=quick, say=say) if nw else []
    for w in whatifs:
        rows.append(cm.Row(PAPER, f'What-if (true extrinsics): SSE MPE over 14 m, {w["case"]}',
                           None, None, w['mpe_mm']['mean'], w['predicted_sigma_mm']['mean'],
                           note='CRLB column: RMS predicted sigma of the distances',
                           detail=w))
    sections = [('Procedure', PROCEDURE), ('Verdicts', _verdicts(runs, cfg)),
                ('Predicted against observed, per distance', _per_distance_text(runs)),
                ('What a wider ICS layout or more pose shots would buy', _whatif_text(whatifs)),
                ('Notes', '\n'.join(f'- {n}' for n in sorted({x for r in runs
                                                             for x in r.notes})) or '- none')]

    def figures(d):
        return _figures(d, runs, rows, whatifs, cfg, fg)

    write_report(out_dir, title='RLSHS reproduced in simulation', rows=rows, sections=sections,
                 figures=figures, method='lsmetro reproduce rlshs',
                 command=cm.REPRODUCE_COMMAND, force=force,
                 extra={'paper': PAPER, 'seeds': seed_list, 'quick': bool(quick),
                        'tracker_noise_scale': tracker_noise_scale,
                        'whatifs': cm._plain(whatifs)})
    return rows, runs, whatifs


def _verdicts(runs, cfg) -> str:
    lim = sse_config(cfg)['mpe_limit_m'] * 1e3
    out = [f'| seed | method | SSE MPE (mm) | SSE ME (mm) | pass (<= {lim:.3f} mm) | chi2 p |',
           '|---|---|---|---|---|---|']
    for r in runs:
        for lab, o in r.sse.items():
            out.append(f'| {r.seed} | {lab} | {o.spacing.mpe_m * 1e3:.4f} | '
                       f'{o.spacing.me_m * 1e3:.4f} | {"yes" if o.spacing.passed else "NO"} | '
                       f'{o.test["p_value"]:.3f} |')
    return '\n'.join(out)


def per_distance_consistency(runs, label: str = 'lsmetro') -> list[dict]:
    """Per (placement, distance): RMS error over the seeds, RMS predicted sigma, and the
    chi-square test of its normalised errors (one per seed)."""
    from lsmetro_ros.core.verify import chi2_test

    keys = [(r.placement, r.name) for r in runs[0].sse[label].spacing.rows]
    out = []
    for key in keys:
        e, sg = [], []
        for run in runs:
            for row in run.sse[label].spacing.rows:
                if (row.placement, row.name) == key:
                    e.append(row.error_m)
                    sg.append(row.sigma_m)
        e, sg = np.array(e), np.array(sg)
        t = chi2_test(e / sg)
        out.append({'placement': key[0], 'distance': key[1], 'n': int(e.size),
                    'rms_error_mm': float(np.sqrt(np.mean(e ** 2))) * 1e3,
                    'rms_sigma_mm': float(np.sqrt(np.mean(sg ** 2))) * 1e3,
                    'mean_error_mm': float(e.mean()) * 1e3, 'chi2_p': t['p_value'],
                    'passed': t['passed']})
    return out


def _per_distance_text(runs) -> str:
    out = []
    for label in ('lsmetro', 'paper'):
        rows = per_distance_consistency(runs, label)
        out += [f'{label} chain over {len(runs)} seed(s): RMS error and mean error over the '
                'seeds against the RMS predicted sigma; chi-square of the normalised errors '
                '(alpha 0.01).', '',
                '| placement | distance | RMS error (mm) | mean error (mm) | predicted sigma '
                '(mm) | ratio | chi2 p | consistent |', '|---|---|---|---|---|---|---|---|']
        for d in rows:
            out.append(f'| {d["placement"]} | {d["distance"]} | {d["rms_error_mm"]:.4f} | '
                       f'{d["mean_error_mm"]:+.4f} | {d["rms_sigma_mm"]:.4f} | '
                       f'{d["rms_error_mm"] / d["rms_sigma_mm"]:.2f} | {d["chi2_p"]:.3f} | '
                       f'{"yes" if d["passed"] else "NO"} |')
        out.append('')
    return '\n'.join(out)


def _whatif_text(whatifs) -> str:
    if not whatifs:
        return 'not run (whatif_seeds = 0)'
    out = ['SSE of the lsmetro chain with the true field and calibration (so only the pose '
           'reference and the scans vary), mean over the what-if seeds.', '',
           '| case | SSE MPE (mm) | SSE ME (mm) | predicted sigma of a distance (mm) |',
           '|---|---|---|---|']
    for w in whatifs:
        out.append(f'| {w["case"]} | {w["mpe_mm"]["mean"]:.4f} | {w["me_mm"]["mean"]:.4f} | '
                   f'{w["predicted_sigma_mm"]["mean"]:.4f} |')
    return '\n'.join(out)


def _figures(d, runs, rows, whatifs, cfg, fg):
    figs = []
    r0 = runs[0]
    res = r0.field_build.results['lsmetro']
    stations = {n: (res.T_world_tracker[k], res.cov_station[k])
                for k, n in enumerate(r0.field_build.meas.station_names)}
    gcps = {g: (res.X_world[i], res.cov_gcp[i]) for i, g in
            enumerate(r0.field_build.meas.gcp_ids)}
    o = r0.sse['lsmetro']
    spheres = {g: (o.centres[k], o.cov_centres[3 * k:3 * k + 3, 3 * k:3 * k + 3])
               for k, g in enumerate(o.labels)}
    fg.layout(d / 'layout.png', stations=stations, gcps=gcps, spheres=spheres,
              title=f'RLSHS cell, lsmetro field (seed {r0.seed})')
    figs.append(('layout.png', 'Stations, GCPs (lsmetro field) and metric-tool spheres with '
                 '2-sigma ellipses (magnified as printed)'))
    series = {}
    for lab in ('paper', 'lsmetro'):
        ob = r0.sse[lab]
        series[lab] = [(f'{row.placement} {row.name}', row.error_m, row.sigma_m)
                       for row in ob.spacing.rows]
    fg.error_bars(d / 'sse_errors.png', series, limit_m=sse_config(cfg)['mpe_limit_m'],
                  title=f'Sphere spacing errors per placement (seed {r0.seed}), limit dashed')
    figs.append(('sse_errors.png', 'Sphere spacing error of each distance with its predicted '
                 '2-sigma bar; red dashed: the 0.2 mm MPE limit'))
    pts, err, sig = [], [], []
    for r in runs:
        ob = r.sse['lsmetro']
        if ob.sphere_errors is None:
            continue
        for k in range(len(ob.labels)):
            pts.append(ob.centres[k])
            err.append(np.linalg.norm(ob.sphere_errors[k]))
            sig.append(np.sqrt(np.trace(ob.cov_centres[3 * k:3 * k + 3, 3 * k:3 * k + 3])))
    if pts:
        fg.error_map(d / 'error_map.png', np.array(pts), np.array(err), sigmas_m=np.array(sig),
                     title='lsmetro sphere-centre error against truth, all seeds')
        figs.append(('error_map.png', 'Sphere-centre 3D error against truth over the volume '
                     '(lsmetro chain), with the predicted 1-sigma (3D)'))
    z = {lab: np.concatenate([_z(r.sse[lab]) for r in runs]) for lab in ('paper', 'lsmetro')}
    fg.normalised_histogram(d / 'normalised_errors.png', z,
                            title='SSE distance errors / predicted sigma (whitened)')
    figs.append(('normalised_errors.png', 'Whitened SSE distance errors against N(0, 1)'))
    t6 = [row for row in rows if row.metric.startswith('Table 6')]
    fg.bars(d / 'table6.png', [row.metric.replace('Table 6 transfer error ', '') for row in t6],
            {'paper': [row.paper_value for row in t6],
             "ours, paper's method": [row.paper_method for row in t6],
             'ours, lsmetro': [row.lsmetro for row in t6]},
            ylabel='transfer error (mm)', title='RLSHS Table 6: station transfer errors')
    figs.append(('table6.png', 'Station transfer errors of the GCPs (Table 6)'))
    if whatifs:
        fg.bars(d / 'whatif.png', [w['case'] for w in whatifs],
                {'SSE MPE': [w['mpe_mm']['mean'] for w in whatifs],
                 'predicted sigma': [w['predicted_sigma_mm']['mean'] for w in whatifs]},
                ylabel='mm', title='What-ifs: ICS layout and pose shots (true extrinsics)')
        figs.append(('whatif.png', 'What a wider ICS layout or more pose shots would buy'))
    return figs
