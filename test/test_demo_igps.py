"""The iGPS cell of the main job (``lsmetro demo --scenario igps``): field by monument
alignment, calibration, live inspection on the iGPS pose stream, SSE through the iGPS chain.

The reduced form (``--quick``: each step's plan cut short) runs in ``make test``; the whole
cell twice (second run over the old output, another seed) is ``slow``.
"""
import json
import subprocess
import sys

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.integration, pytest.mark.timeout(1800)]


def _demo(out, *extra, timeout=900):
    cmd = [sys.executable, '-m', 'lsmetro_ros', 'demo', '--scenario', 'igps', '--out',
           str(out), *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def _check_outputs(out, r):
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]
    assert 'sphere spacing through the iGPS chain: MPE' in r.stdout
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['cell'] == 'igps' and summary['passed'] is True
    insp = summary['inspection']
    assert insp['globalized'] + insp['dropped'] == insp['clouds_in'] > 0
    assert insp['globalized'] > 0 and insp['recorded'].get('/global/points', 0) > 0
    for f in ('field.yaml', 'field_report.json', 'calibration.yaml', 'report/report.md',
              'report/report.html', 'report/results.json',
              'bags/inspection_global/metadata.yaml', 'bags/sse/metadata.yaml'):
        assert (out / f).is_file(), f
    from lsmetro_ros.io.extrinsics import read_field
    fld = read_field(out / 'field.yaml')
    assert set(fld.stations) == {'igps'}
    # the alignment really moved the iGPS frame onto the tracker's (truth within 1 mm)
    truth = json.loads((out / 'field_report.json').read_text())['truth']
    assert truth['point_error_mm']['max'] < 1.0
    rows = json.loads((out / 'report' / 'results.json').read_text())['rows']
    metrics = {row['metric']: row for row in rows}
    mpe = metrics['sphere spacing MPE through the iGPS chain (D1, D2)']['lsmetro']
    assert mpe == pytest.approx(summary['sse']['mpe_mm']) and 0 < mpe < 0.2
    assert summary['features']['matched'] > 0
    assert 'What this cell leaves out' in (out / 'report' / 'report.md').read_text()
    return summary


def _key_features_fail_with(out, T_ics_scanner_wrong, calib_file):
    """The recorded global clouds re-globalized with a wrong calibration (``T_world_scanner
    @ T_ics_scanner^-1 @ T_ics_scanner_wrong``), their key features tested jointly with that
    calibration file: NOT consistent."""
    from lsmetro_ros.core.se3 import invert, transform_points
    from lsmetro_ros.io.extrinsics import read_calibration, read_field
    from lsmetro_ros.verify import inspection as insp

    T_cal = read_calibration(out / 'calibration.yaml').T_ics_scanner
    clouds, _ = insp.clouds_from_bag(out / 'bags' / 'inspection_global')
    truth = out / 'bags' / 'inspection' / 'truth.yaml'
    wrong = []
    for c in insp.with_stations(clouds, None, truth):
        T = c['T_world_scanner'] @ invert(T_cal) @ T_ics_scanner_wrong
        wrong.append({**c, 'T_world_scanner': T, 'points_world': transform_points(
            T @ invert(c['T_world_scanner']), c['points_world'])})
    fmap = insp.feature_map_from_clouds(wrong, calibration=read_calibration(calib_file),
                                        field=read_field(out / 'field.yaml'), station='igps')
    matched = [f for f in insp.match_truth(insp.feature_records(fmap), truth) if 'error' in f]
    assert matched
    test = insp.key_feature_test(matched, fmap)
    assert test['n_joint'] == len(matched)
    assert not test['joint']['passed'] and test['joint']['p_value'] < 0.01


def test_igps_cell_quick_computed_and_fails_with_a_wrong_calibration(tmp_path):
    out = tmp_path / 'demo_igps'
    r = _demo(out, '--quick')
    summary = _check_outputs(out, r)
    assert summary['quick'] is True and summary['rates']['calibration'] <= 10.0

    # a deliberately wrong calibration (0.5 mm and 0.1 deg off) fails the SSE
    from lsmetro_ros.core.se3 import boxplus
    from lsmetro_ros.io.extrinsics import read_calibration, write_calibration
    from lsmetro_ros.verify.igps_cell import sse_test

    cal = read_calibration(out / 'calibration.yaml')
    cal.T_ics_scanner = boxplus(cal.T_ics_scanner,
                                np.array([5e-4, -3e-4, 2e-4, *np.deg2rad([0.1, -0.08, 0.05])]))
    write_calibration(tmp_path / 'wrong.yaml', cal)
    bad = sse_test(bag=out / 'bags' / 'sse', field_file=out / 'field.yaml',
                   calib_file=tmp_path / 'wrong.yaml')
    assert not bad['passed'] and bad['results']['mpe_mm'] > 0.2
    # ... and the joint key-feature test of the inspection's clouds globalized with it
    assert summary['features']['chi2_test'] == 'joint'
    _key_features_fail_with(out, cal.T_ics_scanner, tmp_path / 'wrong.yaml')

    # the field numbers are computed: another seed's survey gives other numbers
    env_rc = subprocess.run([sys.executable, '-m', 'lsmetro_ros', 'simulate', 'igps-field',
                             '--out', str(tmp_path / 'field1'), '--seed', '1', '--rate', '10',
                             '--quiet'], capture_output=True, text=True, timeout=300)
    assert env_rc.returncode == 0, env_rc.stderr[-2000:]
    from lsmetro_ros.pipeline.field import align_igps_bag
    rep1 = align_igps_bag(tmp_path / 'field1', tmp_path / 'field1.yaml')
    rep0 = json.loads((out / 'field_report.json').read_text())
    assert rep1['alignment_error_mm']['mean'] != rep0['alignment_error_mm']['mean']
    assert rep1['residual_rms_mm'] != rep0['residual_rms_mm']


@pytest.mark.slow
def test_igps_cell_full_and_rerun_over_old_output(tmp_path):
    out = tmp_path / 'demo_igps'
    s0 = _check_outputs(out, _demo(out))
    (out / 'report' / 'stale.txt').write_text('old')
    s1 = _check_outputs(out, _demo(out, '--seed', '1'))
    assert s1['seed'] == 1 and not (out / 'report' / 'stale.txt').exists()
    assert s1['sse']['mpe_mm'] != s0['sse']['mpe_mm']
    assert s0['total_s'] < 600 and s1['total_s'] < 600
