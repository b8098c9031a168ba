"""Verification of the iGPS cell (``lsmetro demo --scenario igps``) and its report.

The cell's chain is ``T_world_scanner = T_world_igps @ T_igps_ics(t) @ T_ics_scanner``:
the field file's ``T_world_igps`` (``lsmetro field align-igps``, iGPS paper Experiment I),
the i5IS sensor pose stream ``/igps/sensor_pose`` and the calibration (``lsmetro calibrate``
on an ``igps-cal`` run).  :func:`verify_and_report` computes

* the sphere spacing error through that chain (:func:`sse_test`, on an ``igps-sse`` run):
  the metric tool at 4 placements across the iGPS volume, pass when every
  ``|error| <= mpe_limit_mm`` of ``config/verify/igps-cell.yaml``;
* the alignment numbers (Table 1's measure) from the field report and the calibration's
  numbers from its report, with their errors against truth;
* the key features (sphere and hole centres) of the live inspection against truth, tested
  jointly (:func:`lsmetro_ros.verify.inspection.key_feature_test`);

and writes ``report.md``, ``report.html``, ``results.json`` and figures.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from lsmetro_ros.io import topics as tp
from lsmetro_ros.verify import common as cm

SSE_PROCEDURE = (
    'Sphere spacing in the manner of VDI/VDE 2634-3 (as RLSHS §5.4 applies it) through the '
    'iGPS chain: the metric tool (S1-S2 = 851.476 mm, S3-S4 = 1007.418 mm) at 4 placements, '
    'heights and orientations across the iGPS volume (igps-sse), each sphere scanned in its '
    'own posture; every sphere fitted in its scan (RLSHS §3.2), mapped to world by '
    'T_world_igps (field) x T_igps_ics (the i5IS sensor poses within pose_window_s of the '
    'scan fused) x T_ics_scanner (calibration); per placement D1 and D2 against their '
    'calibrated values. MPE = max |error|, ME = mean |error|; predicted sigma of each '
    'distance from the joint covariance; whitened errors tested against chi-square '
    '(alpha 0.01).')

LEFT_OUT = """\
- **The alignment is made once, from 4 monuments, with one tracker station**: the iGPS
  paper's Experiment I. Systematic iGPS errors over the volume (the transmitters' constant
  fan errors of the simulation) are not calibrated; they reach the results through the
  alignment and through every sensor pose, and the alignment covariance (scaled by its
  variance factor) only partly covers them.
- **The calibration board stays where it was calibrated** (igps-cal): the calibration is
  used elsewhere in the volume, as in the paper's Experiments II-III.
- **No laser tracker in the inspection**: the sphere distances are checked against their
  CMM values (the metric tool), not against SMR-probed centres (the paper's LT reference of
  Experiments II-III is `lsmetro reproduce igps`).
- **No temperature, no transmitter drift over time, no line-of-sight losses by people or
  the robot arm**: every epoch sees the rig receivers unless the scene's plates occlude.
