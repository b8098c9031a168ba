"""Scenario files: every built-in loads; a bad file is refused naming file, key, expectation."""
import copy

import numpy as np
import pytest
import yaml

from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.sim.scenario import config_dir, list_scenarios, load_scenario

BUILTINS = ['chen-lengths', 'chen-ring', 'igps-cal', 'igps-field', 'igps-inspection',
            'igps-sse', 'rlshs-field', 'rlshs-inspection', 'rlshs-mnct', 'rlshs-sse']


def test_builtins_listed_and_load():
    assert list_scenarios() == BUILTINS
    for name in BUILTINS:
        sc = load_scenario(name)
        assert sc.name == name and sc.source
        assert sc.plan['survey'] or sc.plan['stations']


def test_paper_values_in_the_builtins():
    chen = load_scenario('chen-lengths').artifact('lengths')
    pts = {e.id: e.xyz for e in chen.elements}
    lengths = [np.linalg.norm(pts[i] - pts[1]) * 1e3 for i in (2, 3, 4, 5, 6)]
    np.testing.assert_allclose(lengths, [127.7948, 329.9191, 487.4985, 1015.1636, 2211.4268],
                               atol=2e-4)
    tool = load_scenario('rlshs-sse').artifact('tool_p1')
    s = {e.id - 7100: e.xyz for e in tool.elements if e.type == 'ceramic_sphere'}
    assert np.linalg.norm(s[1] - s[2]) == pytest.approx(0.851476, abs=1e-6)
    assert np.linalg.norm(s[3] - s[4]) == pytest.approx(1.007418, abs=1e-6)
    assert len(load_scenario('rlshs-sse').artifacts) >= 5
    field = load_scenario('rlshs-field')
    bars = [a for a in field.artifacts if a.type == 'mdcc']
    assert len(bars) == 5 and all(len(a.nest_ids()) == 8 for a in bars)
    assert len(field.stations) == 4
    assert all(a.calibration_sigma == pytest.approx(1e-6) for a in bars)   # 2 um at k=2
    ins = load_scenario('rlshs-inspection')
    holes = [h['diameter'] for a in ins.artifacts for e in a.elements for h in e.holes]
    assert min(holes) == pytest.approx(0.001) and max(holes) == pytest.approx(0.025)
    assert len(ins.plan['stations']) >= 5
    mnct = load_scenario('rlshs-mnct')
    assert len(mnct.artifact('mnct').nest_ids()) == 8 and len(mnct.rig['ics_nests']) == 4
    ig = load_scenario('igps-cal')
    assert len(ig.igps['transmitters']) == 4 and len(ig.rig['igps_receivers']) == 4


def _raw(name='rlshs-mnct'):
    return yaml.safe_load((config_dir() / 'scenarios' / f'{name}.yaml').read_text())


def _standalone(name='rlshs-mnct'):
    """A self-contained copy (extends resolved to an absolute path)."""
    data = _raw(name)
    if 'extends' in data:
        data['extends'] = str(config_dir() / 'scenarios' / f'{data["extends"]}.yaml')
    return data


def _mnct_elements(d):
    return d['artifacts'][0]['elements']


