"""verify_and_report (the demo's verification): features against truth, transfer, report."""
import json

import numpy as np

from lsmetro_ros.core.globalize import Extrinsics, scanner_pose_world
from lsmetro_ros.core.se3 import transform_points
from lsmetro_ros.io.extrinsics import write_calibration, write_field
from lsmetro_ros.sim.cell import Cell
from lsmetro_ros.verify import centres as ce
from lsmetro_ros.verify import common as cm
from lsmetro_ros.verify.inspection import verify_and_report


def _global_clouds(cell, ev, cal, fld):
    """The inspection's clouds globalized with ``cal`` and ``fld``, each with its station."""
    poses = ce.scan_poses(ev, pose_mode='nearest')
    ext = Extrinsics.from_files(cal, fld)
    clouds = []
    for e in ev:
        if e.topic == '/scanner/points' and e.payload['scan_id'] in poses:
            _, st, T, C = poses[e.payload['scan_id']]
            Tws, Cws = scanner_pose_world(ext, st, T, C)
            c = e.payload['cloud']
            xyz = np.stack([c['x'], c['y'], c['z']], axis=1).astype(float)
            clouds.append({'points_world': transform_points(Tws, xyz), 'T_world_scanner': Tws,
                           'cov_world_scanner': Cws, 'station': st})
    return clouds


def _inspection(scope={}):  # noqa: B006 - a cache for the two tests of this module
    if not scope:
        fcell = Cell('rlshs-field', seed=1)
        build = cm.build_field_from_cell(fcell, methods=('lsmetro', 'best-fit'))
        cell = Cell(cm.reduced_scenario('rlshs-inspection', stations=2), seed=1,
                    grid_spacing_m=4e-4)
        scope.update(build=build, fld=cm.field_of(build, 'lsmetro'), cell=cell,
                     ev=cell.events())
    return scope['build'], scope['fld'], scope['cell'], scope['ev']


def test_inspection_report_from_global_clouds(tmp_path):
    build, fld, cell, ev = _inspection()
    cal = cell.true_calibration()
    write_field(tmp_path / 'field.yaml', fld)
    write_calibration(tmp_path / 'calib.yaml', cal)
    clouds = _global_clouds(cell, ev, cal, fld)
    out = tmp_path / 'demo_out'
    s = verify_and_report(out, field_file=tmp_path / 'field.yaml',
                          calib_file=tmp_path / 'calib.yaml', global_clouds=clouds,
                          truth=cell.truth(), field_report=cm._plain(build.report),
                          run_sse=False)
    assert s['features']['matched'] >= 2 and s['features']['rms_error_mm'] < 0.5
    # the headline is the joint test of all matched features; the independent sum is kept
    f = s['features']
    assert f['chi2_test'] == 'joint' and f['n_joint'] == f['matched']
    assert f['chi2_joint_dof'] == f['chi2_independent_dof'] == 3 * f['matched']
    assert f['chi2_p'] == f['chi2_joint_p'] and f['chi2_independent'] > 0
    assert s['transfer']['method'] == 'lsmetro' and s['transfer']['me_mm'] > 0
    res = json.loads((out / 'results.json').read_text())
    metrics = {r['metric']: r for r in res['rows']}
    assert metrics['Table 7 SSE MPE, over 14 m (D1 and D2)']['note'].startswith('not available')
    assert metrics['Table 6 transfer error ME, best-fit (SpatialAnalyzer)']['paper_method'] > 0
    text = (out / 'report.md').read_text()
    assert 'Key local features' in text and 'Joint test of the errors against truth' in text
    assert 'For comparison, the independent sum' in text
    assert (out / 'layout.png').is_file() and (out / 'error_map.png').is_file()


def test_key_feature_joint_test_fails_with_a_wrong_calibration(tmp_path):
    """A calibration 0.3 mm / 0.05 deg off, used to globalize the clouds and given to the
    verification, makes the key features NOT consistent (the joint test at alpha 0.01)."""
    from lsmetro_ros.core.se3 import boxplus

    _, fld, cell, ev = _inspection()
    cal = cell.true_calibration()
    cal.T_ics_scanner = boxplus(cal.T_ics_scanner,
                                np.array([3e-4, -2e-4, 1e-4, *np.deg2rad([0.05, -0.03, 0.02])]))
    write_field(tmp_path / 'field.yaml', fld)
    write_calibration(tmp_path / 'wrong.yaml', cal)
    s = verify_and_report(tmp_path / 'out', field_file=tmp_path / 'field.yaml',
                          calib_file=tmp_path / 'wrong.yaml',
                          global_clouds=_global_clouds(cell, ev, cal, fld), truth=cell.truth(),
                          run_sse=False)
    f = s['features']
    assert f['chi2_test'] == 'joint' and f['matched'] >= 2
    assert not f['chi2_consistent'] and f['chi2_joint_p'] < 0.01
