"""The iGPS paper (Han et al., Sensors 2024) reproduced: Experiment I and what needs more.

Experiment I on ``igps-cal`` (per seed):

* **Table 1 (alignment)**: the tracker measures the 4 monuments (3 repeats), the iGPS
  measures their receivers at every epoch; the iGPS frame is aligned to the tracker's from
  the time-averaged monument positions - paper's method: unweighted best fit (Umeyama);
  lsmetro: covariance-weighted rigid registration (errors in both, core/registration.py).
  The alignment error of a measurement is ``|T_tracker_igps p_igps - p_tracker|`` for a
  single-epoch iGPS measurement (10 epochs per monument), as Table 1's 3D column.  The
  paper's Table 1 is of static measurements at 10 other positions; the instrument model
  (config/instruments/igps-7d.yaml) is set so that static measurements at check points
  match it (test/test_sim_igps.py); these single epochs at the fitted monuments add the
  white part and lose the part the fit absorbs.
* **Table 2 (calibration error, eq. 13)**: as §5.1 does it, on a verification run after the
  calibration (the board "at several different positions in the measurement space"): the
  seed's ``igps-exp2`` run (the same iGPS installation, the board at 5.5 m and 12.6 m, every
  sphere probed by the tracker's SMR, eq. 4), each sphere centre from every scan mapped by
  ``T_tracker_igps @ T_igps_ics(t) @ T_ics_scanner`` against its probed centre; max / mean /
  std.  The M-A / M-B / lsmetro calibrations come from core/calibration.calibrate_igps on
  the seed's ``igps-cal`` run (never from the verification data); every method is
  evaluated the same way (best-fit alignment of the verification run, the i5IS epochs of
  the resting robot fused).  The chain floor rows use the true ``T_ics_scanner``.

Experiments II-III (Tables 3-6) run on the same ``config/verify/scenarios/igps-exp2.yaml``:
the board at 5.5 m and 12.6 m from the tracker on one line, every sphere probed by the SMR (the
LT reference), the board scanned twice at each position (Experiment II: the 16 distances
A-A' ... D-D', unit minus LT) and sphere A from 4 postures at each (Experiment III: 16
posture combinations), with the M-A / M-B / lsmetro calibrations of the seed's igps-cal
run and the chain floor with the true ``T_ics_scanner``.  Table 7 compares the paper's own
numbers with other methods; our rows for it are the Experiment I-III numbers above.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from lsmetro_ros.core import verify as vf
from lsmetro_ros.core.se3 import transform_points
from lsmetro_ros.errors import DegenerateError
from lsmetro_ros.io import topics as tp
from lsmetro_ros.verify import common as cm

PAPER = 'iGPS'
TABLE1 = {'mean': 0.04654, 'max': 0.06877}           # 3D column of Table 1, mm
TABLE2 = {'M-A': (0.0798, 0.0708, 0.0065), 'M-B': (0.1300, 0.1140, 0.0093)}   # max avg std
TABLE4 = {'M-A': (0.1455, 0.1189, 0.0184), 'M-B': (0.2071, 0.1826, 0.0196)}
TABLE6 = {'M-A': (0.1476, 0.1216, 0.0167), 'M-B': (0.1959, 0.1657, 0.0212)}
KIND_MONUMENT, KIND_SPHERE = 4, 3
EXP2_SCENARIO = str(cm.CONFIG_DIR / 'scenarios' / 'igps-exp2.yaml')


def _rows_by(events, topic):
    return [(e.t_ns, e.payload) for e in events if e.topic == topic]


def _tracker_targets(events, kind):
    rows = cm.tracker_rows(events)
    m = rows['kind'] == kind
    out: dict[int, list] = {}
    for k in np.flatnonzero(m):
        C = np.array([[rows['cov_xx'][k], rows['cov_xy'][k], rows['cov_xz'][k]],
                      [rows['cov_xy'][k], rows['cov_yy'][k], rows['cov_yz'][k]],
                      [rows['cov_xz'][k], rows['cov_yz'][k], rows['cov_zz'][k]]])
        out.setdefault(int(rows['target_id'][k]), []).append(
            (np.array([rows['x'][k], rows['y'][k], rows['z'][k]]), C))
    return out


def _receiver_series(events, ids):
    """``{receiver id: (times (M,), xyz (M, 3), cov (M, 3, 3))}`` of the iGPS epochs."""
    out: dict[int, list] = {i: [] for i in ids}
    for t, p in _rows_by(events, tp.IGPS_RECEIVERS):
        for k, rid in enumerate(np.asarray(p['receiver_id'])):
            if int(rid) in out:
                C = np.array([[p['cov_xx'][k], p['cov_xy'][k], p['cov_xz'][k]],
                              [p['cov_xy'][k], p['cov_yy'][k], p['cov_yz'][k]],
                              [p['cov_xz'][k], p['cov_yz'][k], p['cov_zz'][k]]])
                out[int(rid)].append((t, np.array([p['x'][k], p['y'][k], p['z'][k]]), C))
    return {i: (np.array([a[0] for a in v]), np.array([a[1] for a in v]),
                np.array([a[2] for a in v])) for i, v in out.items() if v}


def alignment(events, *, epochs_per_point: int = 10) -> dict[str, Any]:
    """Table 1: align igps -> tracker on the monuments; per-measurement alignment errors."""
    from lsmetro_ros.core.fusion import fuse_points
    from lsmetro_ros.core.registration import rigid_transform, weighted_rigid

    trk = _tracker_targets(events, KIND_MONUMENT)
    ser = _receiver_series(events, trk)
    ids = sorted(set(trk) & set(ser))
    if len(ids) < 3:
        raise DegenerateError(f'{len(ids)} monuments seen by both the tracker and the iGPS (< 3)')
    pt = {i: fuse_points(np.array([x for x, _ in trk[i]]), np.array([c for _, c in trk[i]]))
          for i in ids}
    pg = {i: fuse_points(ser[i][1], ser[i][2]) for i in ids}
    A = np.array([pt[i][0] for i in ids])
    B = np.array([pg[i][0] for i in ids])
    out = {}
    for method in ('paper', 'lsmetro'):
        if method == 'paper':
            T = rigid_transform(B, A)
            cov_T = None
        else:
            r = weighted_rigid(B, A, cov_b=np.array([pg[i][1] for i in ids]),
                               cov_a=np.array([pt[i][1] for i in ids]))
            T, cov_T = r.T_a_b, r.cov
        # the fused monuments carry the white scatter only; the misfit of the alignment
        # shows the iGPS's static (constant) error per axis, which every point also has
        res = transform_points(T, B) - A
        s2_static = float(np.sum(res ** 2) / max(3 * len(ids) - 6, 1))
        e3, sig = [], []
        for i in ids:
            t, x, C = ser[i]
            pick = np.linspace(0, len(t) - 1, min(epochs_per_point, len(t))).astype(int)
            d = transform_points(T, x[pick]) - pt[i][0]
            e3.extend(np.linalg.norm(d, axis=1))
            R = T[:3, :3]
            for k in pick:
                S = R @ C[k] @ R.T + pt[i][1] + np.eye(3) * s2_static
                if cov_T is not None:
                    from lsmetro_ros.core.se3 import point_covariance_from_pose
                    S = S + point_covariance_from_pose(T, cov_T, x[k][None])[0]
                sig.append(np.sqrt(np.trace(S)))
        out[method] = {'e3d': np.array(e3), 'sigma3d': np.array(sig), 'T_tracker_igps': T}
    return out


def _fit_cloud(payload, radius: float, sigma) -> list:
    """The spheres of ``radius`` (known) fitted in one /scanner/points payload ([] if none)."""
    from lsmetro_ros.core.sphere_fit import fit_spheres
    from lsmetro_ros.verify.centres import _cloud_xyz

    try:
        return fit_spheres(_cloud_xyz(payload), nominal_radius=radius, known_radius=True,
                           sigma=sigma)
    except DegenerateError:
        return []


def sphere_errors(cell, events, *, T_tracker_igps, T_ics_scanner, sphere_id: int = 601,
                  sigma: float | None = 1.0e-5, max_gap_ns: int = 200_000_000,
                  pose_mode: str = 'nearest'):
    """Table 2 (eq. 13): probed centre vs the centre from each scan through the iGPS chain.

    pose_mode ``nearest``: the i5IS sensor pose of the epoch nearest the scan; ``dwell``: the
    covariance-weighted fusion of every epoch while the robot rested (lsmetro).
    Returns the (K,) 3D errors (m) of the scans that saw ``sphere_id``.
    """
    from lsmetro_ros.core.sphere_fit import fit_probed_sphere
    from lsmetro_ros.verify import centres as ce

    cert = cell.certificates()
    board = next(a for a in cert['artifacts'].values()
                 if str(sphere_id) in {str(k) for k in a.get('radii', {})})
    radius = float({str(k): v for k, v in board['radii'].items()}[str(sphere_id)])
    probes = _tracker_targets(events, KIND_SPHERE).get(sphere_id, [])
    if len(probes) < 4:
        raise DegenerateError(f'sphere {sphere_id}: {len(probes)} probe points (< 4)')
    smr_r = cell.scenario.plan['survey'][-1].get('smr_radius', 0.00635)
    c_trk = fit_probed_sphere(np.array([x for x, _ in probes]), sphere_radius=radius,
                              probe_radius=smr_r).centre
    poses = _rows_by(events, tp.IGPS_SENSOR_POSE)
    pt = np.array([t for t, _ in poses])
    errs = []
    for t, p in _rows_by(events, tp.SCANNER_POINTS):
        k = int(np.argmin(np.abs(pt - t))) if len(pt) else -1
        if k < 0 or abs(pt[k] - t) > max_gap_ns:
            continue
        fits = _fit_cloud(p, radius, sigma)
        if not fits:
            continue
        T_ig_ics = np.asarray(poses[k][1]['T'])
        if pose_mode == 'dwell':
            rest = [(a, b) for a, b in ce._rest_intervals(
                [(e.t_ns, e.topic, e.payload) for e in events]) if a <= t < b]
            if rest:
                a, b = rest[0]
                sel = [q for tq, q in poses if a <= tq < b]
                if len(sel) > 1:
                    T_ig_ics, _ = ce.fuse_poses([np.asarray(q['T']) for q in sel],
                                                [np.asarray(q['covariance']) for q in sel])
        T = T_tracker_igps @ T_ig_ics @ T_ics_scanner
        cw = [transform_points(T, f.centre[None])[0] for f in fits]
        d = [np.linalg.norm(x - c_trk) for x in cw]
        if d and min(d) < 0.01:
            errs.append(min(d))
    return np.array(errs)


def _sensor_pose_at(events, poses, t, pose_mode, max_gap_ns, rest):
    pt = np.array([tq for tq, _ in poses])
    k = int(np.argmin(np.abs(pt - t))) if len(pt) else -1
    if k < 0 or abs(pt[k] - t) > max_gap_ns:
        return None
    T = np.asarray(poses[k][1]['T'])
    if pose_mode == 'dwell':
        from lsmetro_ros.verify import centres as ce
        iv = [(a, b) for a, b in rest if a <= t < b]
        if iv:
            a, b = iv[0]
            sel = [q for tq, q in poses if a <= tq < b]
            if len(sel) > 1:
                T, _ = ce.fuse_poses([np.asarray(q['T']) for q in sel],
                                     [np.asarray(q['covariance']) for q in sel])
    return T


def unit_observations(events, *, radius: float, pose_mode: str = 'nearest',
                      sigma: float | None = 1.0e-5, max_gap_ns: int = 200_000_000
                      ) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """What the integrated unit measures, before any calibration is applied:
    ``[(viewpoint, T_igps_ics (4, 4), centre in the scanner frame (3,) m), ...]`` for every
    sphere of every scan (the sphere fits are the costly part: done once per run)."""
    return unit_observations_modes(events, radius=radius, pose_modes=(pose_mode,),
                                   sigma=sigma, max_gap_ns=max_gap_ns)[pose_mode]


def unit_observations_modes(events, *, radius: float, pose_modes=('nearest', 'dwell'),
                            sigma: float | None = 1.0e-5, max_gap_ns: int = 200_000_000
                            ) -> dict[str, list]:
    """:func:`unit_observations` for several pose modes from one pass of sphere fits."""
    from lsmetro_ros.verify import centres as ce

    evs = [(e.t_ns, e.topic, e.payload) for e in events]
    rest = ce._rest_intervals(evs)
    poses = [(t, p) for t, topic, p in evs if topic == tp.IGPS_SENSOR_POSE]
    info = {p['scan_id']: p for t, topic, p in evs if topic == tp.SCANNER_INFO}
    out: dict[str, list] = {m: [] for m in pose_modes}
    for t, topic, p in evs:
        if topic != tp.SCANNER_POINTS:
            continue
        T_ig = {m: _sensor_pose_at(events, poses, t, m, max_gap_ns, rest) for m in pose_modes}
        if any(T is None for T in T_ig.values()):
            continue
        fits = _fit_cloud(p, radius, sigma)
        if not fits:
            continue
        vp = str(info.get(p.get('scan_id'), {}).get('viewpoint', ''))
        for m in pose_modes:
            out[m].extend((vp, T_ig[m], f.centre) for f in fits)
    return out


def unit_centres(events, *, T_tracker_igps, T_ics_scanner, radius: float,
                 pose_mode: str = 'nearest', sigma: float | None = 1.0e-5,
                 max_gap_ns: int = 200_000_000, obs=None) -> list[tuple[str, np.ndarray]]:
    """Sphere centres measured by the integrated unit, in the tracker frame:
    ``[(viewpoint, centre (3,) m), ...]`` for every sphere of every scan (``obs``: the
    :func:`unit_observations` of ``events``, computed here when None)."""
    if obs is None:
        obs = unit_observations(events, radius=radius, pose_mode=pose_mode, sigma=sigma,
                                max_gap_ns=max_gap_ns)
    return [(vp, transform_points(T_tracker_igps @ T_ig @ T_ics_scanner, c[None])[0])
            for vp, T_ig, c in obs]


def experiment_1(cell, events, *, T_tracker_igps, T_ics_scanner, pose_mode='dwell',
                 gate_m: float = 0.01, obs=None, lt=None) -> np.ndarray:
    """Experiment I (§5.1, eq. 13, Table 2) on a verification run: the calibration board at
    positions other than where it was calibrated, each standard sphere's centre by the
    tracker (SMR probe, eq. 4) against its centre from every scan of the unit mapped with
    ``T_tracker_igps @ T_igps_ics(t) @ T_ics_scanner``; the (K,) 3D errors (m)."""
    lt = probed_centres(cell, events) if lt is None else lt
    ids = sorted(lt)
    L = np.array([lt[i] for i in ids])
    if obs is None:
        obs = unit_observations(events, radius=0.0127, pose_mode=pose_mode)
    errs = []
    for _, c in unit_centres(events, T_tracker_igps=T_tracker_igps,
                             T_ics_scanner=T_ics_scanner, radius=0.0127, obs=obs):
        d = np.linalg.norm(L - c, axis=1)
        if d.min() <= gate_m:
            errs.append(float(d.min()))
    return np.array(errs)


def probed_centres(cell, events) -> dict[int, np.ndarray]:
    """The tracker's SMR-probed sphere centres (iGPS eq. 4), tracker frame (m)."""
    from lsmetro_ros.core.sphere_fit import fit_probed_sphere

    probes = _tracker_targets(events, KIND_SPHERE)
    radii = {}
    for a in cell.certificates()['artifacts'].values():
        radii.update({int(k): float(v) for k, v in a.get('radii', {}).items()})
    smr = [it.get('smr_radius') for it in cell.scenario.plan['survey'] if it.get('probe')]
    smr_r = float(smr[0]) if smr else 0.00635
    return {i: fit_probed_sphere(np.array([x for x, _ in pts]), sphere_radius=radii[i],
                                 probe_radius=smr_r).centre
            for i, pts in probes.items() if len(pts) >= 4 and i in radii}


