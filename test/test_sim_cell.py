"""The simulated cell: determinism, per-instrument streams, time order, truth."""
import numpy as np
import pytest

from lsmetro_ros.errors import InputError
from lsmetro_ros.sim.cell import Cell
from lsmetro_ros.sim.scenario import load_scenario


@pytest.fixture(scope='module')
def field_cell():
    return Cell(load_scenario('rlshs-field'), seed=3)


def _values(events):
    out = []
    for e in events:
        p = e.payload
        if 'x' in p:
            out.append(np.concatenate([p['x'], p['y'], p['z']]))
        elif 'T' in p:
            out.append(p['T'].ravel())
        elif 'cloud' in p:
            out.append(p['cloud']['z'][:50].astype(float))
    return np.concatenate(out) if out else np.zeros(0)


def test_same_seed_same_values_different_seed_different(field_cell):
    a = field_cell.events('tracker')
    b = Cell(load_scenario('rlshs-field'), seed=3).events('tracker')
    c = Cell(load_scenario('rlshs-field'), seed=4).events('tracker')
    assert [e.t_ns for e in a] == [e.t_ns for e in b]
    np.testing.assert_array_equal(_values(a), _values(b))
    assert np.abs(_values(a) - _values(c)).max() > 1e-6


def test_events_time_ordered_and_integer_ns(field_cell):
    ev = field_cell.events()
    t = [e.t_ns for e in ev]
    assert all(isinstance(x, int) for x in t)
    assert t == sorted(t)
    assert t[-1] <= field_cell.duration_ns


def test_field_survey_every_station_sees_gcps(field_cell):
    ev = field_cell.events('tracker')
    stations = {e.payload['frame_id'] for e in ev}
    assert stations == {'tracker_1', 'tracker_2', 'tracker_3', 'tracker_4'}
    ranges = np.concatenate([e.payload['range'] for e in ev])
    assert 9.5 < ranges.max() < 11.0      # station-to-GCP distances up to about 10 m
    kinds = np.concatenate([e.payload['kind'] for e in ev])
    assert np.all(kinds == 0)


def test_instrument_streams_independent():
    """A process generating only the tracker gets the same values as the full run."""
    full = Cell('rlshs-mnct', seed=7, grid_spacing_m=5e-4)
    all_tracker = [e for e in full.events() if e.topic.startswith('/tracker/')]
    alone = Cell('rlshs-mnct', seed=7).events('tracker')
    assert len(all_tracker) == len(alone)
    np.testing.assert_array_equal(_values(all_tracker), _values(alone))


def test_truth_and_true_extrinsics(field_cell):
    tr = field_cell.truth()
    assert tr['frames']['T_world_tracker_1'] == np.eye(4).tolist()
    fld = field_cell.true_field()
    assert set(fld.stations) == {'tracker_1', 'tracker_2', 'tracker_3', 'tracker_4'}
    assert len(fld.gcps) == 40
    cert = field_cell.certificates()
    d_cert = {(d['a'], d['b']): d['distance_m']
              for d in cert['artifacts']['mdcc_1']['distances']}
    d_true = tr['artifacts']['mdcc_1']['distances_m']
    err = np.array([d_true[f'{a}-{b}'] - v for (a, b), v in d_cert.items()])
    assert len(err) == 28
    assert 0 < np.abs(err).max() < 8e-6   # CMM certificate vs truth: +-2 um (k=2)


def test_mnct_calibration_truth():
    cell = Cell('rlshs-mnct', seed=1, grid_spacing_m=5e-4)
    cal = cell.true_calibration()
    assert cal.T_ics_scanner.shape == (4, 4)
    tr = cell.truth()
    assert len(tr['scans']) == 15
    assert {s['station'] for s in tr['scans']} == {'position1', 'position2', 'position3'}


def test_bad_arguments():
    with pytest.raises(InputError, match='seed'):
        Cell('rlshs-field', seed=-1)
    with pytest.raises(InputError, match='instrument'):
        Cell('rlshs-field', seed=0).events('laser')


def test_gross_errors_injected_on_their_own_stream():
    clean = Cell('rlshs-field', seed=5).events('tracker')
    cell = Cell('rlshs-field', seed=5,
                tracker_gross_errors={'fraction': 0.05, 'min_m': 1e-3, 'max_m': 1e-2})
    dirty = cell.events('tracker')
    gross = cell.truth()['gross_errors']
    assert 3 <= len(gross) <= 20
    dr = np.concatenate([d.payload['range'] - c.payload['range'] for c, d in zip(
        clean, dirty, strict=True)])
    big = np.abs(dr) > 1e-9
    assert big.sum() == len(gross)
    assert np.all((np.abs(dr[big]) >= 1e-3) & (np.abs(dr[big]) <= 1e-2))
    # every other value is unchanged (the gross errors have their own RNG stream)
    np.testing.assert_array_equal(
        np.concatenate([c.payload['az'] for c in clean]),
        np.concatenate([d.payload['az'] for d in dirty]))
    with pytest.raises(InputError, match='tracker_gross_errors'):
        Cell('rlshs-field', seed=5, tracker_gross_errors={'fraction': 2, 'min_m': 0, 'max_m': 1})


