"""Strict configuration (issue 10): unknown keys, types, frames, key paths, alias bombs.

Each observed case of the issue has its test here; the catalogue of CLI errors is in
test_error_catalogue.py.
"""
import shutil
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.io import extrinsics as ex
from lsmetro_ros.io.fileio import load_yaml
from lsmetro_ros.io.schema import MAX_ALIAS_NODES, BoundedSafeLoader, Reader, parse_yaml
from lsmetro_ros.sim.scenario import config_dir, load_instrument, load_scenario

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / 'bags' / 'rlshs-inspection'
FIELD_BAG = ROOT / 'bags' / 'rlshs-field'     # its field_true.yaml has GCPs


def _write(path, data) -> Path:
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def _child(tmp_path, base='rlshs-field', **keys) -> Path:
    """A scenario extending a built-in with ``keys`` on top."""
    data = {'format': 'lsmetro-scenario', 'version': 1,
            'extends': str(config_dir() / 'scenarios' / f'{base}.yaml'), **keys}
    return _write(tmp_path / 'child.yaml', data)


def _calib_data() -> dict:
    return yaml.safe_load((GOLDEN / 'calibration_true.yaml').read_text())


def _field_data() -> dict:
    return yaml.safe_load((FIELD_BAG / 'field_true.yaml').read_text())


# ------------------------------------------------------------------ unknown keys
def test_unknown_scenario_key_is_refused_with_its_path(tmp_path):
    # observed: noise_scale: 3.0 was ignored
    with pytest.raises(FileFormatError, match=r"child.yaml: key 'noise_scale': unknown key"):
        load_scenario(_child(tmp_path, noise_scale=3.0))
    data = yaml.safe_load((config_dir() / 'scenarios' / 'rlshs-field.yaml').read_text())
    data['extends'] = str(config_dir() / 'scenarios' / '_rlshs-site.yaml')
    data['plan']['survey'][1]['noise_scale'] = 3.0
    with pytest.raises(FileFormatError, match=r"key 'plan.survey\[1\].noise_scale': unknown"):
        load_scenario(_write(tmp_path / 'nested.yaml', data))
    for keys, path in (({'rig': {'T_ics_scaner': {'xyz': [0, 0, 0]}}}, 'rig.T_ics_scaner'),
                       ({'volume': {'min': [0, 0, 0], 'max': [1, 1, 1], 'mid': [0, 0, 0]}},
                        'volume.mid'),
                       ({'options': {'tracker_gross_error': {'fraction': 0.1}}},
                        'options.tracker_gross_error')):
        with pytest.raises(FileFormatError, match=rf"key '{path}': unknown key"):
            load_scenario(_child(tmp_path, **keys))


def test_explicitly_empty_mapping_does_not_inherit(tmp_path):
    # observed: stations: {} silently inherited the base's 4 stations
    assert len(load_scenario('rlshs-field').stations) == 4
    with pytest.raises(FileFormatError, match=r"key 'plan.survey\[0\].station': expected one "
                       r"of the stations \[\]"):
        load_scenario(_child(tmp_path, stations={}))
    # honoured where nothing needs a station: no station at all, not the base's 4
    sc = load_scenario(_child(tmp_path, base='igps-cal', stations={},
                              plan={'survey': None}))
    assert sc.stations == {}


def test_unknown_instrument_keys_are_refused(tmp_path):
    src = (config_dir() / 'instruments' / 'leica-at960-mr.yaml').read_text()
    data = yaml.safe_load(src)
    data['range']['mpe_const'] = 1e-5
    with pytest.raises(FileFormatError, match=r"key 'range.mpe_const': unknown key"):
        load_instrument(_write(tmp_path / 'tr.yaml', data))
    data = yaml.safe_load(src)
    data['noise_scale'] = 3.0
    with pytest.raises(FileFormatError, match=r"key 'noise_scale': unknown key"):
        load_instrument(_write(tmp_path / 'tr.yaml', data))