def experiments_2_3(cell, events, *, T_tracker_igps, T_ics_scanner, pose_mode='nearest',
                    gate_m: float = 0.01, obs=None, lt=None) -> dict[str, np.ndarray]:
    """Experiment II (board: 16 distances A-A' ... D-D', unit - LT) and III (sphere A from
    postures E-H at I and E'-H' at II: 16 distances, unit - LT); errors in m."""
    lt = probed_centres(cell, events) if lt is None else lt
    ids = sorted(lt)
    first = [i for i in ids if i < 700]
    second = [i for i in ids if i >= 700]
    radius = 0.0127
    uc = unit_centres(events, T_tracker_igps=T_tracker_igps, T_ics_scanner=T_ics_scanner,
                      radius=radius, pose_mode=pose_mode, obs=obs)
    board: dict[int, list] = {}
    posture: dict[tuple[str, int], np.ndarray] = {}
    L = np.array([lt[i] for i in ids])
    for vp, c in uc:
        d = np.linalg.norm(L - c, axis=1)
        j = int(np.argmin(d))
        if d[j] > gate_m:
            continue
        sid = ids[j]
        name = vp.split('/')[-1]
        if name.startswith('b'):
            board.setdefault(sid, []).append(c)
        else:
            posture[(name, sid)] = c
    e2 = [np.linalg.norm(np.mean(board[a], axis=0) - np.mean(board[b], axis=0))
          - np.linalg.norm(lt[a] - lt[b]) for a in first for b in second
          if a in board and b in board]
    pa = sorted(k for k in posture if k[1] == min(first))
    pb = sorted(k for k in posture if k[1] == min(second))
    ref = np.linalg.norm(lt[min(first)] - lt[min(second)]) if first and second else 0.0
    e3 = [np.linalg.norm(posture[a] - posture[b]) - ref for a in pa for b in pb]
    return {'exp2': np.array(e2), 'exp3': np.array(e3)}