- **The scanner is the Gocator 3210 model of config/instruments** (data-sheet figures, not
  the paper's).
"""


def sse_test(*, bag, field_file=None, calib_file=None, config: str = 'igps-cell',
             mpe_limit_mm: float | None = None, progress=None) -> dict[str, Any]:
    """The SSE through the iGPS chain on a simulated ``igps-sse`` bag (:data:`SSE_PROCEDURE`);
    the field must hold the station ``igps``.  Returns the dict of
    :func:`lsmetro_ros.verify.acceptance.sse_result`."""
    from lsmetro_ros.errors import InputError
    from lsmetro_ros.reproduce import rlshs
    from lsmetro_ros.verify import acceptance as ac
    from lsmetro_ros.verify import sse

    cfg = cm.load_config(config)
    sc = rlshs.sse_config(cfg)
    if mpe_limit_mm is not None:
        sc['mpe_limit_m'] = float(mpe_limit_mm) * 1e-3
    events, cell = ac._source(bag, None, 0)
    # the resting robot's sensor poses: those within pose_window_s of the scan, not the
    # /robot/moving intervals (a Bool without a stamp: the bag holds its receive time, which
    # lags by up to seconds of sim time and varies from run to run)
    events = [e for e in events if ce_topic(e) != tp.ROBOT_MOVING]
    window_ns = int(float(cfg['sse'].get('pose_window_s', 2.0)) * 1e9)
    fld, cal, src = ac._extrinsics(cell, field_file, calib_file)
    if 'igps' not in fld.stations:
        raise InputError('field_file', 'a field with the station igps (lsmetro field '
                         'align-igps)', sorted(fld.stations))
    truth = {i: np.asarray(r['xyz']) for i, r in cell.targets.items()
             if r['type'] in ('ceramic_sphere', 'tooling_ball')}
    o = sse.sse_from_events(events, cell.certificates(), T_world_station=cm.station_poses(fld),
                            T_ics_scanner=cal.T_ics_scanner, cov_ics_scanner=cal.covariance,
                            reference=cell.setup_plan(), pairs=sc['pairs'],
                            mpe_limit_m=sc['mpe_limit_m'],
                            pose_mode='dwell', nominal_radius=sc['nominal_radius'],
                            scanner_sigma=sc['scanner_sigma'], truth=truth,
                            gate_m=sc['gate_m'], pose_topic=tp.IGPS_SENSOR_POSE,
                            max_gap_ns=window_ns, progress=progress)
    res = ac.sse_result(o, sc['mpe_limit_m'], extrinsics=src, pose_mode='dwell',
                        pose_topic=tp.IGPS_SENSOR_POSE)
    res['procedure'] = SSE_PROCEDURE
    if o.sphere_errors is not None and len(o.sphere_errors):
        res['results']['sphere_error_rms_mm'] = float(
            np.sqrt(np.mean(np.sum(o.sphere_errors ** 2, 1))) * 1e3)
    return res


def ce_topic(e) -> str:
    """The topic of an event (an Event or a ``(t, topic, payload)`` tuple)."""
    return e.topic if hasattr(e, 'topic') else e[1]


def _load(x):
    if x is None or isinstance(x, dict):
        return x
    return json.loads(Path(x).read_text())


def verify_and_report(out_dir, *, field_file, calib_file, field_report=None,
                      calib_report=None, inspection_bag=None, truth=None, sse_bag=None,
                      live: dict | None = None, config: str = 'igps-cell',
                      progress=None, force: bool = False) -> dict[str, Any]:
    """Verify the iGPS cell's job and write the report into ``out_dir`` (replaced
    atomically).  Returns ``{'out_dir', 'sse', 'alignment', 'calibration', 'features',
    'rows'}`` (mm where named)."""
    from lsmetro_ros.io.extrinsics import read_calibration, read_field
    from lsmetro_ros.report.writer import write_report
    from lsmetro_ros.reproduce import igps as ig
    from lsmetro_ros.verify import inspection as insp

    say = progress or (lambda m: None)
    fld, cal = read_field(field_file), read_calibration(calib_file)
    cfg = cm.load_config(config)
    rows: list[cm.Row] = []
    sections: list[tuple[str, str]] = []
    summary: dict[str, Any] = {'out_dir': str(out_dir)}

    # --- field: the iGPS alignment (Experiment I)
    frep = _load(field_report)
    if frep is not None:
        a = frep['alignment_error_mm']
        for stat in ('mean', 'max'):
            rows.append(cm.Row(ig.PAPER, f'Table 1 alignment error 3D, {stat}', ig.TABLE1[stat],
                               None, a[stat], note=f'this field ({a["n"]} single epochs)'))
        tr = frep.get('truth') or {}
        n_ep, n_sh = sum(frep['epochs'].values()), sum(frep['tracker_shots'].values())
        text = [f'`lsmetro field align-igps`: {len(frep["monuments"])} monuments, '
                f'{n_ep} iGPS epochs, {n_sh} tracker shots; residual RMS '
                f'{frep["residual_rms_mm"]:.4f} mm, variance '
                f'factor {frep["variance_factor"]:.2f} ({frep["dof"]} dof; covariance scaled by '
                f'{frep["covariance_scale"]:.2f}).',
                '', f'Table 1 measure (single epochs against the tracker): mean '
                f'{a["mean"]:.4f} mm, max {a["max"]:.4f} mm (paper 0.0465 / 0.0688 mm).']
        if tr:
            text += ['', f'T_world_igps against truth: {tr["point_error_mm"]["max"]:.4f} mm '
                     f'largest point error over the monuments, rotation '
                     f'{tr["rotation_error_deg"] * 3600:.2f} arcsec; normalised (Mahalanobis '
                     f'squared, 6 dof) {tr["mahalanobis_sq"]:.1f}.']
            rows.append(cm.Row(ig.PAPER, 'T_world_igps error against truth, max over the '
                               'monuments', None, None, tr['point_error_mm']['max'],
                               note='not a paper number'))
        sections.append(('Field: the iGPS frame in world (Experiment I)', '\n'.join(text)))
        summary['alignment'] = {'mean_mm': a['mean'], 'max_mm': a['max'],
                                'variance_factor': frep['variance_factor'],
                                **({'truth_point_error_mm': tr['point_error_mm']['max'],
                                    'truth_mahalanobis_sq': tr['mahalanobis_sq']} if tr else {})}

    # --- calibration
    crep = _load(calib_report)
    if crep is not None:
        ce_ = crep['calibration_error_mm']
        rows.append(cm.Row(ig.PAPER, 'Table 2 calibration error avg (eq. 13)', ig.TABLE2['M-A'][1],
                           None, ce_['mean'], note=f'this calibration ({crep["method"]}); paper: '
                                                   'M-A'))
        text = [f'`lsmetro calibrate {crep["method"]}` on the igps-cal run: '
                f'{crep.get("n_positions")} positions; eq. 13 error mean {ce_["mean"]:.4f} mm, '
                f'max {ce_["max"]:.4f} mm; predicted sigma translation '
                f'{crep["sigma_translation_mm"]:.4f} mm, rotation '
                f'{crep["sigma_rotation_deg"]:.5f} deg.']
        if 'translation_error_mm' in crep:
            text += ['', f'Against truth: translation {crep["translation_error_mm"]:.4f} mm, '
                     f'rotation {crep["rotation_error_deg"]:.5f} deg (CRLB ratio '
                     f'{crep.get("crlb_ratio", float("nan")):.2f}).']
            rows.append(cm.Row(ig.PAPER, 'calibration translation error against truth', None,
                               None, crep['translation_error_mm'], note='not a paper number'))
        sections.append(('Calibration: T_ics_scanner', '\n'.join(text)))
        summary['calibration'] = {'method': crep['method'], 'error_mean_mm': ce_['mean'],
                                  'translation_error_mm': crep.get('translation_error_mm'),
                                  'rotation_error_deg': crep.get('rotation_error_deg')}

    # --- SSE through the iGPS chain
    sse_res = None
    if sse_bag is not None:
        say('verify: sphere spacing through the iGPS chain (metric tool, 4 placements)')
        sse_res = sse_test(bag=sse_bag, field_file=field_file, calib_file=calib_file,
                           config=config)
        r = sse_res['results']
        rows.append(cm.Row(ig.PAPER, 'sphere spacing MPE through the iGPS chain (D1, D2)', None,
                           None, r['mpe_mm'], note=f'criterion {sse_res["criterion"]}'))
        rows.append(cm.Row(ig.PAPER, 'sphere spacing ME through the iGPS chain (D1, D2)', None,
                           None, r['me_mm']))
        sections.append(('Sphere spacing through the iGPS chain',
                         f'{sse_res["procedure"]}\n\nCriterion: {sse_res["criterion"]}: '
                         f'{"PASS" if sse_res["passed"] else "FAIL"} (MPE {r["mpe_mm"]:.4f} mm, '
                         f'ME {r["me_mm"]:.4f} mm; joint chi-square p = '
                         f'{r["chi2"]["p_value"]:.3g}).\n\n' + insp._sse_table(r)))
        summary['sse'] = {'passed': sse_res['passed'], 'mpe_mm': r['mpe_mm'],
                          'me_mm': r['me_mm'], 'chi2_p': r['chi2']['p_value'],
                          'limit_mm': float(cfg['sse'].get('mpe_limit_mm', 0.2))}
    else:
        rows.append(cm.missing(ig.PAPER, 'sphere spacing MPE through the iGPS chain', None,
                               'no SSE run given'))

    # --- key features of the live inspection
    feats, src, fmap = [], 'none', None
    if inspection_bag is not None:
        say('verify: reading the globalized inspection bag')
        clouds, recorded = insp.clouds_from_bag(inspection_bag)
        feats, src, fmap = insp.key_features(clouds, recorded, calibration=cal, field=fld,
                                             station='igps', truth=truth, say=say)
    feats = insp.match_truth(feats, truth)
    matched = [f for f in feats if 'error' in f]
    ftext = [f'Source: {src}. Coordinates in world, uncertainties 1 sigma.', '',
             insp.feature_table(feats) if feats else 'no features']
    summary['features'] = {'n': len(feats), 'matched': len(matched)}
    if matched:
        test = insp.key_feature_test(matched, fmap)
        err = np.array([np.linalg.norm(f['error']) for f in matched]) * 1e3
        rms = float(np.sqrt(np.mean(err ** 2)))
        ftext += ['', f'Errors against truth: RMS {rms:.4f} mm, max {err.max():.4f} mm over '
                  f'{len(matched)} features.', '', *insp.key_feature_lines(test, len(matched))]
        rows.append(cm.Row(ig.PAPER, 'key-feature centre RMS error against truth', None, None,
                           rms, float(np.sqrt(np.mean([np.trace(f['cov']) for f in matched])))
                           * 1e3, note='CRLB column: RMS predicted 3D sigma'))
        summary['features'].update({'rms_error_mm': rms, 'max_error_mm': float(err.max()),
                                    **insp.features_summary(test)})
    sections.append(('Key features of the live inspection (iGPS as pose reference)',
                     '\n'.join(ftext)))
    if live:
        sections.append(('Live inspection', (
            f'{live.get("clouds_in", 0)} scanner clouds; the globalizer (pose stream '
            f'/igps/sensor_pose, field station igps) published {live.get("globalized", 0)}, '
            f'dropped {live.get("dropped", 0)}; the feature node processed '
            f'{live.get("feature_clouds", 0)} global clouds.')))
    sections.append(('What this cell leaves out', LEFT_OUT))
    sections.append(('Inputs', '\n'.join([
        f'- field: {field_file} (method {fld.method})',
        f'- calibration: {calib_file} (method {cal.method})',
        f'- inspection: {inspection_bag}', f'- SSE run: {sse_bag}']) + '\n'))

    figures = insp.report_figures(
        fld, feats, sse_res, matched, cfg, layout_title='iGPS frame, monuments and key features',
        layout_caption='The iGPS frame origin, monuments and key features with 2-sigma '
                       'ellipses (magnified as printed)',
        sse_title='Sphere spacing errors through the iGPS chain (2-sigma bars)')

    say(f'verify: writing the report to {out_dir}')
    write_report(out_dir, title='lsmetro iGPS cell: verification report', rows=rows,
                 sections=sections, figures=figures, method='lsmetro demo --scenario igps',
                 command=cm.DEMO_COMMAND, force=force,
                 inputs={'field': field_file, 'calibration': calib_file},
                 extra={'summary': cm._plain(summary),
                        'features': cm._plain([dict(f) for f in feats])})
    summary['rows'] = [r.as_json() for r in rows]
    return summary
