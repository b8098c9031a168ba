"""Calibration and field files: round trips and clear errors."""
import numpy as np
import pytest

from lsmetro_ros.core import se3
from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.io import extrinsics as ex
from lsmetro_ros.io.fileio import provenance


def test_calibration_round_trip(tmp_path):
    T = se3.pose_from_xi([0.2, 0.1, 0.01, 0.1, -0.2, 0.3])
    cal = ex.Calibration(T, np.diag([1e-10] * 3 + [1e-9] * 3), method='lsmetro',
                         residuals={'rms_m': 1e-5}, provenance=provenance('test'))
    p = ex.write_calibration(tmp_path / 'c.yaml', cal)
    back = ex.read_calibration(p)
    np.testing.assert_allclose(back.T_ics_scanner, T, atol=1e-15)
    np.testing.assert_allclose(back.covariance, cal.covariance)
    assert back.method == 'lsmetro'


def test_field_round_trip(tmp_path):
    st = {f'tracker_{k}': ex.Station(f'tracker_{k}', se3.pose_from_xi([k, 0, 0, 0, 0, 0.1 * k]),
                                     np.eye(6) * 1e-10) for k in (1, 2)}
    fld = ex.Field(st, {3: (np.array([1.0, 2, 3]), np.eye(3) * 1e-10)}, variance_factor=1.02)
    back = ex.read_field(ex.write_field(tmp_path / 'f.yaml', fld))
    np.testing.assert_allclose(back.T_world('tracker_2'), st['tracker_2'].T_world_station)
    assert back.gcps[3][0].tolist() == [1.0, 2.0, 3.0]


def test_bad_files_are_named(tmp_path):
    with pytest.raises(FileFormatError, match='no such file'):
        ex.read_calibration(tmp_path / 'missing.yaml')
    p = tmp_path / 'bad.yaml'
    p.write_text('format: lsmetro-calibration\nversion: 1\nT_ics_scanner: [[1, 0], [0, 1]]\n')
    with pytest.raises(FileFormatError, match=r"bad\.yaml: key 'T_ics_scanner': expected a 4x4 "
                       r"rigid transform, got shape"):
        ex.read_calibration(p)
    p.write_text('format: lsmetro-field\nversion: 7\n')
    with pytest.raises(FileFormatError, match=r"key 'version': expected 1 \(the version this "
                       r"software reads\), got 7"):
        ex.read_field(p)
    p.write_text('{: not yaml')
    with pytest.raises(FileFormatError, match='not valid YAML'):
        ex.read_field(p)


def test_atomic_write_gives_the_usual_file_mode(tmp_path):
    import os

    from lsmetro_ros.io.fileio import atomic_write_text

    p = atomic_write_text(tmp_path / 'a.txt', 'x')
    mask = os.umask(0o022)
    os.umask(mask)
    assert (p.stat().st_mode & 0o777) == (0o666 & ~mask)
    assert not [q for q in tmp_path.iterdir() if q.name.startswith('.')]