IGPS_METHODS = {'M-A': 'igps-tracker', 'M-B': 'igps-no-tracker', 'lsmetro': 'lsmetro'}


def igps_calibrations(cell, events) -> tuple[dict, list[str]]:
    """``{'M-A' | 'M-B' | 'lsmetro': (T_ics_scanner, report)}`` from core/calibration.py's
    iGPS methods on an ``igps-cal`` run, or ``({}, [reason])`` while they are missing."""
    from lsmetro_ros.core import calibration as ca
    from lsmetro_ros.errors import LsmetroError

    make = getattr(ca, 'igps_data_from_events', None)
    if make is None:
        return {}, ['not available: iGPS calibration methods igps-tracker (M-A) / '
                    'igps-no-tracker (M-B) (core/calibration.igps_data_from_events)']
    try:
        data = make(events, cell.certificates())
    except (LsmetroError, TypeError) as e:
        return {}, [f'not available: iGPS calibration data: {e}']
    out, notes = {}, []
    truth = cell.truth()
    for lab, m in IGPS_METHODS.items():
        try:
            r = ca.calibrate(m, data, truth=truth)
            out[lab] = (np.asarray(r.T_ics_scanner), dict(r.report))
        except LsmetroError as e:
            notes.append(f'not available: calibration {m}: {e}')
    return out, notes


