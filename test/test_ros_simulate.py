"""``lsmetro simulate`` through real DDS: the bag holds every event of the cell, exactly."""
import os
import subprocess
import sys

import numpy as np
import pytest

from lsmetro_ros.io import bag as B
from lsmetro_ros.io import messages as M
from lsmetro_ros.io.extrinsics import read_calibration, read_field
from lsmetro_ros.io.fileio import load_yaml

pytestmark = pytest.mark.ros

pytest.importorskip('rclpy')

SCENARIO = 'rlshs-mnct'
END_S = 40.0          # the first relative position: 5 scans, tracker and robot events
SEED = 3
CELL_INSTRUMENTS = ('tracker', 'scanner', 'agv_robot', 'truth', 'igps')


def lsmetro(*args, timeout=240):
    return subprocess.run([sys.executable, '-m', 'lsmetro_ros', *args], capture_output=True,
                          text=True, timeout=timeout, env=dict(os.environ))


def _simulate(out, seed=SEED):
    r = lsmetro('simulate', SCENARIO, '--out', str(out), '--seed', str(seed), '--golden',
                '--end-time', str(END_S), '--rate', '200', '--timeout', '60')
    assert r.returncode == 0, r.stderr[-3000:]
    return r


@pytest.fixture(scope='module')
def cell():
    from lsmetro_ros.cli.simulate import GOLDEN
    from lsmetro_ros.sim.cell import Cell

    return Cell(SCENARIO, seed=SEED, max_points=GOLDEN['max_points'],
                grid_spacing_m=GOLDEN['grid_spacing'])


@pytest.fixture(scope='module')
def bag_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp('sim') / 'bag'
    r = _simulate(out)
    assert 'x real time' in r.stdout and 'simulate:' in r.stderr   # summary + progress
    return out


def _expected_events(cell):
    evs = [e for name in CELL_INSTRUMENTS for e in cell.events(instrument=name)
           if e.t_ns <= END_S * 1e9]
    return evs


def _canonical(topic, msgtype, payload):
    """Bytes that identify the measured values of a payload (bag or cell form)."""
    if msgtype == M.POINTCLOUD2:
        return np.ascontiguousarray(M.cloud_of_payload(payload)).tobytes()
    if msgtype in (M.POSE_COV, M.ODOMETRY):
        # T goes through a quaternion: equal to ~1e-16, compared at 1e-9 m / rad
        return (np.round(payload['T'], 9) + 0.0).tobytes() + \
            np.asarray(payload['covariance'], dtype=np.float64).tobytes()
    if msgtype == M.STRING:
        return repr(sorted(payload.items())).encode()
    if msgtype == M.BOOL:
        return bytes([payload['data']])
    raise AssertionError(msgtype)


HEADERLESS = ('/scanner/info', '/robot/moving')   # std_msgs: no header


def _measured(bag_dir, *, with_time=True):
    """topic -> [(bag time, canonical values)] of every measurement topic of a bag, sorted
    (the headerless topics too: simulate gives the recorder their publication times)."""
    out = {}
    for t_ns, topic, payload in B.read_payloads(bag_dir):
        if topic in ('/clock', '/diagnostics'):
            continue
        row = (t_ns, _canonical(topic, M.TOPIC_TYPES.get(topic, M.POSE_COV), payload))
        out.setdefault(topic, []).append(row)
    return {k: sorted(v) for k, v in out.items()}


def test_simulate_bag_has_every_event_and_the_truth_files(bag_dir, cell):
    info = B.bag_info(bag_dir)
    expected = {}
    for e in _expected_events(cell):
        expected[e.topic] = expected.get(e.topic, 0) + 1
    expected['/clock'] = int(END_S) + 1                   # 1 s ticks from 0 to END_S
    got = {t: v['count'] for t, v in info['topics'].items() if t != '/diagnostics'}
    assert got == expected
    assert info['topics']['/diagnostics']['count'] >= 4    # at least one per node
    assert info['topics']['/scanner/points']['type'] == M.POINTCLOUD2
    assert info['duration_ns'] == int(END_S * 1e9)
    # both readers see the same CDR bytes
    a = sorted((t, ts, d) for t, _, ts, d in B.read_raw(bag_dir))
    b = sorted(B.read_raw_mcap(bag_dir))
    assert a == b
    truth = load_yaml(bag_dir / 'truth.yaml')
    assert truth['scenario'] == SCENARIO and truth['seed'] == SEED
    calib = read_calibration(bag_dir / 'calibration_true.yaml')
    np.testing.assert_allclose(calib.T_ics_scanner, cell.T_ics_scanner)
    fld = read_field(bag_dir / 'field_true.yaml')
    assert set(fld.stations) == set(cell.T_world)


