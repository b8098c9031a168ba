"""Never silently undetermined (issue 10): every estimator refuses a problem that its data
leave undetermined, with PoorlyDetermined naming the direction and the remedy, and the
well-posed problems pass.

The issue's observations, each reproduced here and now refused:
* ``calibrate igps-no-tracker`` on views that all turn about the view axis (74 mm / 25 deg
  off, sigma_z 310 mm, exit 0 on the simulated cell before; the reduced form builds the
  run's dwells directly, the slow one simulates the cell);
* noisy one-axis AX=YB through the API (132 mm off before, or LinAlgError);
* AX=YB on tiny rotations (mm-sized errors before);
* a sphere fit on a 2 deg cap (accepted before).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from lsmetro_ros.core.calib_events import IgpsData, IgpsDwell
from lsmetro_ros.core.calibration import calibrate
from lsmetro_ros.core.handeye import solve_axyb
from lsmetro_ros.core.se3 import boxminus, boxplus, invert, make_transform, pose_from_xi
from lsmetro_ros.core.sphere_fit import fit_sphere
from lsmetro_ros.errors import PoorlyDetermined

# the igps-cal rig (config/scenarios/igps-cal.yaml): receivers in the ICS, board spheres
RECEIVERS = {1: [0.00, 0.09, 0.02], 2: [0.00, 0.09, 0.13], 3: [0.00, -0.09, 0.03],
             4: [0.08, -0.09, 0.12]}
BOARD = {1: [-0.035, -0.030, 0.030], 2: [0.035, -0.030, 0.030], 3: [0.035, 0.030, 0.030],
         4: [-0.035, 0.025, 0.030]}
X_TRUE = pose_from_xi(np.r_[0.03, 0.0, -0.35, np.radians([0.5, -0.3, 1.2])])
T_IGPS_BOARD = pose_from_xi(np.r_[5.5, 5.0, 0.9, 0.0, 0.0, np.radians(20.0)])


def _rot(axis, ang):
    return pose_from_xi(np.r_[0, 0, 0, np.asarray(axis, float) * ang])[:3, :3]


def igps_run(rng, *, one_axis: bool, n: int = 8, sigma_igps=30e-6, sigma_scan=5e-6):
    """An iGPS M-B run's dwells: the scanner 0.3 m above the board looking down, turned
    about the view axis by 45 deg steps, and (unless ``one_axis``) tilted by 15 deg."""
    dwells = []
    down = _rot([1, 0, 0], np.pi)
    for j in range(n):
        R = _rot([0, 0, 1], np.radians(45 * j)) @ down
        if not one_axis:
            R = _rot([1, 0, 0], np.radians(15 * np.cos(j))) @ \
                _rot([0, 1, 0], np.radians(15 * np.sin(1.7 * j))) @ R
        T_b_s = make_transform(R, R @ np.array([0, 0, -0.3]) + [0, 0, 0.03])
        T_i_s = T_IGPS_BOARD @ T_b_s
        T_i_ics = T_i_s @ invert(X_TRUE)
        Ci, Cs = np.eye(3) * sigma_igps ** 2, np.eye(3) * sigma_scan ** 2
        rec = {k: (T_i_ics[:3, :3] @ x + T_i_ics[:3, 3] + rng.normal(0, sigma_igps, 3), Ci)
               for k, x in RECEIVERS.items()}
        T_s_b = invert(T_b_s)
        sph = {k: (T_s_b[:3, :3] @ x + T_s_b[:3, 3] + rng.normal(0, sigma_scan, 3), Cs)
               for k, x in BOARD.items()}
        dwells.append(IgpsDwell(rec, sph, j, rec))
    return IgpsData(dwells, {k: np.array(v) for k, v in BOARD.items()}, 1e-6, 0.0127,
                    {k: np.array(v) for k, v in RECEIVERS.items()}, None, None, None, 4)


def test_igps_no_tracker_one_axis_views_refused():
    data = igps_run(np.random.default_rng(0), one_axis=True)
    with pytest.raises(PoorlyDetermined, match='poorly determined') as ei:
        calibrate('igps-no-tracker', data)
    msg = str(ei.value)
    assert 'along z' in msg or 'about the z axis' in msg, msg
    assert 'tilted about at least two axes' in msg or 'two axes' in msg, msg


def test_igps_no_tracker_one_axis_accepted_result_is_marked_and_was_wrong():
    """With accept_poorly_determined the result comes back marked; it is far off the truth
    (what the refusal protects against)."""
    data = igps_run(np.random.default_rng(0), one_axis=True)
    r = calibrate('igps-no-tracker', data, accept_poorly_determined=True)
    assert r.poorly_determined and 'poorly determined' in r.poorly_determined
    assert r.report['poorly_determined'] == r.poorly_determined
    err = boxminus(r.T_ics_scanner, X_TRUE)
    assert np.linalg.norm(err[:3]) > 1e-3 or np.linalg.norm(err[3:]) > np.radians(0.1)


@pytest.mark.parametrize('method', ['igps-no-tracker', 'lsmetro'])
def test_igps_well_posed_views_not_refused(method):
    data = igps_run(np.random.default_rng(1), one_axis=False)
    r = calibrate(method, data)
    assert r.poorly_determined is None
    err = boxminus(r.T_ics_scanner, X_TRUE)
    assert err @ np.linalg.solve(r.cov, err) < 22.5     # chi2(6) at 0.999


def _pairs_about(rng, angles, n=8):
    X = pose_from_xi(np.r_[rng.normal(0, 0.1, 3), rng.normal(0, 0.5, 3)])
    Y = pose_from_xi(np.r_[rng.normal(0, 2.0, 3), rng.normal(0, 0.5, 3)])
    A = np.array([pose_from_xi(np.r_[rng.normal(size=3), a]) for a in angles(rng, n)])
    B = np.array([invert(Y) @ a @ X for a in A])
    cA = np.diag([5e-5 ** 2] * 3 + [1e-4 ** 2] * 3)
    cB = np.diag([2e-5 ** 2] * 3 + [3e-4 ** 2] * 3)
    An = np.array([boxplus(a, np.linalg.cholesky(cA) @ rng.normal(size=6)) for a in A])
    Bn = np.array([boxplus(b, np.linalg.cholesky(cB) @ rng.normal(size=6)) for b in B])
    return An, Bn, cA, cB, X


def test_axyb_noisy_one_axis_refused_not_linalgerror():
    rng = np.random.default_rng(5)
    An, Bn, cA, cB, X = _pairs_about(
        rng, lambda r, n: [np.array([0, 0, 1.0]) * r.uniform(-2, 2) for _ in range(n)])
    with pytest.raises(PoorlyDetermined, match='poorly determined') as ei:
        solve_axyb(An, Bn, cov_A=cA, cov_B=cB)
    assert 'translation along z' in str(ei.value) and 'two axes' in str(ei.value)
    # the gate is what stops it: without it the estimate is off by far more than its data
    # (or the refinement wanders)
    _ungated_is_bad(An, Bn, cA, cB, X, 5e-3)


def _ungated_is_bad(An, Bn, cA, cB, X, err):
    from lsmetro_ros.errors import ConvergenceError

    try:
        he = solve_axyb(An, Bn, cov_A=cA, cov_B=cB, max_information_condition=np.inf)
    except ConvergenceError:
        return
    assert np.linalg.norm(boxminus(he.X, X)[:3]) > err


def test_axyb_tiny_rotations_refused():
    rng = np.random.default_rng(6)
    An, Bn, cA, cB, X = _pairs_about(
        rng, lambda r, n: [r.normal(size=3) * np.radians(0.1) for _ in range(n)])
    with pytest.raises(PoorlyDetermined, match='poorly determined'):
        solve_axyb(An, Bn, cov_A=cA, cov_B=cB)
    _ungated_is_bad(An, Bn, cA, cB, X, 2e-3)


def test_axyb_well_spread_rotations_pass():
    rng = np.random.default_rng(7)
    An, Bn, cA, cB, X = _pairs_about(rng, lambda r, n: [r.normal(size=3) for _ in range(n)])
    he = solve_axyb(An, Bn, cov_A=cA, cov_B=cB)
    assert np.linalg.norm(boxminus(he.X, X)[:3]) < 5e-4


def _cap(rng, half_deg, n=2000, R=0.0127, sigma=5e-6):
    th = np.radians(half_deg)
    u = rng.uniform(np.cos(th), 1, n)
    ph = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - u ** 2)
    d = np.stack([s * np.cos(ph), s * np.sin(ph), u], 1)
    return np.array([0.01, -0.02, 0.3]) + d * (R + rng.normal(0, sigma, (n, 1)))


@pytest.mark.parametrize('radius', [None, 0.0127])
def test_sphere_fit_on_a_2_degree_cap_refused(radius):
    with pytest.raises(PoorlyDetermined, match=r'poorly determined.*centre') as ei:
        fit_sphere(_cap(np.random.default_rng(0), 2.0), radius=radius, sigma=5e-6)
    assert 'wider part of the sphere' in str(ei.value)
    assert 'cap of 2' in str(ei.value)


@pytest.mark.parametrize('half', [30.0, 60.0, 90.0])
def test_sphere_fit_on_usual_caps_passes(half):
    f = fit_sphere(_cap(np.random.default_rng(1), half), sigma=5e-6)
    assert np.linalg.norm(f.centre - [0.01, -0.02, 0.3]) < 2e-5


def test_cli_refuses_and_writes_nothing_unless_accepted(tmp_path, monkeypatch, capsys):
    """``lsmetro calibrate igps-no-tracker`` on one-axis views: exit 1, one error line, no
    file; with --accept-poorly-determined the file carries ``poorly_determined``."""
    import lsmetro_ros.pipeline.calibrate as cc
    from lsmetro_ros.cli import main
    from lsmetro_ros.io.fileio import load_yaml

    data = igps_run(np.random.default_rng(0), one_axis=True)
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    monkeypatch.setattr(cc, 'load_certificates', lambda *a, **k: ({}, 'the test'))
    monkeypatch.setattr(cc, 'read_events', lambda b: [])
    monkeypatch.setattr(cc, 'run_data', lambda *a, **k: data)
    out = tmp_path / 'calib.yaml'
    rep = tmp_path / 'calib.json'
    args = ['calibrate', 'igps-no-tracker', str(bag), '--out', str(out), '--report', str(rep),
            '--quiet']
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: ') and 'poorly determined' in err[0]
    assert not out.exists() and not rep.exists()
    assert main(args + ['--accept-poorly-determined']) == 0
    assert 'warning: writing a poorly determined calibration' in capsys.readouterr().err
    cal = load_yaml(out)
    assert 'poorly determined' in cal['poorly_determined']
    assert 'poorly determined' in json.loads(rep.read_text())['poorly_determined']


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_igps_no_tracker_one_axis_simulated_cell(tmp_path):
    """The issue's reproduction on the simulated igps-cal cell with the M-B views turned
    about the view axis only (about a minute)."""
    import yaml

    from lsmetro_ros.core.calibration import igps_data_from_events
    from lsmetro_ros.sim.cell import Cell
    from lsmetro_ros.sim.scenario import load_scenario

    d = yaml.safe_load(load_scenario('igps-cal').path.read_text())
    vps = d['plan']['agv_stations'][0]['viewpoints']
    k = 0
    for v in vps:
        if v['name'].startswith('mb'):
            a = np.radians(40 * k)
            v['direction'], v['up'] = [0, 0, 1], [float(np.cos(a)), float(np.sin(a)), 0.0]
            k += 1
    p = tmp_path / 'igps-cal-oneaxis.yaml'
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    cell = Cell(str(p), seed=0, max_points=15000)
    data = igps_data_from_events(cell.events(), cell.certificates())
    with pytest.raises(PoorlyDetermined, match='poorly determined'):
        calibrate('igps-no-tracker', data)
    assert calibrate('igps-tracker', data).poorly_determined is None


def _network_with_collinear_station(offset=0.0):
    """make_network's field, but tracker_3 sees only 3 GCPs on one line (``offset`` m off
    it for the middle one)."""
    import lsmetro_ros.core.network as nw
    from lsmetro_ros.core.network_synth import make_network

    net = make_network(seed=0)
    T, X = net.T_world_tracker, net.X_world.copy()
    u = np.array([0.6, 0.8, 0.0])
    X[1] = X[0] + 0.5 * u + offset * np.array([0.0, 0.0, 1.0])
    X[2] = X[0] + 1.0 * u
    rng = np.random.default_rng(0)
    st, gc = [], []
    for k in range(T.shape[0]):
        idx = np.arange(3) if k == 2 else np.arange(len(X))
        st.append(np.full(idx.size, k))
        gc.append(idx)
    st, gc = np.concatenate(st), np.concatenate(gc)
    p = np.einsum('mji,mj->mi', T[st, :3, :3], X[gc] - T[st, :3, 3])
    rae = nw.spherical_from_cartesian(p)
    sigma = np.tile([1e-5, 1e-5, 1e-5], (st.size, 1))
    obs = nw.TrackerObservations(st, gc, rae + rng.normal(size=rae.shape) * sigma, sigma)
    return nw, obs, T, X


def test_network_station_on_collinear_gcps_refused():
    nw, obs, T, X = _network_with_collinear_station()
    with pytest.raises(PoorlyDetermined, match='poorly determined') as ei:
        nw.adjust_bundle(obs, nw.Bars.empty(), T, X, snooping=False)
    msg = str(ei.value)
    assert 'tracker_3' in msg or 'unobservable' in msg, msg


def test_network_well_spread_station_passes():
    nw, obs, T, X = _network_with_collinear_station(offset=0.3)
    r = nw.adjust_bundle(obs, nw.Bars.empty(), T, X, snooping=False)
    assert np.all(np.isfinite(r.cov_station))


def _nearly_collinear(rng, off):
    s = np.linspace(0, 1.0, 6)
    pl = np.c_[s, off * np.cos(7 * s), off * np.sin(5 * s)]
    R = pose_from_xi(np.r_[0, 0, 0, 0.3, -0.2, 0.5])
    pw = pl @ R[:3, :3].T + [1.0, 2.0, 3.0] + rng.normal(0, 1e-5, pl.shape)
    return pl, pw


def test_similarity_and_registration_on_nearly_collinear_points_refused():
    from lsmetro_ros.core.registration import weighted_rigid
    from lsmetro_ros.core.similarity import chen_similarity

    pl, pw = _nearly_collinear(np.random.default_rng(0), 1e-4)
    with pytest.raises(PoorlyDetermined, match='poorly determined: rotation about the x'):
        chen_similarity(pl, pw, start='umeyama')
    with pytest.raises(PoorlyDetermined, match='poorly determined: rotation about the x'):
        weighted_rigid(pl, pw, cov_a=np.eye(3) * 1e-10)
    pl, pw = _nearly_collinear(np.random.default_rng(0), 0.1)
    assert abs(chen_similarity(pl, pw, start='umeyama').scale - 1) < 1e-3
    assert weighted_rigid(pl, pw, cov_a=np.eye(3) * 1e-10).variance_factor > 0