def run_seed(seed: int, cfg: dict, *, quick: bool = False, noise_scale: float = 1.0,
             exp23: bool = True, say=None) -> dict[str, Any]:
    """One seed of the iGPS paper's experiments (alignment, calibrations, Experiments II-III)."""
    from lsmetro_ros.sim.cell import Cell

    say = say or (lambda m: None)
    c = cfg.get('igps', {})
    grid = c.get('grid_spacing_m_quick' if quick else 'grid_spacing_m')
    scen = cm.reduced_scenario('igps-cal', viewpoints=2) if quick else 'igps-cal'
    cell = Cell(scen, seed=seed, grid_spacing_m=grid, tracker_noise_scale=noise_scale)
    events = cell.events()
    al = alignment(events, epochs_per_point=int(c.get('epochs_per_point', 10)))
    say(f'seed {seed}: alignment mean 3D {np.mean(al["lsmetro"]["e3d"]) * 1e3:.4f} mm')
    out = {'seed': seed, 'alignment': al, 'notes': []}
    cals, notes = igps_calibrations(cell, events)
    out['notes'] += notes
    out['calibrations'] = {k: v[1] for k, v in cals.items()}
    if not exp23:  # the chain floor on the calibration run itself (no verification run)
        out['sphere_floor'] = sphere_errors(
            cell, events, T_tracker_igps=al['lsmetro']['T_tracker_igps'],
            T_ics_scanner=cell.true_calibration().T_ics_scanner, pose_mode='dwell')
    if exp23:
        say(f'seed {seed}: Experiments I-III on the verification run (board at 5-6 m and '
            f'12-14 m)')
        sc2 = cm.reduced_scenario(EXP2_SCENARIO, viewpoints=3) if quick else EXP2_SCENARIO
        c2 = Cell(sc2, seed=seed, grid_spacing_m=grid, tracker_noise_scale=noise_scale)
        out.update(verification_run(c2, {k: v[0] for k, v in cals.items()},
                                    epochs_per_point=int(c.get('epochs_per_point', 10))))
        out['sphere_floor'] = out['exp1_floor_lsmetro']
    return out


