"""iGPS model: receiver errors match the iGPS paper's Table 1; covariance; bad specs refused."""
import numpy as np
import pytest
import yaml

from lsmetro_ros.core.se3 import boxminus, invert
from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.sim.cell import Cell
from lsmetro_ros.sim.igps import Igps
from lsmetro_ros.sim.scenario import config_dir, load_scenario

# iGPS paper Table 1: 3D alignment errors (um) at 10 positions
TABLE1_3D_UM = [55.8031, 68.7669, 52.3556, 48.4274, 50.5659, 15.6439, 39.8577, 41.2528,
                59.7101, 33.0193]


@pytest.fixture(scope='module')
def igps():
    sc = load_scenario('igps-cal')
    return Igps(sc.instruments['igps'], sc.igps)


def test_receiver_errors_match_table1(igps):
    rng = np.random.default_rng(5)
    n = 6000  # receivers through the ~10 x 10 x 5 m volume
    P = np.column_stack([rng.uniform(1, 9, n), rng.uniform(1, 9, n), rng.uniform(0.2, 4.8, n)])
    x, C, ok = igps.measure(P, rng)
    assert ok.mean() > 0.99
    e = np.linalg.norm(x - P, axis=1)[ok]
    assert e.mean() == pytest.approx(np.mean(TABLE1_3D_UM) * 1e-6, rel=0.10)   # ~47 um
    # the paper's range 16-69 um sits inside the simulated 5-95 % band
    lo, hi = np.percentile(e, [5, 95])
    assert lo < 16e-6 * 1.3 and hi > 69e-6
    d = (x - P)[ok]
    m = np.einsum('ni,nij,nj->n', d, np.linalg.inv(C[ok]), d)
    assert m.mean() == pytest.approx(3.0, rel=0.06)


def test_two_transmitters_needed(igps):
    # a point below all fans' elevation limit of transmitters 2-4 but seen by 1 only: refused
    rng = np.random.default_rng(0)
    P = np.array([[0.3, 0.3, 0.3], [5.0, 5.0, 1.0]])   # almost under transmitter 1
    x, C, ok = igps.measure(P, rng)
    assert ok[1]
    az, el, r = igps._angles(P)
    seen = (np.abs(np.tan(igps.fan_tilt) * np.tan(el)) < 0.95) & (r >= igps.min_range)
    assert ok[0] == (seen[0].sum() >= 2)


def test_sensor_pose_events_and_covariance():
    cell = Cell('igps-cal', seed=2, grid_spacing_m=2e-3)
    ev = cell.events('igps')
    poses = [e for e in ev if e.topic == '/igps/sensor_pose']
    recv = [e for e in ev if e.topic == '/igps/receivers']
    assert len(recv) > 100 and len(poses) > 100
    assert {e.payload['frame_id'] for e in ev} == {'igps'}
    ids = set(np.concatenate([e.payload['receiver_id'] for e in recv]).tolist())
    assert ids == {1, 2, 3, 4, 501, 502, 503, 504}   # rig receivers and the 4 monuments
    T_igps_world = invert(cell.T_world['igps'])
    m = []
    for e in poses[::5]:
        d = boxminus(e.payload['T'], T_igps_world @ cell.T_world_ics(e.t_ns))
        m.append(d @ np.linalg.solve(e.payload['covariance'], d))
    assert np.mean(m) == pytest.approx(6.0, rel=0.2)
    t = [e.t_ns for e in ev]
    assert t == sorted(t)


def test_wrong_igps_spec_refused(tmp_path):
    data = yaml.safe_load((config_dir() / 'instruments' / 'igps-7d.yaml').read_text())
    data['transmitter']['fan_tilt_deg'] = 75
    p = tmp_path / 'igps.yaml'
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(FileFormatError,
                       match=r"transmitter.fan_tilt_deg': expected a number <= 60"):
        Igps(str(p), {})
    del data['noise']
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(FileFormatError, match=r"key 'noise'"):
        Igps(str(p), {})
