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


MONUMENTS = np.array([[2, 2, .5], [8, 2, 1.2], [8, 8, .4], [2, 8, 1.5]])


def _static_errors(igps, installations=60, epochs=50, points=10):
    """3D errors of static (``epochs``-averaged) measurements at random check points of the
    10 x 10 x 5 m volume after the best-fit alignment on the 4 monuments (Table 1's set-up),
    over ``installations`` draws of the constant fan errors."""
    from lsmetro_ros.core.registration import rigid_transform
    from lsmetro_ros.core.se3 import transform_points

    e = []
    for k in range(installations):
        rng = np.random.default_rng(k)
        fb = igps.draw_fan_bias(rng)
        P = np.column_stack([rng.uniform(1, 9, points), rng.uniform(1, 9, points),
                             rng.uniform(0.2, 4.8, points)])
        Q = np.vstack([MONUMENTS, P])
        X = np.mean([igps.measure(Q, rng, fan_bias=fb)[0] for _ in range(epochs)], axis=0)
        T = rigid_transform(X[:4], Q[:4])
        e.extend(np.linalg.norm(transform_points(T, X[4:]) - P, axis=1))
    return np.array(e)


def test_static_errors_match_table1(igps):
    e = _static_errors(igps)
    assert e.mean() == pytest.approx(np.mean(TABLE1_3D_UM) * 1e-6, rel=0.15)   # ~47 um
    # the paper's range 16-69 um sits inside the simulated 5-95 % band
    lo, hi = np.percentile(e, [5, 95])
    assert lo < 16e-6 * 1.3 and hi > 69e-6


def test_averaging_does_not_remove_the_constant_part(igps):
    # without the constant fan errors a static measurement would be ~8 um (the white part
    # averaged over 50 epochs): Table 1 is then out of reach
    sig = igps.sigma_sys
    try:
        igps.sigma_sys = 0.0
        e0 = _static_errors(igps, installations=10)
    finally:
        igps.sigma_sys = sig
    assert e0.mean() < 0.3 * np.mean(TABLE1_3D_UM) * 1e-6
    e = _static_errors(igps, installations=10, epochs=50)
    e1 = _static_errors(igps, installations=10, epochs=1)
    assert e.mean() > 0.7 * e1.mean()          # averaging 50 epochs leaves most of it


def test_white_part_covariance(igps):
    rng = np.random.default_rng(5)
    n = 6000  # receivers through the ~10 x 10 x 5 m volume
    P = np.column_stack([rng.uniform(1, 9, n), rng.uniform(1, 9, n), rng.uniform(0.2, 4.8, n)])
    x, C, ok = igps.measure(P, rng)            # no constant part: the covariance is all of it
    assert ok.mean() > 0.99
    d = (x - P)[ok]
    m = np.einsum('ni,nij,nj->n', d, np.linalg.inv(C[ok]), d)
    assert m.mean() == pytest.approx(3.0, rel=0.06)


def test_one_installation_per_seed():
    a = Cell('igps-cal', seed=3, grid_spacing_m=2e-3)
    b = Cell(str(config_dir() / 'verify' / 'scenarios' / 'igps-exp2.yaml'), seed=3,
             grid_spacing_m=2e-3)
    c = Cell('igps-cal', seed=4, grid_spacing_m=2e-3)
    fa = a.igps.fan_bias(a)
    assert np.array_equal(fa, b.igps.fan_bias(b)) and not np.array_equal(fa, c.igps.fan_bias(c))
    assert 0 < np.std(fa) < 20 * a.igps.sigma_sys


def test_two_transmitters_needed(igps):
    # a point below all fans' elevation limit of transmitters 2-4 but seen by 1 only: refused
    rng = np.random.default_rng(0)
    P = np.array([[0.3, 0.3, 0.3], [5.0, 5.0, 1.0]])   # almost under transmitter 1
    _x, _C, ok = igps.measure(P, rng)
    assert ok[1]
    _az, el, r = igps._angles(P)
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

    def mahalanobis(poses):
        m = []
        for e in poses[::5]:
            d = boxminus(e.payload['T'], T_igps_world @ cell.T_world_ics(e.t_ns))
            m.append(d @ np.linalg.solve(e.payload['covariance'], d))
        return np.mean(m)

    # the published covariance is the epoch's white scatter: the constant fan errors of the
    # installation are not in it (they are the same at every epoch)
    assert mahalanobis(poses) > 6.0 * 1.5
    cell = Cell('igps-cal', seed=2, grid_spacing_m=2e-3)
    cell.igps.sigma_sys = 0.0
    poses0 = [e for e in cell.events('igps') if e.topic == '/igps/sensor_pose']
    assert mahalanobis(poses0) == pytest.approx(6.0, rel=0.2)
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