def verification_run(c2, cals: dict, *, epochs_per_point: int = 10) -> dict[str, Any]:
    """Experiments I-III on a verification cell (``igps-exp2``, the seed of the calibration
    run: the same iGPS installation) for the calibrations ``{label: T_ics_scanner}``.

    Every calibration is evaluated the same way: the tracker-iGPS alignment of the
    verification run by the paper's best fit, the i5IS epochs of the resting robot fused.
    Keys ``exp1_cal_<label>`` (Table 2), ``exp23_cal_<label>`` (Tables 4, 6), and the floors
    with the true ``T_ics_scanner`` (``exp1_floor_paper`` / ``exp23_paper``: one i5IS epoch
    per scan, ``..._lsmetro``: fused epochs, weighted alignment).
    """
    ev2 = c2.events()
    al2 = alignment(ev2, epochs_per_point=epochs_per_point)
    T_true2 = c2.true_calibration().T_ics_scanner
    lt = probed_centres(c2, ev2)
    obs = unit_observations_modes(ev2, radius=0.0127, pose_modes=('nearest', 'dwell'))
    out: dict[str, Any] = {'alignment_verification': al2}
    for mode, lab in (('nearest', 'paper'), ('dwell', 'lsmetro')):
        kw = dict(T_tracker_igps=al2[lab]['T_tracker_igps'], T_ics_scanner=T_true2,
                  obs=obs[mode], lt=lt)
        out[f'exp23_{lab}'] = experiments_2_3(c2, ev2, **kw)
        out[f'exp1_floor_{lab}'] = experiment_1(c2, ev2, **kw)
    for lab, T_cal in cals.items():
        kw = dict(T_tracker_igps=al2['paper']['T_tracker_igps'], T_ics_scanner=T_cal,
                  obs=obs['dwell'], lt=lt)
        out[f'exp23_cal_{lab}'] = experiments_2_3(c2, ev2, **kw)
        out[f'exp1_cal_{lab}'] = experiment_1(c2, ev2, **kw)
    return out


