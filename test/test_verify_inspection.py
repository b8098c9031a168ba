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


def test_inspection_report_from_global_clouds(tmp_path):
    fcell = Cell('rlshs-field', seed=1)
    build = cm.build_field_from_cell(fcell, methods=('lsmetro', 'best-fit'))
    fld = cm.field_of(build, 'lsmetro')
    cell = Cell(cm.reduced_scenario('rlshs-inspection', stations=2), seed=1,
                grid_spacing_m=4e-4)
    cal = cell.true_calibration()
    write_field(tmp_path / 'field.yaml', fld)
    write_calibration(tmp_path / 'calib.yaml', cal)
    ev = cell.events()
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
                           'cov_world_scanner': Cws})
    out = tmp_path / 'demo_out'
    s = verify_and_report(out, field_file=tmp_path / 'field.yaml',
                          calib_file=tmp_path / 'calib.yaml', global_clouds=clouds,
                          truth=cell.truth(), field_report=cm._plain(build.report),
                          run_sse=False)
    assert s['features']['matched'] >= 2 and s['features']['rms_error_mm'] < 0.5
    assert s['transfer']['method'] == 'lsmetro' and s['transfer']['me_mm'] > 0
    res = json.loads((out / 'results.json').read_text())
    metrics = {r['metric']: r for r in res['rows']}
    assert metrics['Table 7 SSE MPE, over 14 m (D1 and D2)']['note'].startswith('not available')
    assert metrics['Table 6 transfer error ME, best-fit (SpatialAnalyzer)']['paper_method'] > 0
    assert 'Key local features' in (out / 'report.md').read_text()
    assert (out / 'layout.png').is_file() and (out / 'error_map.png').is_file()