def test_unknown_calibration_and_field_keys_are_refused(tmp_path):
    d = _calib_data()
    d['covarience'] = d['covariance']
    with pytest.raises(FileFormatError, match=r"key 'covarience': unknown key"):
        ex.read_calibration(_write(tmp_path / 'c.yaml', d))
    f = _field_data()
    f['stations']['tracker_1']['sigma'] = 1.0
    with pytest.raises(FileFormatError, match=r"key 'stations.tracker_1.sigma': unknown key"):
        ex.read_field(_write(tmp_path / 'f.yaml', f))
    f = _field_data()
    f['gcps'][2]['weight'] = 2
    with pytest.raises(FileFormatError, match=r"key 'gcps\[2\].weight': unknown key"):
        ex.read_field(_write(tmp_path / 'f.yaml', f))


def test_unknown_verify_graph_and_certificate_keys_are_refused(tmp_path):
    from lsmetro_ros.io.configs import load_certificates, load_graph_file
    from lsmetro_ros.verify.common import load_config

    v = yaml.safe_load((config_dir() / 'verify' / 'rlshs.yaml').read_text())
    v['sse']['pairs'][1]['calibrated'] = 1.0
    with pytest.raises(FileFormatError, match=r"key 'sse.pairs\[1\].calibrated': unknown"):
        load_config(str(_write(tmp_path / 'v.yaml', v)))
    v = yaml.safe_load((config_dir() / 'verify' / 'rlshs.yaml').read_text())
    v['transfer']['mpe_limit_mm'] = 'tight'
    with pytest.raises(FileFormatError, match=r"key 'transfer.mpe_limit_mm': expected a "
                       r"number, got 'tight'"):
        load_config(str(_write(tmp_path / 'v.yaml', v)))
    g = yaml.safe_load((config_dir() / 'graphs' / 'cell.yaml').read_text())
    g['nodes'][2]['remaps'] = {}
    with pytest.raises(FileFormatError, match=r"key 'nodes\[2\].remaps': unknown key"):
        load_graph_file(_write(tmp_path / 'g.yaml', g))
    c = yaml.safe_load((GOLDEN / 'certificates.yaml').read_text())
    name = next(iter(c['artifacts']))
    c['artifacts'][name]['sigma'] = 1e-6
    with pytest.raises(FileFormatError, match=rf"key 'artifacts.{name}.sigma': unknown key"):
        load_certificates(_write(tmp_path / 'cert.yaml', c))


# ------------------------------------------------------------------ types
def test_types_are_checked_without_a_traceback(tmp_path):
    # observed: variance_factor: abc gave a traceback (a ValueError from float())
    f = _field_data()
    f['variance_factor'] = 'abc'
    with pytest.raises(FileFormatError, match=r"key 'variance_factor': expected a number >= 0 "
                       r"or null, got 'abc'"):
        ex.read_field(_write(tmp_path / 'f.yaml', f))
    f['variance_factor'] = 1.3
    assert ex.read_field(_write(tmp_path / 'f.yaml', f)).variance_factor == 1.3
    d = _calib_data()
    d['T_ics_scanner'][0][3] = 'x'
    with pytest.raises(FileFormatError, match=r"key 'T_ics_scanner': expected a 4x4 rigid "
                       r"transform, got"):
        ex.read_calibration(_write(tmp_path / 'c.yaml', d))
    d = _calib_data()
    d['covariance'][0][0] = True                       # a boolean is not a number
    with pytest.raises(FileFormatError, match=r"key 'covariance': expected a 6x6 matrix"):
        ex.read_calibration(_write(tmp_path / 'c.yaml', d))
    # a string 'no' is not false: it used to be bool('no') == True
    data = yaml.safe_load((config_dir() / 'scenarios' / 'rlshs-mnct.yaml').read_text())
    data['extends'] = str(config_dir() / 'scenarios' / '_rlshs-site.yaml')
    data['artifacts'][0]['elements'][0]['scan_ball'] = 'no'
    with pytest.raises(FileFormatError, match=r"elements\[0\].scan_ball': expected true or "
                       r"false, got 'no'"):
        load_scenario(_write(tmp_path / 's.yaml', data))