def heldout_calibration_errors(seed: int, cals: dict, *, grid_spacing_m=None,
                               max_points=None) -> dict[str, dict]:
    """The iGPS paper's calibration error (§5.1, eq. 13) of the calibrations ``{method:
    T_ics_scanner}`` of seed ``seed``'s ``igps-cal`` run, measured as the paper does on data
    the calibration has not seen: the seed's verification run (``igps-exp2``, the same iGPS
    installation, the board at two other places, every sphere probed by the tracker), one
    definition for every method (best-fit alignment, fused i5IS epochs).  ``{method: {'mean',
    'max', 'n'} (mm)}`` and ``'true'`` for the true ``T_ics_scanner`` (the chain's floor)."""
    from lsmetro_ros.sim.cell import Cell

    c2 = Cell(EXP2_SCENARIO, seed=int(seed), grid_spacing_m=grid_spacing_m,
              max_points=max_points)
    ev2 = c2.events()
    T_trk_igps = alignment(ev2)['paper']['T_tracker_igps']
    lt = probed_centres(c2, ev2)
    obs = unit_observations(ev2, radius=0.0127, pose_mode='dwell')
    out = {}
    for m, T in {**cals, 'true': c2.true_calibration().T_ics_scanner}.items():
        e = experiment_1(c2, ev2, T_tracker_igps=T_trk_igps, T_ics_scanner=T, obs=obs, lt=lt)
        out[m] = {'mean': float(e.mean()) * 1e3 if e.size else float('nan'),
                  'max': float(e.max()) * 1e3 if e.size else float('nan'), 'n': int(e.size),
                  'evaluation': 'held out: igps-exp2 verification run (iGPS §5.1)'}
    return out