def test_simulate_values_equal_the_cell_events(bag_dir, cell):
    want = {}
    for e in _expected_events(cell):
        msgtype = M.infer_msgtype(e.topic, e.payload)
        want.setdefault(e.topic, []).append((e.t_ns, _canonical(e.topic, msgtype, e.payload)))
    want = {k: sorted(v) for k, v in want.items()}
    got = _measured(bag_dir)
    assert set(got) == set(want)
    for topic, rows in want.items():
        assert got[topic] == rows, topic
    # the headerless topics' bag times are their publication times, exactly (not the
    # receive time, which lagged by seconds of sim time on a loaded machine)
    for topic in HEADERLESS:
        stamps = [t for _, _, t, _ in B.read_raw(bag_dir, topics=[topic])]
        assert stamps == [e.t_ns for e in _expected_events(cell) if e.topic == topic], topic


def test_simulate_same_seed_same_values(bag_dir, tmp_path):
    out = tmp_path / 'again'
    _simulate(out)
    first, second = _measured(bag_dir), _measured(out)
    assert first == second
    # and a different seed measures differently (checked on the cell, without DDS)
    from lsmetro_ros.sim.cell import Cell

    other = Cell(SCENARIO, seed=SEED + 1).events(instrument='tracker')[0]
    mine = next(iter(first['/tracker/measurements']))
    assert _canonical('/tracker/measurements', M.POINTCLOUD2, other.payload) != mine[1]


def test_simulate_refuses_non_empty_out(tmp_path, capsys):
    from lsmetro_ros.cli import main

    (tmp_path / 'keep.txt').write_text('x')
    assert main(['simulate', SCENARIO, '--out', str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert err.startswith('error:') and '--force' in err
    assert (tmp_path / 'keep.txt').exists()
    assert main(['simulate', 'no-such-scenario', '--out', str(tmp_path / 'new')]) == 1
    err = capsys.readouterr().err
    assert 'error:' in err and 'no-such-scenario' in err
    assert main(['simulate', SCENARIO, '--out', str(tmp_path / 'new'), '--rate', '0']) == 1
    assert '--rate' in capsys.readouterr().err


@pytest.mark.slow
def test_simulate_full_size_inspection(tmp_path):
    """Full size (make test-full): the whole rlshs-inspection plan with full scanner clouds
    (about 120k points each) through DDS; every event arrives."""
    from lsmetro_ros.sim.cell import Cell

    out = tmp_path / 'bag'
    r = lsmetro('simulate', 'rlshs-inspection', '--out', str(out), '--rate', '200', timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    cell = Cell('rlshs-inspection', seed=0)
    expected = {}
    for e in cell.events():
        expected[e.topic] = expected.get(e.topic, 0) + 1
    info = B.bag_info(out)
    got = {t: v['count'] for t, v in info['topics'].items() if t not in ('/clock', '/diagnostics')}
    assert got == expected


def test_bench_sim_json():
    import json

    r = lsmetro('bench', 'sim', '--json', '--scenarios', 'rlshs-field', '--end-time', '60',
                '--rate', '100', timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    result = json.loads(r.stdout.strip().splitlines()[-1])
    row = result['scenarios']['rlshs-field']
    assert row['sim_duration_s'] == 60.0
    assert 0 < row['speedup'] <= 100 * 1.05           # the clock ceiling holds
    assert row['messages'] > 61 and row['bag_bytes'] > 0