def test_every_scan_is_bracketed_by_ics_poses_at_rest():
    from lsmetro_ros.core.se3 import boxminus, invert
    cell = Cell('rlshs-mnct', seed=2, grid_spacing_m=2e-3)
    poses = [e for e in cell.events('tracker') if e.topic == '/tracker/ics_pose']
    ts = np.array([e.t_ns for e in poses])
    cycle = 4 * int(cell.tracker.ics_point_time_s * 1e9)
    m = []
    for d in cell.motion.dwells:
        for _, t in d.scans:
            i = int(np.searchsorted(ts, t))
            for e in (poses[i - 1], poses[i]):
                assert d.t_settled <= e.t_ns - cycle // 2 and e.t_ns + cycle // 2 <= d.t_leave
                T_true = invert(cell.T_world[e.payload['frame_id']]) @ cell.T_world_ics(e.t_ns)
                err = boxminus(e.payload['T'], T_true)
                m.append(err @ np.linalg.solve(e.payload['covariance'], err))
    assert len(m) == 30
    assert 3.0 < np.mean(m) < 10.0          # chi-square(6) on average


@pytest.mark.parametrize('name,instruments', [
    ('rlshs-mnct', ('tracker', 'scanner', 'agv_robot')), ('igps-cal', ('igps',))])
def test_every_instrument_deterministic(name, instruments):
    opts = {'grid_spacing_m': 2e-3}
    a, b, c = Cell(name, seed=11, **opts), Cell(name, seed=11, **opts), Cell(name, seed=12,
                                                                              **opts)
    for inst in instruments:
        va, vb, vc = (_values(x.events(inst)) for x in (a, b, c))
        np.testing.assert_array_equal(va, vb, err_msg=inst)
        # another seed draws other noise, not another rounding: the values move by far more
        # than the instruments' finest noise (10 um; seeds 11 vs 12: 16 mm rms tracker,
        # 9.7 mm scanner, 3.4 mm agv_robot), or the event plan itself differs (igps-cal)
        assert va.shape != vc.shape or np.sqrt(np.mean((va - vc) ** 2)) > 1e-5, inst


MINIMAL = """
format: lsmetro-scenario
version: 1
name: minimal
volume: {min: [-1, -1, -1], max: [6, 6, 2]}
instruments: {tracker: leica-at960-mr}
stations:
  tracker_1: {xyz: [0, 0, 0]}
artifacts:
  - name: nests
    kind: gcp
    pose: {xyz: [0, 0, 0]}
    elements:
      - {type: nest, id: 1, xyz: [5.0, 0.0, 0.0]}
      - {type: nest, id: 2, xyz: [0.0, 5.0, 0.0]}
  - name: wall                  # hides nest 2 from the tracker
    pose: {xyz: [0.0, 2.5, 0.0], rpy_deg: [90, 0, 0]}
    elements:
      - {type: plane_patch, id: 10, xyz: [0, 0, 0], normal: [0, 0, 1], size_m: [1.0, 1.0]}
plan:
  survey:
    - {station: tracker_1, targets: [nests], repeats: 2}
"""


def test_line_of_sight_blocks_hidden_targets(tmp_path):
    p = tmp_path / 'minimal.yaml'
    p.write_text(MINIMAL)
    cell = Cell(p, seed=0)
    ids = [int(e.payload['target_id'][0]) for e in cell.events('tracker')]
    assert ids == [1, 1]
    p.write_text(MINIMAL.replace('# hides nest 2 from the tracker', '\n    occludes: false'))
    ids = [int(e.payload['target_id'][0]) for e in Cell(p, seed=0).events('tracker')]
    assert ids == [1, 2, 1, 2]


def test_truth_is_plain_yaml_for_every_builtin():
    import yaml

    from lsmetro_ros.sim.scenario import list_scenarios
    for name in list_scenarios():
        cell = Cell(name, seed=0, grid_spacing_m=2e-3)
        text = yaml.safe_dump(cell.truth())
        back = yaml.safe_load(text)
        assert back['scenario'] == name and back['frames']['T_world_tracker_1'] == \
            np.eye(4).tolist()
        yaml.safe_dump(cell.certificates())


def test_setup_plan_is_the_design_without_the_cmm_errors():
    from lsmetro_ros.sim.cell import Cell

    cell = Cell('rlshs-sse', seed=2)
    plan = cell.setup_plan()
    assert plan and all(cell.targets[i]['type'] == 'ceramic_sphere' for i in plan)
    d = np.array([np.linalg.norm(plan[i] - cell.targets[i]['xyz']) for i in plan])
    assert 0 < d.max() < 2e-5           # the certificate's micrometres, nothing more
    other = Cell('rlshs-sse', seed=3).setup_plan()   # the plan does not depend on the seed
    assert all(np.array_equal(plan[i], other[i]) for i in plan)