def rows_from_runs(runs) -> list[cm.Row]:
    """The iGPS report's rows (Tables 1, 2, 4, 6, 7) from the seeds' runs."""
    rows = []
    n = len(runs)
    for stat in ('mean', 'max'):
        vals = {}
        for m in ('paper', 'lsmetro'):
            f = np.mean if stat == 'mean' else np.max
            vals[m] = cm.seed_stats([f(r['alignment'][m]['e3d']) * 1e3 for r in runs])
        crlb = cm.seed_stats([np.mean(r['alignment']['lsmetro']['sigma3d']) * 1e3
                              for r in runs])['mean'] if stat == 'mean' else None
        rows.append(cm.Row(PAPER, f'Table 1 alignment error 3D, {stat}', TABLE1[stat],
                           vals['paper']['mean'], vals['lsmetro']['mean'], crlb,
                           note='CRLB column: mean predicted 3D sigma' if crlb else '',
                           detail={'seeds': n}))
    floor = np.concatenate([r.get('exp1_floor_lsmetro', np.zeros(0)) for r in runs])
    floor_p = np.concatenate([r.get('exp1_floor_paper', np.zeros(0)) for r in runs])
    for table, ref, what in (('Table 2 (Experiment I)', TABLE2, ''),
                             ('Table 4 (Experiment II)', TABLE4, ''),
                             ('Table 6 (Experiment III)', TABLE6, '')):
        key = {'Table 2 (Experiment I)': None, 'Table 4 (Experiment II)': 'exp2',
               'Table 6 (Experiment III)': 'exp3'}[table]

        def errs(lab, key=key):
            if key is None:
                parts = [r.get(f'exp1_cal_{lab}') for r in runs]
            else:
                parts = [r.get(f'exp23_cal_{lab}', {}).get(key) for r in runs]
            if any(p is None for p in parts):
                return None
            e = np.concatenate(parts)
            return vf.error_statistics(e) if e.size else None

        ls = errs('lsmetro')
        for meth, (mx, avg, sd) in ref.items():
            st = errs(meth)
            for stat, pv in (('max', mx), ('avg', avg), ('std', sd)):
                if st is None:
                    why = sorted({x.removeprefix('not available: ') for r in runs
                                  for x in r['notes']}) or ['M-A / M-B calibrations']
                    rows.append(cm.missing(PAPER, f'{table} {meth} error {stat}', pv,
                                           '; '.join(why) + what))
                    continue
                rows.append(cm.Row(PAPER, f'{table} {meth} error {stat}', pv,
                                   st[stat] * 1e3, None if ls is None else ls[stat] * 1e3,
                                   None, note='held out: the calibrations of the seed\'s '
                                              'igps-cal run evaluated on its verification '
                                              'run (igps-exp2: board at 5.5 m and 12.6 m, '
                                              'every sphere probed); paper column: M-A / '
                                              'M-B, lsmetro column: lsmetro; for all: '
                                              'best-fit alignment, i5IS epochs of the '
                                              'resting robot fused',
                                   detail={'n': st['n']}))
    if floor.size and floor_p.size:
        st, sp = vf.error_statistics(floor), vf.error_statistics(floor_p)
        for stat in ('max', 'avg', 'std'):
            rows.append(cm.Row(PAPER, f'Table 2 chain floor (true T_ics_scanner) error {stat}',
                               None, sp[stat] * 1e3, st[stat] * 1e3, None,
                               note='not a paper method: the iGPS + scan chain with the true '
                                    'calibration on the verification run (the best any '
                                    'calibration can give); paper column: one iGPS epoch '
                                    'per scan, best-fit alignment; lsmetro: epochs of the '
                                    'resting robot fused, weighted alignment',
                               detail={'n': st['n'], 'seeds': n}))
    for key, table in (('exp2', 'Table 4 (Experiment II)'), ('exp3', 'Table 6 (Experiment III)')):
        if not all(f'exp23_{lab}' in r for r in runs for lab in ('paper', 'lsmetro')):
            continue
        ep = np.concatenate([r['exp23_paper'][key] for r in runs])
        el = np.concatenate([r['exp23_lsmetro'][key] for r in runs])
        if not (ep.size and el.size):
            continue
        sp, sl = vf.error_statistics(ep), vf.error_statistics(el)
        for stat in ('max', 'avg', 'std'):
            rows.append(cm.Row(PAPER, f'{table} chain floor (true T_ics_scanner) error {stat}',
                               None, sp[stat] * 1e3, sl[stat] * 1e3, None,
                               note='not a paper method: true calibration; board at 5.5 m and '
                                    '12.6 m (config/verify/scenarios/igps-exp2.yaml); paper '
                                    'column: one iGPS epoch per scan, lsmetro: fused epochs',
                               detail={'n': sl['n'], 'seeds': n}))
    by = {r.metric: r for r in rows}
    for exp, table in (('I', 'Table 2 (Experiment I)'), ('II', 'Table 4 (Experiment II)'),
                       ('III', 'Table 6 (Experiment III)')):
        for meth in ('M-A', 'M-B'):
            for stat, col in (('max', 'Max Error'), ('avg', 'Average Error'),
                              ('std', 'Standard Deviation')):
                src = by[f'{table} {meth} error {stat}']
                metric = f'Table 7 {meth} Experiment {exp} {col}'
                if src.paper_method is None:
                    rows.append(cm.missing(PAPER, metric, src.paper_value,
                                           f'the {table} row ({src.note})'))
                else:
                    rows.append(cm.Row(PAPER, metric, src.paper_value, src.paper_method,
                                       src.lsmetro, None, note=f'= {table} row'))
    return rows