def test_key_paths_are_indexed(tmp_path):
    f = _field_data()
    f['gcps'][0]['covariance'] = [[1, 0], [0, 1]]
    with pytest.raises(FileFormatError, match=r"key 'gcps\[0\].covariance': expected a 3x3 "):
        ex.read_field(_write(tmp_path / 'f.yaml', f))
    f = _field_data()
    f['gcps'][3]['covariance'][0][1] = 5.0            # not symmetric
    with pytest.raises(FileFormatError, match=r"key 'gcps\[3\].covariance': expected a "
                       r"symmetric 3x3 covariance"):
        ex.read_field(_write(tmp_path / 'f.yaml', f))
    f = _field_data()
    f['gcps'][1]['id'] = f['gcps'][0]['id']
    with pytest.raises(FileFormatError, match=r"key 'gcps\[1\].id': expected a GCP id not "
                       r"used before"):
        ex.read_field(_write(tmp_path / 'f.yaml', f))


# ------------------------------------------------------------------ frames
def _flange_camera(tmp_path) -> Path:
    d = _calib_data()
    d['parent_frame'], d['child_frame'] = 'flange', 'camera'
    return _write(tmp_path / 'flange_camera.yaml', d)


def test_calibration_frames_are_checked_by_every_consumer(tmp_path):
    # observed: a calibration flange -> camera was used as ics -> scanner
    bad = _flange_camera(tmp_path)
    msg = r"flange_camera.yaml: key 'parent_frame': a calibration ics -> scanner is needed"
    with pytest.raises(FileFormatError, match=msg + r".*holds flange -> camera"):
        ex.read_calibration(bad)
    d = _calib_data()
    d['T_flange_camera'] = d.pop('T_ics_scanner')
    del d['parent_frame'], d['child_frame']
    with pytest.raises(FileFormatError, match=r"key 'T_flange_camera': a calibration ics -> "
                       r"scanner is needed here \(key T_ics_scanner\), the file holds "
                       r"T_flange_camera"):
        ex.read_calibration(_write(tmp_path / 'k.yaml', d))
    # the consumers: the globalizer node (its scanner_frame), offline globalize, verify
    from lsmetro_ros.cli.globalize import globalize_bag
    from lsmetro_ros.core.globalize import GlobalizerConfig
    field = GOLDEN / 'field_true.yaml'
    with pytest.raises(FileFormatError, match=msg):
        globalize_bag(GOLDEN, tmp_path / 'out', calib=bad, field=field, progress=False)
    good = GOLDEN / 'calibration_true.yaml'
    with pytest.raises(FileFormatError, match=r"ics -> laser_scanner is needed"):
        globalize_bag(GOLDEN, tmp_path / 'out', calib=good, field=field, progress=False,
                      config=GlobalizerConfig(scanner_frame='laser_scanner'))
    with pytest.raises(FileFormatError, match=r"key 'world_frame': expected 'map'"):
        globalize_bag(GOLDEN, tmp_path / 'out', calib=good, field=field, progress=False,
                      config=GlobalizerConfig(world_frame='map'))
    assert not (tmp_path / 'out').exists()
    pytest.importorskip('rclpy')
    from lsmetro_ros.nodes.globalizer import load_extrinsics
    with pytest.raises(FileFormatError, match=msg):
        load_extrinsics(str(bad), str(field))
    assert load_extrinsics(str(good), str(field), scanner_frame='scanner').T_ics_scanner.shape
    with pytest.raises(FileFormatError, match=r"key 'world_frame'"):
        load_extrinsics(str(good), str(field), world_frame='odom')


def test_verify_consumer_refuses_wrong_frames(tmp_path):
    from lsmetro_ros.verify import acceptance
    bad = _flange_camera(tmp_path)
    with pytest.raises(FileFormatError, match=r"a calibration ics -> scanner is needed"):
        acceptance._extrinsics(None, GOLDEN / 'field_true.yaml', bad)


def test_field_station_frames_are_checked(tmp_path):
    f = _field_data()
    f['stations']['camera'] = f['stations'].pop('tracker_2')
    f['stations']['camera']['T_world_camera'] = f['stations']['camera'].pop('T_world_tracker_2')
    with pytest.raises(FileFormatError, match=r"key 'stations.camera': expected a station "
                       r"frame tracker_<k> or igps"):
        ex.read_field(_write(tmp_path / 'f.yaml', f))
    f = _field_data()
    f['stations'] = {}
    with pytest.raises(FileFormatError, match=r"key 'stations': expected a non-empty mapping"):
        ex.read_field(_write(tmp_path / 'f.yaml', f))


