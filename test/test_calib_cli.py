"""``lsmetro calibrate``: a run end to end into a calibration file and report (events of the
simulated cell in place of the bag reader), the golden bag's thin clouds refused by name,
and the missing-certificate error."""
import json

import numpy as np
import pytest

from lsmetro_ros.cli import main
from lsmetro_ros.io.extrinsics import read_calibration


@pytest.fixture(scope='module')
def cell_events():
    from lsmetro_ros.sim.cell import Cell

    cell = Cell('rlshs-mnct', seed=5, max_points=20000)
    return cell.events(), cell.certificates(), cell.truth()


def test_calibrate_writes_file_and_report(tmp_path, monkeypatch, cell_events):
    import lsmetro_ros.pipeline.calibrate as cc
    from lsmetro_ros.io.fileio import write_yaml_atomic

    events, certs, truth = cell_events
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    write_yaml_atomic(bag / 'certificates.yaml', certs)
    write_yaml_atomic(bag / 'truth.yaml', truth)
    monkeypatch.setattr(cc, 'read_events', lambda b: events)
    out, rep = tmp_path / 'calib.yaml', tmp_path / 'calib.json'
    assert main(['calibrate', 'lsmetro', str(bag), '--out', str(out), '--report', str(rep),
                 '--quiet']) == 0
    cal = read_calibration(out)
    assert cal.method == 'lsmetro'
    assert np.all(np.linalg.eigvalsh(cal.covariance) > 0)
    assert cal.extra['n_positions'] == 3
    r = json.loads(rep.read_text())
    assert {'method', 'calibration_error_mm', 'rotation_error_deg', 'translation_error_mm',
            'crlb_ratio'} <= set(r)
    X_true = np.asarray(truth['calibration']['T_ics_scanner'])
    assert np.abs(cal.T_ics_scanner[:3, 3] - X_true[:3, 3]).max() < 2e-4
    assert r['provenance']['inputs']['bag']['sha256']


def test_golden_bag_clouds_too_thin(tmp_path, capsys):
    from pathlib import Path

    bag = Path(__file__).resolve().parents[1] / 'bags' / 'rlshs-mnct'
    if not (bag / 'metadata.yaml').exists():
        pytest.skip('golden bag not present')
    rc = main(['calibrate', 'conventional', str(bag), '--out', str(tmp_path / 'c.yaml'),
               '--quiet'])
    assert rc == 1
    err = capsys.readouterr().err
    assert err.startswith('error: ') and ('sphere' in err or 'too few' in err)
    assert not (tmp_path / 'c.yaml').exists()


def test_missing_certificates(tmp_path, capsys):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text('x: 1\n')
    rc = main(['calibrate', 'lsmetro', str(bag), '--out', str(tmp_path / 'c.yaml'), '--quiet'])
    assert rc == 1
    assert 'certificates' in capsys.readouterr().err