def reproduce(out_dir, *, seeds: int = 3, quick: bool = False, config: str = 'igps',
              first_seed: int = 1, noise_scale: float = 1.0, say=None,
              force: bool = False):
    """Run the iGPS paper's experiments over ``seeds`` seeds; the report into ``out_dir``."""
    from lsmetro_ros.report import figures as fg
    from lsmetro_ros.report.writer import write_report

    cfg = cm.load_config(config)
    runs = [run_seed(s, cfg, quick=quick, noise_scale=noise_scale, say=say)
            for s in range(first_seed, first_seed + seeds)]
    rows = rows_from_runs(runs)

    def figures(d):
        z = {m: np.concatenate([r['alignment'][m]['e3d'] / r['alignment']['lsmetro']['sigma3d']
                                for r in runs]) for m in ('paper', 'lsmetro')}
        fg.normalised_histogram(d / 'alignment.png', z,
                                title='iGPS-tracker alignment: 3D error / predicted 3D sigma')
        return [('alignment.png', 'Table 1: alignment errors normalised by the predicted '
                 '3D sigma (a chi distribution with 3 dof is expected, mean 1.6)')]

    write_report(out_dir, title='iGPS paper reproduced in simulation', rows=rows,
                 sections=[('Procedure', __doc__.split('\n\n', 1)[1])], figures=figures,
                 method='lsmetro reproduce igps', command=cm.REPRODUCE_COMMAND, force=force,
                 extra={'paper': PAPER, 'seeds': list(range(first_seed, first_seed + seeds))})
    return rows, runs


def igps_test(*, bag=None, scenario='igps-cal', seed: int = 1, config: str = 'igps',
              mpe_limit_mm: float | None = None, progress=None) -> dict[str, Any]:
    """``lsmetro verify igps``: Experiment I alignment (and the chain floor) within the MPE."""
    from lsmetro_ros.errors import InputError

    if bag is not None or scenario not in (None, 'igps-cal'):
        raise InputError('--bag/--scenario', 'the built-in igps-cal run in memory (this test '
                         'simulates its own run)', bag or scenario)
    cfg = cm.load_config(config)
    lim = float(mpe_limit_mm if mpe_limit_mm is not None else
                cfg.get('igps', {}).get('mpe_limit_mm', 0.2))
    r = run_seed(seed, cfg, say=progress)
    e = r['alignment']['lsmetro']['e3d'] * 1e3
    cal = r.get('exp1_cal_lsmetro')
    fl = (cal if cal is not None else r['sphere_floor']) * 1e3
    allv = np.concatenate([e, fl])
    return {'test': 'igps', 'procedure': __doc__.split('\n\n')[1],
            'criterion': f'every alignment / sphere error <= {lim:.3f} mm',
            'passed': bool(allv.size and np.all(allv <= lim)),
            'results': {'mpe_mm': float(allv.max()) if allv.size else None,
                        'alignment_mean_mm': float(e.mean()),
                        'alignment_max_mm': float(e.max()),
                        'sphere_mean_mm': float(fl.mean()) if fl.size else None,
                        'sphere_max_mm': float(fl.max()) if fl.size else None,
                        'note': ('sphere errors: Experiment I on the verification run with '
                                 'the lsmetro calibration of the igps-cal run') if cal is not None
                        else ('lsmetro calibration not available: sphere errors use the '
                              'true T_ics_scanner on the calibration run')}}