# ------------------------------------------------------------------ poorly determined
def test_poorly_determined_is_accepted_and_warned(tmp_path):
    d = _calib_data()
    d['poorly_determined'] = 'rotation about z unobservable: add views about another axis'
    p = _write(tmp_path / 'c.yaml', d)
    with pytest.warns(ex.PoorlyDeterminedWarning, match=r"c.yaml: poorly determined "
                      r"\(rotation about z unobservable"):
        cal = ex.read_calibration(p)
    assert cal.poorly_determined.startswith('rotation about z')
    back = ex.write_calibration(tmp_path / 'c2.yaml', cal)     # the mark survives a rewrite
    with pytest.warns(ex.PoorlyDeterminedWarning):
        assert ex.read_calibration(back).poorly_determined == cal.poorly_determined
    with warnings.catch_warnings():
        warnings.simplefilter('error')                          # an ordinary file: no warning
        assert ex.read_calibration(GOLDEN / 'calibration_true.yaml').poorly_determined is None
    d['poorly_determined'] = 3
    with pytest.raises(FileFormatError, match=r"key 'poorly_determined': expected a string"):
        ex.read_calibration(_write(tmp_path / 'c3.yaml', d))


def test_poorly_determined_warning_is_one_line_in_the_cli(tmp_path, capsys):
    from lsmetro_ros.cli import main
    d = _calib_data()
    d['poorly_determined'] = 'sigma_z 236 mm > 1 mm'
    p = _write(tmp_path / 'c.yaml', d)
    rc = main(['globalize', str(GOLDEN), '--calib', str(p), '--field',
               str(GOLDEN / 'field_true.yaml'), '--out', str(tmp_path / 'g'),
               '--cloud-topic', '/no/such/topic'])
    err = capsys.readouterr().err.splitlines()
    assert rc == 1   # the topic is missing: it stops right after reading the files
    warn = [x for x in err if 'poorly determined' in x]
    assert len(warn) == 1 and warn[0].startswith('warning: ') and 'sigma_z 236 mm' in warn[0]


# ------------------------------------------------------------------ alias bombs
def _laughs(levels=9, width=9) -> str:
    lines = ['a0: &a0 "lol"']
    for k in range(1, levels + 1):
        lines.append(f'a{k}: &a{k} [' + ', '.join([f'*a{k - 1}'] * width) + ']')
    return '\n'.join(lines) + '\n'


def test_billion_laughs_is_refused_in_well_under_a_second(tmp_path):
    # observed: 21 s and 1.6 GB; target < 1 s
    p = _write(tmp_path / 'laughs.yaml', _laughs())
    t0 = time.perf_counter()
    with pytest.raises(FileFormatError, match=r"laughs.yaml: not valid YAML at line \d+, "
                       rf"column \d+: aliases expand to more than {MAX_ALIAS_NODES} nodes"):
        load_yaml(p)
    dt = time.perf_counter() - t0
    tracemalloc.start()
    with pytest.raises(FileFormatError):
        load_yaml(p)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    t0 = time.perf_counter()
    with pytest.raises(yaml.YAMLError, match='aliases expand'):    # the pure-Python loader
        yaml.load(p.read_text(), Loader=BoundedSafeLoader)  # a SafeLoader
    dt_py = time.perf_counter() - t0
    print(f'\nbillion laughs (9 levels x 9 = 3.9e8 leaves): refused in {dt * 1e3:.1f} ms '
          f'(pure-Python loader {dt_py * 1e3:.1f} ms), peak {peak / 2**20:.2f} MiB')
    assert dt < 1.0 and dt_py < 1.0 and peak < 50 * 2**20
    # through the file readers too (a calibration, a scenario)
    for reader in (ex.read_calibration, load_scenario):
        with pytest.raises(FileFormatError, match='aliases expand'):
            reader(p)