CASES = [
    (lambda d: d.update(name=5), r"key 'name': expected a string, got 5"),
    (lambda d: d.update(format='lsmetro-field'), r"key 'format': expected 'lsmetro-scenario'"),
    (lambda d: d.update(version=2), r"key 'version'"),
    (lambda d: d['stations'].update(tracker_1={'xyz': [0, 0]}),
     r"key 'stations.tracker_1.xyz': expected a list of 3"),
    (lambda d: d['stations'].update(station9={'xyz': [0, 0, 0]}),
     r"key 'stations.station9': expected a station name tracker_<k>"),
    (lambda d: d['stations'].update(tracker_1={'matrix': np.eye(4)[:3].tolist()}),
     r"key 'stations.tracker_1.matrix': expected a 4x4 rigid transform"),
    (lambda d: d['stations'].update(tracker_1={'xyz': [0, 0, 0], 'rpy': [0, 0, 0]}),
     r"key 'stations.tracker_1.rpy': unknown key \(allowed here: rpy_deg, xyz\)"),
    (lambda d: _mnct_elements(d)[1].update(id=1),
     r"elements\[1\].id': expected a unique target id \(id 6001 is already used by mnct\)"),
    (lambda d: _mnct_elements(d)[0].update(type='cone'),
     r"artifacts.mnct.elements\[0\].type': expected one of"),
    (lambda d: _mnct_elements(d)[0].update(ball_diameter_m=-0.0127),
     r"elements\[0\].ball_diameter_m': expected a positive number"),
    (lambda d: _mnct_elements(d)[8].update(size_m=[0.07, 0.0]),
     r"elements\[8\].size_m': expected positive width and height"),
    (lambda d: d['instruments'].update(tracker='gocator3'),
     r"gocator3.yaml: key 'type': expected a laser_tracker instrument file"),
    (lambda d: d['instruments'].update(laser='leica-at960-mr'),
     r"key 'instruments.laser': expected one of"),
    (lambda d: d['instruments'].update(tracker='no-such-file'),
     r'no-such-file.yaml: no such file'),
    (lambda d: d['plan']['agv_stations'][0].update(tracker_station='tracker_9'),
     r"agv_stations\[0\].tracker_station': expected one of"),
    (lambda d: d['plan']['agv_stations'][0]['viewpoints'][0].update(look_at=12345),
     r"viewpoints\[0\].look_at': expected a target id of the scenario"),
    (lambda d: d['plan']['agv_stations'][0].update(survey=['nothing']),
     r"agv_stations\[0\].survey': expected artifact names"),
    (lambda d: d['plan'].update(timing={'settle_s': -1}),
     r"key 'plan.timing.settle_s': expected a number >= 0"),
    (lambda d: d['plan'].update(timing={'settle': 1}),
     r"key 'plan.timing': expected only the keys"),
    (lambda d: d.update(volume={'min': [0, 0, 0], 'max': [1, -1, 1]}),
     r"key 'volume': expected max > min"),
    (lambda d: d.update(artifacts=[{'name': 'x', 'pose': {}, 'elements': []}]),
     r"key 'artifacts.x.elements': expected a non-empty list"),
    (lambda d: d.update(plan={'timing': {}}), r"key 'plan': expected a survey or agv_stations"),
]


@pytest.mark.parametrize('mutate,match', CASES)
def test_bad_scenario_refused_naming_file_and_key(tmp_path, mutate, match):
    data = _standalone()
    mutate(data)
    p = tmp_path / 'bad.yaml'
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(FileFormatError, match=match) as e:
        load_scenario(p)
    assert 'bad.yaml' in str(e.value) or '.yaml' in str(e.value)


def test_bad_extends_and_yaml(tmp_path):
    p = tmp_path / 'bad.yaml'
    data = _raw()
    data['extends'] = 'no-such-base'
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(FileFormatError, match=r'no-such-base\.yaml: no such file'):
        load_scenario(p)
    p.write_text('format: [unclosed')
    with pytest.raises(FileFormatError, match=r'bad\.yaml: not valid YAML'):
        load_scenario(p)
    with pytest.raises(FileFormatError, match="no scenario 'rlshs-nothing'; built-ins: chen"):
        load_scenario('rlshs-nothing')


def test_extends_merges_and_null_deletes():
    mnct = load_scenario('rlshs-mnct')
    assert set(mnct.stations) == {'tracker_1', 'tracker_2', 'tracker_3'}   # tracker_4: null
    assert mnct.rig['T_ics_scanner'].shape == (4, 4)                      # from the base
    field = load_scenario('rlshs-field')
    np.testing.assert_allclose(mnct.rig['T_ics_scanner'], field.rig['T_ics_scanner'])
    data = copy.deepcopy(mnct.raw)
    assert 'extends' not in data


def test_bad_options_refused_naming_the_file(tmp_path):
    from lsmetro_ros.sim.cell import Cell
    data = _standalone('rlshs-field')
    data['options'] = {'tracker_gross_errors': {'fraction': 0.1}}
    p = tmp_path / 'bad.yaml'
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(FileFormatError, match=r"bad.yaml: key 'options.tracker_gross_errors"
                       r".min_m': expected a value \(missing\)"):
        Cell(load_scenario(p), seed=0)
    data['options'] = {'tracker_gross_errors': {'fraction': 0.1, 'min_m': 1e-3, 'max_m': 2e-3}}
    p.write_text(yaml.safe_dump(data))
    assert len(Cell(load_scenario(p), seed=0).truth()['gross_errors']) > 5
