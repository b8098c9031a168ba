"""Verification of a whole simulated inspection, and its report (for ``lsmetro demo``).

:func:`verify_and_report` takes what the main job produced - the field file, the
calibration file, the globalized inspection (a bag with ``/global/points`` +
``/global/scanner_pose`` and, if recorded, the feature node's ``/features/*``; or clouds in
memory) and the truth - and computes:

* SSE (VDI/VDE 2634-3 as RLSHS Table 7) with the given field and calibration, on an SSE run
  (a bag, or ``rlshs-sse`` simulated in memory with ``sse_seed``);
* the station transfer errors of the field (RLSHS Table 6) from the field builder's report
  (``lsmetro field build --report``) or by rebuilding from a survey bag;
* the key-feature coordinates (sphere and hole centres, RLSHS §5.5 / Table 8) with their
  uncertainties and their errors against truth, tested jointly (:func:`key_feature_test`:
  ``e^T C^-1 e`` against chi2(3K) with the 3K x 3K covariance that keeps the calibration,
  station and cloud-pose errors the features share);

then writes ``report.md``, ``report.html``, ``results.json`` and the figures into the output
directory, replacing an older report atomically.  Returns a summary dict of the headline
numbers.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from lsmetro_ros.io import topics as tp
from lsmetro_ros.verify import common as cm

_COV = ('cov_xx', 'cov_xy', 'cov_xz', 'cov_yy', 'cov_yz', 'cov_zz')


def _cov_from_fields(p, k) -> np.ndarray:
    C = np.empty((3, 3))
    C[0, 0], C[0, 1], C[0, 2] = p['cov_xx'][k], p['cov_xy'][k], p['cov_xz'][k]
    C[1, 1], C[1, 2], C[2, 2] = p['cov_yy'][k], p['cov_yz'][k], p['cov_zz'][k]
    C[1, 0], C[2, 0], C[2, 1] = C[0, 1], C[0, 2], C[1, 2]
    return C


def clouds_from_bag(bag_dir) -> tuple[list[dict], dict[str, list]]:
    """Global clouds (paired with their scanner pose by stamp) and the last feature lists
    recorded in a globalized bag: ``([{'stamp_ns', 'points_world', 'T_world_scanner',
    'cov_world_scanner'}], {'spheres': [...], 'holes': [...]})``."""
    from lsmetro_ros.io.bag import read_payloads

    clouds, poses, feats = {}, {}, {}
    for t, topic, p in read_payloads(bag_dir, [tp.GLOBAL_POINTS, tp.GLOBAL_SCANNER_POSE,
                                               tp.FEATURES_SPHERES, tp.FEATURES_HOLES]):
        if topic == tp.GLOBAL_POINTS:
            pts = p['points']
            clouds[t] = np.stack([pts['x'], pts['y'], pts['z']], axis=1).astype(np.float64)
        elif topic == tp.GLOBAL_SCANNER_POSE:
            poses[t] = (np.asarray(p['T']), np.asarray(p['covariance']))
        else:
            feats[topic.rsplit('/', 1)[1]] = p['points']
    out = [{'stamp_ns': t, 'points_world': c, 'T_world_scanner': poses[t][0],
            'cov_world_scanner': poses[t][1]} for t, c in sorted(clouds.items()) if t in poses]
    fl = {}
    for kind, pts in feats.items():
        fl[kind] = [{'feature_id': int(pts['feature_id'][k]) if 'feature_id' in pts.dtype.names
                     else k, 'kind': kind[:-1],
                     'centre': np.array([pts['x'][k], pts['y'][k], pts['z'][k]], float),
                     'cov': _cov_from_fields(pts, k),
                     'radius': float(pts['radius'][k]) if 'radius' in pts.dtype.names else None,
                     'n_obs': int(pts['n_obs'][k]) if 'n_obs' in pts.dtype.names else None}
                    for k in range(len(pts))]
    return out, fl


def cloud_stations(pose_bag, stamps, *, topics=(tp.TRACKER_ICS_POSE, tp.IGPS_SENSOR_POSE)
                   ) -> dict[int, str]:
    """The station (pose frame, ``tracker_<k>`` or ``igps``) of each cloud stamp: the frame of
    the last pose at or before the stamp in the raw bag the globalizer read (a stamp before
    every pose gets the first pose's frame)."""
    from lsmetro_ros.io.bag import read_payloads

    poses = sorted((t, p['frame_id']) for t, _, p in read_payloads(pose_bag, list(topics)))
    if not poses:
        return {}
    ts = np.array([t for t, _ in poses])
    out = {}
    for s in stamps:
        k = int(np.searchsorted(ts, int(s), side='right')) - 1
        out[int(s)] = poses[max(k, 0)][1]
    return out


def feature_map_from_clouds(clouds, *, calibration=None, field=None, station: str | None = None,
                            sphere_radius: float = 0.0127,
                            scanner_sigma: float | None = 1.25e-5, gate_m: float = 0.002,
                            progress=None):
    """A :class:`~lsmetro_ros.core.feature_map.FeatureMap` of global clouds with the feature
    node's core and weights (shared part: the calibration and ``station``, else the field's
    first station, as the node).  Each observation keeps its cloud (``stamp_ns`` when given)
    and the shared blocks of its cloud's own station (``c['station']``, else ``station``)
    for :func:`lsmetro_ros.core.feature_map.joint_covariance`."""
    from lsmetro_ros.core.feature_map import (
        FeatureMap,
        common_pose_covariance,
        fit_cloud_features,
        shared_pose_blocks,
    )

    fmap = FeatureMap(gate_m=gate_m)
    name = None
    if field is not None:
        name = station or next(iter(field.stations))
    T_cal = None if calibration is None else calibration.T_ics_scanner
    cov_cal = None if calibration is None else calibration.covariance
    for n, c in enumerate(clouds):
        fits = fit_cloud_features(c['points_world'], sphere_radius=sphere_radius,
                                  scanner_sigma=scanner_sigma)
        st = None if field is None else field.stations[name]
        common6 = common_pose_covariance(
            c['T_world_scanner'], T_ics_scanner=T_cal, cov_ics_scanner=cov_cal,
            T_world_station=None if st is None else st.T_world_station,
            cov_world_station=None if st is None else st.covariance)
        own = c.get('station') or name
        ost = None if field is None or own is None else field.stations[own]
        shared = shared_pose_blocks(
            c['T_world_scanner'], T_ics_scanner=T_cal, cov_ics_scanner=cov_cal, station=own,
            T_world_station=None if ost is None else ost.T_world_station,
            cov_world_station=None if ost is None else ost.covariance)
        fmap.add_cloud(fits, c['T_world_scanner'], c['cov_world_scanner'], cov_common6=common6,
                       shared=shared, cloud_key=c.get('stamp_ns', ('cloud', n)))
        if progress is not None and (n + 1) % 10 == 0:
            progress(f'features: {n + 1}/{len(clouds)} clouds, {len(fmap)} features')
    return fmap


def feature_records(fmap) -> list[dict]:
    """The feature dicts of this module (``feature_id kind centre cov radius n_obs``)."""
    return [{'feature_id': f.feature_id, 'kind': f.kind, 'centre': f.centre, 'cov': f.cov,
             'radius': f.radius, 'n_obs': f.n_obs} for f in fmap.features()]


def key_features(clouds: list[dict], recorded: dict, *, calibration, field,
                 station: str | None = None, pose_bag=None, truth=None, say=print):
    """``(features, source, fmap)`` of a globalized inspection: the feature node's recorded
    lists when there are any, else the features fitted here; ``fmap`` the
    :func:`feature_map_from_clouds` of the clouds (each with its station, :func:`with_stations`)
    that :func:`key_feature_test` needs, None without clouds."""
    clouds = with_stations(clouds, pose_bag, truth)
    fmap = None
    if clouds:
        say(f'verify: fitting key features in {len(clouds)} global clouds'
            + (' (the joint covariance of the recorded ones)' if recorded else ''))
        fmap = feature_map_from_clouds(clouds, calibration=calibration, field=field,
                                       station=station, progress=say)
    if recorded:
        return ([f for lst in recorded.values() for f in lst],
                'the feature node\'s /features/spheres and /features/holes (last message)', fmap)
    if clouds:
        return feature_records(fmap), 'fitted here in the global clouds (core/feature_map.py)', \
            fmap
    return [], 'none', None


def key_feature_test(matched: list[dict], fmap, *, tol_m: float = 1e-7,
                     alpha: float = 0.01) -> dict[str, Any]:
    """The joint test of the key-feature errors against truth, and the old independent sum.

    matched : features with ``error`` (``match_truth``); fmap : the FeatureMap of the same
    clouds (:func:`feature_map_from_clouds`): each matched feature is paired with the map's
    feature of its kind within ``tol_m`` (the same fit), whose linearisation gives the joint
    (3K, 3K) covariance (:func:`lsmetro_ros.core.feature_map.joint_covariance`).
    Returns ``{'joint', 'independent'}`` (:func:`lsmetro_ros.core.verify.chi2_test` dicts;
    ``joint`` None when no feature pairs), ``n_joint``, ``unpaired`` (feature ids) and
    ``diag_rel`` (largest relative difference of a joint diagonal block from the feature's
    own covariance, Frobenius norm).
    """
    from lsmetro_ros.core.feature_map import joint_covariance
    from lsmetro_ros.core.verify import chi2_test, mahalanobis_test

    z = np.concatenate([np.linalg.solve(np.linalg.cholesky(f['cov']), f['error'])
                        for f in matched])
    out: dict[str, Any] = {'independent': chi2_test(z, alpha=alpha), 'joint': None,
                           'n_joint': 0, 'unpaired': [], 'diag_rel': None}
    pool = fmap.features() if fmap is not None else []
    pairs = []
    for f in matched:
        cand = [g for g in pool if g.kind == f['kind']
                and float(np.linalg.norm(g.centre - f['centre'])) <= tol_m]
        if cand:
            pairs.append((f, cand[0]))
        else:
            out['unpaired'].append(f['feature_id'])
    if not pairs:
        return out
    C = joint_covariance([g for _, g in pairs], fmap.shared_cov)
    e = np.concatenate([f['error'] for f, _ in pairs])
    try:
        out['joint'] = mahalanobis_test(e, C, alpha=alpha)
    except np.linalg.LinAlgError:   # e.g. a cloud given the wrong station: no test, said so
        out['not_positive_definite'] = True
        return out
    out['n_joint'] = len(pairs)
    out['diag_rel'] = float(max(
        np.linalg.norm(C[3 * i:3 * i + 3, 3 * i:3 * i + 3] - f['cov']) / np.linalg.norm(f['cov'])
        for i, (f, _) in enumerate(pairs)))
    return out


def key_feature_lines(test: dict[str, Any], n_matched: int) -> list[str]:
    """The report's sentences on :func:`key_feature_test`."""
    ind, j = test['independent'], test['joint']
    out = []
    if j is not None:
        out.append(f'Joint test of the errors against truth: e^T C^-1 e = {j["statistic"]:.1f} '
                   f'on {j["dof"]} dof, p = {j["p_value"]:.3g} '
                   f'({"consistent" if j["passed"] else "NOT consistent"} at alpha 0.01); C is '
                   f'the {j["dof"]} x {j["dof"]} covariance of the errors of the '
                   f'{test["n_joint"]} features, with the cross-covariances of the '
                   'calibration, station and cloud-pose errors they share (first order, '
                   'through the fusion weights; its diagonal blocks are the per-feature '
                   'covariances within '
                   f'{100 * test["diag_rel"]:.2g} %).')
        if test['unpaired']:
            out.append(f'Left out of the joint test (no fit of the same clouds found): '
                       f'features {", ".join(str(i) for i in test["unpaired"])}.')
    elif test.get('not_positive_definite'):
        out.append('Joint test: not available (the joint covariance is not positive '
                   'definite: a cloud\'s pose covariance is smaller than its shared parts).')
    else:
        out.append('Joint test: not available (no linearisation of these features).')
    out.append('')
    out.append(f'For comparison, the independent sum of the {n_matched} per-feature whitened '
               f'errors (not a valid test: it ignores those shared errors): chi2 '
               f'{ind["statistic"]:.1f} on {ind["dof"]} dof, p = {ind["p_value"]:.3g}.')
    return out


def features_summary(test: dict[str, Any]) -> dict[str, Any]:
    """The ``summary['features']`` entries of :func:`key_feature_test`: ``chi2_p`` is the
    joint test's (the independent sum's when there is none), labelled ``chi2_test``."""
    ind, j = test['independent'], test['joint']
    head = j if j is not None else ind
    out = {'chi2_p': head['p_value'], 'chi2_test': 'joint' if j is not None else 'independent',
           'chi2_independent': ind['statistic'], 'chi2_independent_dof': ind['dof'],
           'chi2_independent_p': ind['p_value'], 'chi2_consistent': head['passed']}
    if j is not None:
        out.update({'chi2_joint': j['statistic'], 'chi2_joint_dof': j['dof'],
                    'chi2_joint_p': j['p_value'], 'n_joint': test['n_joint']})
    return out


def with_stations(clouds: list[dict], pose_bag=None, truth=None) -> list[dict]:
    """``clouds`` with each one's ``station`` from the raw bag's pose stream
    (:func:`cloud_stations`; ``pose_bag``, else the bag directory holding ``truth``), where
    a cloud has a ``stamp_ns`` and no ``station`` yet; unchanged without such a bag."""
    if pose_bag is None and isinstance(truth, (str, Path)) and \
            (Path(truth).parent / 'metadata.yaml').is_file():
        pose_bag = Path(truth).parent
    todo = [c for c in clouds if 'station' not in c and 'stamp_ns' in c]
    if pose_bag is None or not todo:
        return clouds
    st = cloud_stations(pose_bag, [c['stamp_ns'] for c in todo])
    return [c if 'station' in c or c.get('stamp_ns') not in st else
            {**c, 'station': st[c['stamp_ns']]} for c in clouds]


def _truth_targets(truth) -> list[dict]:
    if truth is None:
        return []
    if isinstance(truth, (str, Path)):
        from lsmetro_ros.io.fileio import load_yaml
        truth = load_yaml(truth)
    return [t for t in truth.get('targets', [])
            if t.get('type') in ('hole', 'ceramic_sphere', 'tooling_ball', 'nest')]


def match_truth(features: list[dict], truth, *, gate_m: float = 0.005) -> list[dict]:
    """Each feature with the nearest true target of its kind within ``gate_m``: adds
    ``truth_id``, ``error`` (3,) m and ``z2`` (Mahalanobis squared, 3 dof)."""
    tt = _truth_targets(truth)
    out = []
    for f in features:
        best, bd = None, gate_m
        for t in tt:
            if (f['kind'] == 'hole') != (t['type'] == 'hole'):
                continue
            d = float(np.linalg.norm(np.asarray(t['xyz']) - f['centre']))
            if d <= bd:
                best, bd = t, d
        g = dict(f)
        if best is not None:
            e = f['centre'] - np.asarray(best['xyz'], dtype=np.float64)
            g.update({'truth_id': best['id'], 'error': e,
                      'z2': float(e @ np.linalg.solve(f['cov'], e))})
        out.append(g)
    return out


def feature_table(features: list[dict]) -> str:
    """A Markdown table of the key features (mm, um) against truth."""
    out = ['| id | kind | x (mm) | y (mm) | z (mm) | sigma x/y/z (um) | n obs | true id | '
           'error (um) | error / sigma |', '|---|---|---|---|---|---|---|---|---|---|']
    for f in sorted(features, key=lambda f: (f['kind'], f.get('truth_id') or 0)):
        c = f['centre'] * 1e3
        s = np.sqrt(np.diag(f['cov'])) * 1e6
        e = f.get('error')
        en = '-' if e is None else f'{np.linalg.norm(e) * 1e6:.1f}'
        zn = '-' if e is None else f'{np.sqrt(f["z2"] / 3):.2f}'
        out.append(f'| {f["feature_id"]} | {f["kind"]} | {c[0]:.3f} | {c[1]:.3f} | {c[2]:.3f} | '
                   f'{s[0]:.1f}/{s[1]:.1f}/{s[2]:.1f} | {f.get("n_obs") or "-"} | '
                   f'{f.get("truth_id", "-")} | '
                   f'{en} | {zn} |')
    return '\n'.join(out)


def verify_and_report(out_dir, *, field_file, calib_file, inspection_bag=None,
                      global_clouds: list[dict] | None = None, truth=None,
                      field_report=None, survey_bag=None, sse_bag=None, sse_seed: int = 1,
                      run_sse: bool = True, config: str = 'rlshs',
                      sse_grid_spacing_m: float | None = None, pose_bag=None,
                      progress=None, force: bool = False) -> dict[str, Any]:
    """Verify a simulated inspection and write the report (see the module docstring).

    field_file / calib_file : the files the job made (io/extrinsics.py formats).
    inspection_bag : a globalized bag; or global_clouds : ``[{'points_world' (N, 3) m,
        'T_world_scanner' 4x4, 'cov_world_scanner' 6x6}]``.
    truth : ``truth.yaml`` path or dict of the inspection run (for the feature errors).
    pose_bag : the raw inspection bag (its pose stream names each cloud's station for the
        joint key-feature test); default: the bag directory of ``truth`` when it is one.
    field_report : the field builder's report (dict or JSON path) for the transfer errors;
        else ``survey_bag`` is rebuilt with the field file's method.
    sse_bag / sse_seed : the SSE run (bag, else ``rlshs-sse`` with ``sse_seed`` in memory,
        scanner grid ``sse_grid_spacing_m`` or the config's); ``run_sse=False`` skips it.
    Returns ``{'out_dir', 'sse', 'transfer', 'features', 'rows'}`` (mm where named).
    """
    from lsmetro_ros.core.verify import transfer_check
    from lsmetro_ros.io.extrinsics import read_calibration, read_field
    from lsmetro_ros.report.writer import write_report
    from lsmetro_ros.reproduce import rlshs
    from lsmetro_ros.verify import acceptance as ac

    say = progress or (lambda m: None)
    fld, cal = read_field(field_file), read_calibration(calib_file)
    cfg = cm.load_config(config)
    rows: list[cm.Row] = []
    sections: list[tuple[str, str]] = []
    summary: dict[str, Any] = {'out_dir': str(out_dir)}

    # --- SSE
    sse_res = None
    if run_sse:
        say('verify: SSE (metric tool, 5 placements) with the job\'s field and calibration')
        grid = sse_grid_spacing_m if sse_grid_spacing_m is not None else \
            cfg.get('sse', {}).get('grid_spacing_m')
        sse_res = ac.sse_test(bag=sse_bag, scenario=None if sse_bag else 'rlshs-sse',
                              seed=sse_seed, field_file=field_file, calib_file=calib_file,
                              config=config, pose_mode='dwell', grid_spacing_m=grid)
        r = sse_res['results']
        for (dist, stat), pv in rlshs.TABLE7.items():
            v = (r['mpe_mm'] if stat == 'mpe' else r['me_mm']) if dist == 'all' else \
                r['per_distance_mm'][dist][stat]
            name = 'over 14 m (D1 and D2)' if dist == 'all' else dist
            rows.append(cm.Row('RLSHS', f'Table 7 SSE {stat.upper()}, {name}', pv, None, v,
                               note=f'this run (seed {sse_seed}); field {fld.method}, '
                                    f'calibration {cal.method}'))
        sections.append(('Sphere spacing error (VDI/VDE 2634-3)',
                         f'{sse_res["procedure"]}\n\nCriterion: {sse_res["criterion"]}: '
                         f'{"PASS" if sse_res["passed"] else "FAIL"}.\n\n' + _sse_table(r)))
        summary['sse'] = {'passed': sse_res['passed'], 'mpe_mm': r['mpe_mm'],
                          'me_mm': r['me_mm'], 'chi2_p': r['chi2']['p_value']}
    else:
        rows.append(cm.missing('RLSHS', 'Table 7 SSE MPE, over 14 m (D1 and D2)', 0.117,
                               'SSE run skipped'))

    # --- transfer
    rep = None
    if field_report is not None:
        rep = json.loads(Path(field_report).read_text()) if isinstance(
            field_report, (str, Path)) else field_report
    elif survey_bag is not None:
        say('verify: rebuilding the field from the survey bag for the transfer errors')
        t = ac.transfer_test(bag=survey_bag, method=fld.method if fld.method in (
            'lsmetro', 'rlshs', 'single-constraint', 'best-fit') else 'lsmetro', config=config)
        rep = {'methods': {t['results']['method']: {'transfer_error_mm': {
            'max': t['results']['mpe_mm'], 'mean': t['results']['me_mm'],
            'per_station': t['results']['per_station']}}}}
    tcfg = cfg.get('transfer', {})
    if rep is not None and rep.get('methods'):
        lim = float(tcfg.get('mpe_limit_mm', 0.2))
        main = rep.get('method') or fld.method
        main = main if main in rep['methods'] else next(iter(rep['methods']))
        chk = transfer_check(rep['methods'][main]['transfer_error_mm'], mpe_limit_m=lim * 1e-3)
        for meth, (pv_mpe, pv_me) in rlshs.TABLE6.items():
            m = rep['methods'].get(meth, {}).get('transfer_error_mm')
            for stat, pv in (('max', pv_mpe), ('mean', pv_me)):
                rows.append(cm.Row('RLSHS', f'Table 6 transfer error '
                                   f'{"MPE" if stat == "max" else "ME"}, '
                                   f'{rlshs.METHOD_LABEL[meth]}', pv,
                                   None if m is None else m[stat],
                                   chk['mpe_mm'] if stat == 'max' else chk['me_mm'],
                                   note=f'this field; lsmetro column: method {main}'))
        sections.append(('Station transfer errors (RLSHS Table 6)',
                         f'{ac.TRANSFER_PROCEDURE}\n\nCriterion: every GCP <= {lim:.3f} mm: '
                         f'{"PASS" if chk["passed"] else "FAIL"} (MPE {chk["mpe_mm"]:.4f} mm, '
                         f'ME {chk["me_mm"]:.4f} mm, method {main}).'))
        summary['transfer'] = {'passed': chk['passed'], 'mpe_mm': chk['mpe_mm'],
                               'me_mm': chk['me_mm'], 'method': main}
    else:
        rows.append(cm.missing('RLSHS', 'Table 6 transfer error ME', 0.033,
                               'no field report and no survey bag given'))

    # --- key features
    clouds, recorded = (global_clouds or []), {}
    if inspection_bag is not None:
        say('verify: reading the globalized inspection bag')
        clouds, recorded = clouds_from_bag(inspection_bag)
    feats, src, fmap = key_features(clouds, recorded, calibration=cal, field=fld,
                                    pose_bag=pose_bag, truth=truth, say=say)
    feats = match_truth(feats, truth)
    matched = [f for f in feats if 'error' in f]
    ftext = [f'Source: {src}. Coordinates in world (the GCS), uncertainties 1 sigma.', '',
             feature_table(feats) if feats else 'no features']
    summary['features'] = {'n': len(feats), 'matched': len(matched)}
    if matched:
        test = key_feature_test(matched, fmap)
        err = np.array([np.linalg.norm(f['error']) for f in matched]) * 1e3
        ftext += ['', f'Errors against truth: RMS {np.sqrt(np.mean(err ** 2)):.4f} mm, max '
                  f'{err.max():.4f} mm over {len(matched)} features.', '',
                  *key_feature_lines(test, len(matched))]
        rows.append(cm.Row('RLSHS', 'Table 8 key-feature centre RMS error against truth', None,
                           None, float(np.sqrt(np.mean(err ** 2))),
                           float(np.sqrt(np.mean([np.trace(f['cov']) for f in matched]))) * 1e3,
                           note='CRLB column: RMS predicted 3D sigma'))
        summary['features'].update({'rms_error_mm': float(np.sqrt(np.mean(err ** 2))),
                                    'max_error_mm': float(err.max()),
                                    **features_summary(test)})
    sections.append(('Key local features (RLSHS §5.5, Table 8)', '\n'.join(ftext)))
    sections.append(('Inputs', '\n'.join([
        f'- field: {field_file} (method {fld.method})',
        f'- calibration: {calib_file} (method {cal.method})',
        f'- inspection: {inspection_bag or f"{len(clouds)} clouds in memory"}',
        f'- SSE run: {sse_bag or f"rlshs-sse simulated in memory, seed {sse_seed}"}']) +
        '\n'))

    figures = report_figures(fld, feats, sse_res, matched, cfg,
                             layout_title='Field and key features',
                             layout_caption='Stations, GCPs and key features with 2-sigma '
                                            'ellipses (magnified as printed)',
                             sse_title='Sphere spacing errors (2-sigma bars), limit dashed')

    say(f'verify: writing the report to {out_dir}')
    write_report(out_dir, title='lsmetro inspection: verification report', rows=rows,
                 sections=sections, figures=figures, method='lsmetro demo verify',
                 command=cm.DEMO_COMMAND, force=force,
                 inputs={'field': field_file, 'calibration': calib_file},
                 extra={'summary': cm._plain(summary),
                        'features': cm._plain([{k: v for k, v in f.items()} for f in feats])})
    summary['rows'] = [r.as_json() for r in rows]
    return summary


def report_figures(fld, feats, sse_res, matched, cfg, *, layout_title: str,
                   layout_caption: str, sse_title: str):
    """``figures(d)`` for report.writer.write_report: the layout of the field (stations or
    the iGPS frame, GCPs or monuments) with the key features, the SSE error bars and the
    key-feature error map, each when its data are there."""
    from lsmetro_ros.report import figures as fg

    def figures(d):
        figs = []
        gcps = {i: (np.asarray(x), np.asarray(c)) for i, (x, c) in fld.gcps.items()}
        sph = {f['feature_id']: (f['centre'], f['cov']) for f in feats}
        fg.layout(d / 'layout.png', stations=cm.station_poses(fld), gcps=gcps, spheres=sph,
                  title=layout_title)
        figs.append(('layout.png', layout_caption))
        if sse_res is not None:
            rr = sse_res['results']['rows']
            fg.error_bars(d / 'sse_errors.png', {'lsmetro': [
                (f'{x["placement"]} {x["distance"]}', x['error_mm'] * 1e-3,
                 None if x['sigma_mm'] is None else x['sigma_mm'] * 1e-3) for x in rr]},
                limit_m=float(cfg['sse'].get('mpe_limit_mm', 0.2)) * 1e-3, title=sse_title)
            figs.append(('sse_errors.png', 'Sphere spacing error per distance'))
        if matched:
            fg.error_map(d / 'error_map.png', np.array([f['centre'] for f in matched]),
                         np.array([np.linalg.norm(f['error']) for f in matched]),
                         sigmas_m=np.array([np.sqrt(np.trace(f['cov'])) for f in matched]),
                         title='Key-feature error against truth')
            figs.append(('error_map.png', 'Key-feature errors over the component'))
        return figs

    return figures


def _sse_table(r) -> str:
    out = ['| placement | distance | calibrated (mm) | measured (mm) | error (mm) | '
           'predicted sigma (mm) |', '|---|---|---|---|---|---|']
    for x in r['rows']:
        sg = '-' if x['sigma_mm'] is None else f'{x["sigma_mm"]:.4f}'
        out.append(f'| {x["placement"]} | {x["distance"]} | {x["calibrated_mm"]:.4f} | '
                   f'{x["measured_mm"]:.4f} | {x["error_mm"]:+.4f} | '
                   f'{sg} |')
    return '\n'.join(out)