def test_aliases_within_the_bound_still_work_and_recursion_is_refused(tmp_path):
    small = parse_yaml(_laughs(levels=3, width=9))   # 9**3 = 729 leaves: fine
    assert len(small['a3']) == 9 and small['a3'][0][0][0] == 'lol'
    # the shipped igps-exp2 scenario uses an anchor (&board) and loads
    sc = load_scenario(config_dir() / 'verify' / 'scenarios' / 'igps-exp2.yaml')
    assert len(sc.artifact('board_2').elements) == 5
    with pytest.raises(FileFormatError, match='recursive structure'):
        parse_yaml('a: &a [1, *a]\n', 'rec.yaml')
    with pytest.raises(FileFormatError, match=r'nested too deeply|maximum nesting depth'):
        parse_yaml('[' * 5000 + ']' * 5000, 'deep.yaml')
    assert parse_yaml('base: &b {x: 1}\nchild: {<<: *b, y: 2}\n')['child'] == {'x': 1, 'y': 2}


def test_messages_never_quote_a_huge_value():
    rd = Reader('big.yaml')
    with pytest.raises(FileFormatError) as e:
        rd.number({'v': list(range(1_000_000))}, 'v')
    assert len(str(e.value)) < 200


# ------------------------------------------------------------------ shipped files still load
def test_every_shipped_file_loads():
    from lsmetro_ros.io.configs import load_certificates, load_graph_file, load_verify_config
    from lsmetro_ros.sim.scenario import list_instruments, list_scenarios

    for n in list_scenarios():
        load_scenario(n)
    for n in list_instruments():
        load_instrument(n)
    for p in (config_dir() / 'verify').glob('*.yaml'):
        load_verify_config(p)
    for p in (config_dir() / 'graphs').glob('*.yaml'):
        load_graph_file(p)
    bags = [p for p in (ROOT / 'bags').iterdir() if p.is_dir()]
    for b in bags:
        if (b / 'certificates.yaml').exists():
            load_certificates(b / 'certificates.yaml')
        if (b / 'calibration_true.yaml').exists():
            ex.read_calibration(b / 'calibration_true.yaml')
        ex.read_field(b / 'field_true.yaml')
    assert len(bags) >= 9


def test_files_written_by_the_package_read_back(tmp_path):
    # every key the writers add (calibrate's condition/sigmas, field build's chi2 etc.)
    from lsmetro_ros.pipeline.calibrate import calibration_file

    class R:
        T_ics_scanner, cov, method = np.eye(4), np.eye(6) * 1e-10, 'lsmetro'
        residuals = {'rms_m': 1e-5, 'condition': 12.0}
        report = {'calibration_error_mm': {'mean': 0.01, 'max': 0.02},
                  'covariance_condition': 3.0, 'n_positions': 5,
                  'sigma_translation_mm': 0.01, 'sigma_rotation_deg': 0.001}
    p = ex.write_calibration(tmp_path / 'c.yaml', calibration_file(R, {'method': 'x'}))
    assert ex.read_calibration(p).extra['n_positions'] == 5
    f = ex.Field({'tracker_1': ex.Station('tracker_1', np.eye(4), np.eye(6))},
                 {3: (np.zeros(3), np.eye(3))}, variance_factor=0.9,
                 extra={'covariance_scale': 'a priori', 'chi2_test_passed': True,
                        'chi2_bounds': [0.5, 1.5], 'dof': 12, 'rejected': [{'gcp': 3}],
                        'gcps_are': 'monuments'})
    assert ex.read_field(ex.write_field(tmp_path / 'f.yaml', f)).extra['dof'] == 12


def test_certificates_beside_a_bag_are_checked(tmp_path):
    from lsmetro_ros.pipeline.field import load_calibrations
    bag = tmp_path / 'bag'
    shutil.copytree(FIELD_BAG, bag)
    assert len(load_calibrations(bag)[0]) == 5            # the 5 MDCC bars
    c = yaml.safe_load((bag / 'certificates.yaml').read_text())
    c['rig']['ics_nest'] = {}
    _write(bag / 'certificates.yaml', c)
    with pytest.raises(FileFormatError, match=r"certificates.yaml: key 'rig.ics_nest': "
                       r"unknown key"):
        load_calibrations(bag)
