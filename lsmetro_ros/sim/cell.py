"""The simulated metrology cell: truth, seeded instruments and their time-ordered events.

::

    from lsmetro_ros.sim.scenario import load_scenario
    from lsmetro_ros.sim.cell import Cell
    cell = Cell(load_scenario('rlshs-field'), seed=1)
    for ev in cell.events('tracker'):      # Event(t_ns, topic, payload)
        ...
    truth = cell.truth()                    # plain dict for truth.yaml

Each instrument draws from its own RNG stream, ``SeedSequence(seed).spawn(...)`` in the
fixed order of :data:`STREAMS`; the truth (CMM errors of the artifacts, AGV placement,
robot errors, vibrations) comes from the ``truth`` stream.  So a node process that
generates only its own instrument's events gets exactly the values that the full run
gets, and the same seed always gives the same values.

Payloads (docs/interfaces.md):

* ``/tracker/measurements``: dict of (N,) arrays named as the PointCloud2 fields
  (:data:`lsmetro_ros.sim.tracker.MEASUREMENT_FIELDS`) plus ``frame_id`` ('tracker_<k>');
* ``/tracker/ics_pose``, ``/igps/sensor_pose``, ``/robot/flange_pose``, ``/agv/odom``,
  ``/sim/truth/scanner_pose``: ``{'T': 4x4, 'covariance': 6x6, 'frame_id', 'child_frame_id'}``;
* ``/igps/receivers``: dict of (N,) arrays ``x y z cov_* receiver_id sensor_id`` + frame_id;
* ``/scanner/points``: ``{'cloud': structured (x, y, z, intensity float32), 'frame_id':
  'scanner', 'scan_id', 'exposure_ns'}`` stamped at the exposure mid-time;
* ``/scanner/info``: ``{'scan_id', 'stamp_ns', 'exposure_ns', 'viewpoint', 'station'}``;
* ``/robot/moving``: ``{'data': bool}``.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from lsmetro_ros.core.plain import to_plain as _plain
from lsmetro_ros.core.se3 import invert, transform_points
from lsmetro_ros.errors import FileFormatError, InputError
from lsmetro_ros.io.extrinsics import Calibration, Field, Station
from lsmetro_ros.sim import scene as sc
from lsmetro_ros.sim.robot import AgvRobot, Motion, build_motion, carrier_events, s_to_ns
from lsmetro_ros.sim.scenario import KINDS, Scenario, load_scenario
from lsmetro_ros.sim.tracker import LaserTracker, covariances_from_rows, fit_pose

STREAMS = ('truth', 'tracker', 'igps', 'scanner', 'agv_robot', 'gross')
INSTRUMENTS = ('tracker', 'igps', 'scanner', 'agv_robot', 'truth')
_ORDER = {name: i for i, name in enumerate(INSTRUMENTS)}
TINY_VAR = 1e-18  # variance of "true" extrinsics (m^2, rad^2)


class Event(NamedTuple):
    """One measurement event: integer ns stamp, topic, payload."""

    t_ns: int
    topic: str
    payload: Any




class Cell:
    """Truth and seeded instruments of one scenario.

    Parameters
    ----------
    scenario : a :class:`Scenario` or a built-in name / path.
    seed : the run's seed (non-negative int).
    grid_spacing_m, max_points : scanner overrides (coarser grids and capped clouds keep
        golden bags small).
    tracker_noise_scale : multiplies the tracker's sigmas (e.g. to understate them in a test).
    tracker_gross_errors : ``{'fraction': f, 'min_m': a, 'max_m': b}`` replaces a fraction
        ``f`` of the survey (field) measurements by gross errors: a range offset of random
        sign and size uniform in [a, b] m (own RNG stream: the other values do not change).
        Default: the scenario's ``options.tracker_gross_errors``, else none.  The truth
        lists them under ``gross_errors``.
    scanner_outlier_fraction : overrides the scanner file's ``outlier_fraction``.
    """

    def __init__(self, scenario: Scenario | str, *, seed: int = 0,
                 grid_spacing_m: float | None = None, max_points: int | None = None,
                 tracker_noise_scale: float = 1.0, tracker_gross_errors: dict | None = None,
                 scanner_outlier_fraction: float | None = None):
        if not isinstance(scenario, Scenario):
            scenario = load_scenario(scenario)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InputError('seed', 'a non-negative integer', seed)
        self.scenario = sc_ = scenario
        self.seed = int(seed)
        seqs = np.random.SeedSequence(self.seed).spawn(len(STREAMS))
        self._seqs = dict(zip(STREAMS, seqs, strict=True))
        truth_rng = np.random.default_rng(self._seqs['truth'])
        inst = sc_.instruments
        self.tracker = LaserTracker(inst['tracker'], noise_scale=tracker_noise_scale) \
            if 'tracker' in inst else None
        from lsmetro_ros.sim.scanner import Scanner
        self.scanner = Scanner(inst['scanner'], grid_spacing_m=grid_spacing_m,
                               max_points=max_points) if 'scanner' in inst else None
        if self.scanner is not None and scanner_outlier_fraction is not None:
            if not 0.0 <= scanner_outlier_fraction <= 0.5:
                raise InputError('scanner_outlier_fraction', 'a fraction in [0, 0.5]',
                                 scanner_outlier_fraction)
            self.scanner.outlier_fraction = float(scanner_outlier_fraction)
        self.robot = AgvRobot(inst['agv_robot']) if 'agv_robot' in inst else None
        self.igps = None
        if 'igps' in inst:
            from lsmetro_ros.sim.igps import Igps
            self.igps = Igps(inst['igps'], sc_.igps)

        # ---- truth: stations, artifacts (certificate + CMM error), rig
        self.T_world = {name: T for name, T in sc_.stations.items()}
        if sc_.igps:
            self.T_world['igps'] = sc_.igps['T_world_igps']
        self.targets: dict[int, dict] = {}      # id -> true world centre etc.
        self.surfaces: list = []
        self.occluders: list = []
        for a in sc_.artifacts:
            sig = a.calibration_sigma / np.sqrt(2.0)
            for e in a.elements:
                local = e.xyz + (sig * truth_rng.standard_normal(3) if sig > 0 else 0.0)
                self._add_element(a, e, local)
        rig = sc_.rig
        self.T_ics_scanner = rig.get('T_ics_scanner')
        self.ics_nests_cert = {i: x for i, x in rig.get('ics_nests', [])}
        sig = rig.get('calibration_sigma', 0.0) / np.sqrt(2.0)
        self.ics_nests_true = {i: x + sig * truth_rng.standard_normal(3)
                               for i, x in rig.get('ics_nests', [])}
        self.receivers_ics = {(i, s): x for i, s, x in rig.get('igps_receivers', [])}

        # ---- schedule: tracker survey first, then the carrier's plan
        plan = sc_.plan
        tim = plan['timing']
        t = s_to_ns(tim['start_s'])
        self._survey_jobs = []  # (t_ns, station, target_id)
        prev = None
        for item in plan['survey']:
            if prev is not None and item['station'] != prev:
                t += s_to_ns(tim['station_change_s'])
            prev = item['station']
            for _ in range(item['repeats']):
                for tid in item['targets']:
                    t += s_to_ns(self.tracker.slew_s + self.tracker.point_time_s)
                    self._survey_jobs.append((t, item['station'], tid, None))
            for tid in item['probe']:  # SMR probing: points on a cap of radius R + r_smr
                r = self.targets[tid]['radius'] + item['smr_radius']
                nrm = self.targets[tid].get('normal', np.array([0.0, 0.0, 1.0]))
                d = truth_rng.standard_normal((item['probe_points'], 3))
                d /= np.linalg.norm(d, axis=1, keepdims=True)
                d[d @ nrm < 0.2] *= -1  # the reachable (upper) cap
                d = d[d @ nrm >= 0.2] if np.sum(d @ nrm >= 0.2) >= 4 else d
                for u in d:
                    t += s_to_ns(self.tracker.ics_point_time_s)
                    self._survey_jobs.append((t, item['station'], tid,
                                              self.targets[tid]['xyz'] + r * u))
        from_file = tracker_gross_errors is None
        gross = sc_.options.get('tracker_gross_errors') if from_file else tracker_gross_errors
        self._gross = np.zeros(len(self._survey_jobs))
        if gross:
            def bad(expected):
                if from_file:
                    return FileFormatError(sc_.path, f'expected {expected}, got {gross!r}',
                                           'options.tracker_gross_errors')
                return InputError('tracker_gross_errors', expected, gross)
            try:
                frac, lo, hi = (float(gross[k]) for k in ('fraction', 'min_m', 'max_m'))
            except (KeyError, TypeError, ValueError):
                raise bad("{fraction, min_m, max_m}") from None
            if not (0 <= frac <= 1 and 0 <= lo <= hi):
                raise bad('0 <= fraction <= 1 and 0 <= min_m <= max_m')
            g = self._rng('gross')
            hit = g.random(len(self._survey_jobs)) < frac
            size = g.uniform(lo, hi, len(self._survey_jobs)) * g.choice([-1.0, 1.0],
                                                                        len(self._survey_jobs))
            self._gross = np.where(hit, size, 0.0)
        self.motion: Motion | None = None
        if plan['stations']:
            R_art = {a.name: a.T_world_artifact[:3, :3] for a in sc_.artifacts}
            targets_world = {k: (v['xyz'], R_art[v['artifact']])
                             for k, v in self.targets.items()}
            point_s = (self.tracker.slew_s + self.tracker.point_time_s) if self.tracker else 0
            self.motion = build_motion(plan, targets_world, rig, self.robot,
                                       self.scanner.exposure_s, truth_rng,
                                       t_start_ns=t + s_to_ns(1.0), survey_point_s=point_s)
            t = self.motion.dwells[-1].t_leave
        self.duration_ns = int(t + s_to_ns(1.0))
        self._cache: dict[str, list[Event]] = {}

    def setup_plan(self, types=('ceramic_sphere', 'tooling_ball')) -> dict[int, np.ndarray]:
        """``{id: (3,) m}``: where the set-up plan puts each target of ``types`` (the
        scenario's artifact pose times the design coordinates): what an operator knows
        before measuring, without the CMM errors or any other truth.  The verifications
        label their fitted spheres by these positions."""
        return {i: r['nominal_xyz'].copy() for i, r in self.targets.items()
                if r['type'] in types}

    # ------------------------------------------------------------------ scene
    def _add_element(self, a, e, local):
        T = a.T_world_artifact
        R = T[:3, :3]
        c = transform_points(T, np.asarray(local)[None])[0]
        nrm = None if e.normal is None else R @ e.normal
        rec = {'id': e.id, 'type': e.type, 'artifact': a.name, 'kind': a.kind, 'xyz': c,
               'nominal_xyz': transform_points(T, np.asarray(e.xyz, float)[None])[0],
               'radius': e.radius, 'scan_ball': e.scan_ball, 'igps_receiver': e.igps_receiver}
        if nrm is not None:
            rec['normal'] = nrm
        self.targets[e.id] = rec
        if e.type == 'nest':
            if e.scan_ball:
                self.surfaces.append(sc.Sphere(c, e.radius, name=f'{a.name}/{e.id}',
                                               albedo=0.85))
        elif e.type in ('ceramic_sphere', 'tooling_ball'):
            self.surfaces.append(sc.Sphere(c, e.radius, name=f'{a.name}/{e.id}', albedo=0.85))
            if e.stem > 0:
                self.surfaces.append(sc.Cylinder(c - nrm * (e.stem + e.radius * 0.9), nrm,
                                                 0.3 * e.radius, e.stem,
                                                 name=f'{a.name}/{e.id}/stem', albedo=0.4))
        elif e.type == 'plane_patch':
            Rp = R @ sc.orthonormal_frame(e.normal, e.x_axis)
            holes = [sc.Hole(h['uv'], h['diameter'], h['id']) for h in e.holes]
            patch = sc.PlanePatch(c, Rp, e.size, holes, e.thickness, name=f'{a.name}/{e.id}')
            self.surfaces.append(patch)
            if a.occludes:
                self.occluders.append(patch)
            for h, hc in zip(e.holes, patch.hole_centres(), strict=True):
                self.targets[h['id']] = {'id': h['id'], 'type': 'hole', 'artifact': a.name,
                                         'kind': a.kind, 'xyz': hc, 'radius': h['diameter'] / 2,
                                         'normal': Rp[:, 2], 'patch': e.id}
            rec['normal'] = Rp[:, 2]
        elif e.type == 'cylinder':
            cyl = sc.Cylinder(c, nrm, e.radius, e.length, name=f'{a.name}/{e.id}')
            self.surfaces.append(cyl)
            if a.occludes:
                self.occluders.append(cyl)

    def _rng(self, stream: str) -> np.random.Generator:
        return np.random.default_rng(self._seqs[stream])

    @property
    def instruments(self) -> tuple[str, ...]:
        """The instruments of this scenario that produce events."""
        out = []
        if self.tracker is not None and (self._survey_jobs or (
                self.motion and any(d.tracker_station for d in self.motion.dwells))):
            out.append('tracker')
        if self.igps is not None:
            out.append('igps')
        if self.scanner is not None and self.motion is not None:
            out.append('scanner')
        if self.robot is not None and self.motion is not None:
            out.append('agv_robot')
        out.append('truth')
        return tuple(out)

    def T_world_scanner(self, t_ns: int) -> np.ndarray:
        """True scanner pose at ``t_ns``."""
        return self.motion.T_world_scanner(t_ns)

    def T_world_ics(self, t_ns: int) -> np.ndarray:
        """True pose of the ICS in world at ``t_ns``."""
        return self.motion.T_world_scanner(t_ns) @ invert(self.T_ics_scanner)

    # ------------------------------------------------------------------ events
    def events(self, instrument: str | None = None) -> list[Event]:
        """Time-ordered events of one instrument (or of all, ``None``).

        ``instrument`` is one of :data:`INSTRUMENTS`; an instrument the scenario lacks gives
        an empty list.
        """
        if instrument is None:
            evs = [e for name in INSTRUMENTS for e in self.events(name)]
            order = sorted(range(len(evs)), key=lambda i: evs[i].t_ns)  # stable
            return [evs[i] for i in order]
        if instrument not in INSTRUMENTS:
            raise InputError('instrument', f'one of {INSTRUMENTS} or None', instrument)
        if instrument not in self._cache:
            gen = getattr(self, f'_events_{instrument}')
            evs = gen() if instrument in self.instruments else []
            evs.sort(key=lambda e: e.t_ns)
            self._cache[instrument] = evs
        return list(self._cache[instrument])

    def _station_index(self, station: str) -> int:
        return int(station.split('_')[1])

    def _tracker_row(self, rng, station, tids, pts_world, gross=0.0):
        T_tw = invert(self.T_world[station])
        p = transform_points(T_tw, pts_world)
        kinds = [self.targets[i]['kind'] if i in self.targets else KINDS['ics'] for i in tids]
        rows = self.tracker.measure(p, rng, target_id=np.asarray(tids),
                                    station=self._station_index(station), kind=kinds,
                                    gross=None if not gross else np.full(len(tids), gross))
        rows['frame_id'] = station
        return rows

    def _visible(self, station, pts_world) -> np.ndarray:
        T_tw = invert(self.T_world[station])
        ok = self.tracker.in_range(transform_points(T_tw, pts_world))
        origin = self.T_world[station][:3, 3]
        return ok & sc.segment_clear(origin, pts_world, self.occluders)

    def _events_tracker(self) -> list[Event]:
        rng = self._rng('tracker')
        out: list[Event] = []
        jobs = list(self._survey_jobs)
        for (t, st, tid, probe_point), gross in zip(jobs, self._gross, strict=True):
            p = self.targets[tid]['xyz'] if probe_point is None else probe_point
            if not self._visible(st, p[None])[0]:
                continue
            rows = self._tracker_row(rng, st, [tid], p[None], gross=gross)
            if probe_point is not None:
                rows['kind'][:] = KINDS['artifact_sphere']
            out.append(Event(t, '/tracker/measurements', rows))
        if self.motion is None:
            return out
        ids = sorted(self.ics_nests_true)
        q_true = np.array([self.ics_nests_true[i] for i in ids])
        q_cert = np.array([self.ics_nests_cert[i] for i in ids])
        dt = s_to_ns(self.tracker.ics_point_time_s)
        var_cert = (self.scenario.rig.get('calibration_sigma', 0.0) / np.sqrt(2)) ** 2
        for v in self.motion.visits:
            st = v.tracker_station
            if st is None:
                continue
            t = v.t_arrive
            while t + dt * len(ids) <= v.t_survey0:
                T_wi = self.T_world_ics(t)
                vis = self._visible(st, transform_points(T_wi, q_true))
                if vis.sum() < 3:
                    t += dt
                    continue
                rows_all, times = [], []
                for j in np.flatnonzero(vis):
                    t += dt
                    pw = transform_points(self.T_world_ics(t), q_true[j:j + 1])
                    rows = self._tracker_row(rng, st, [ids[j]], pw)
                    rows['kind'][:] = KINDS['ics']
                    out.append(Event(t, '/tracker/measurements', rows))
                    rows_all.append(rows)
                    times.append(t)
                meas = np.array([[r['x'][0], r['y'][0], r['z'][0]] for r in rows_all])
                cov = np.concatenate([covariances_from_rows(r) for r in rows_all])
                T, C = fit_pose(q_cert[vis], meas, cov, cov_child=var_cert)
                res = meas - transform_points(T, q_cert[vis])
                out.append(Event(int(np.mean(times)), '/tracker/ics_pose', {
                    'T': T, 'covariance': C, 'frame_id': st, 'child_frame_id': 'ics',
                    'nests': [ids[j] for j in np.flatnonzero(vis)],
                    'residual_rms_m': float(np.sqrt((res ** 2).sum(1).mean()))}))
            # survey at the end of the station (scanner resting)
            t = v.t_survey0
            for _ in range(v.survey_repeats):
                for tid in v.survey:
                    t += s_to_ns(self.tracker.slew_s + self.tracker.point_time_s)
                    p = self.targets[tid]['xyz']
                    if self._visible(st, p[None])[0]:
                        out.append(Event(t, '/tracker/measurements',
                                         self._tracker_row(rng, st, [tid], p[None])))
        return out

    def _scan_list(self):
        for d in self.motion.dwells:
            for scan_id, t_mid in d.scans:
                yield d, scan_id, t_mid

    def _events_scanner(self) -> list[Event]:
        rng = self._rng('scanner')
        out: list[Event] = []
        exp_ns = s_to_ns(self.scanner.exposure_s)
        for d, scan_id, t_mid in self._scan_list():
            cloud = self.scanner.scan(self.T_world_scanner(t_mid), self.surfaces, rng)
            out.append(Event(t_mid, '/scanner/points', {
                'cloud': cloud, 'frame_id': 'scanner', 'scan_id': scan_id,
                'exposure_ns': exp_ns}))
            out.append(Event(t_mid, '/scanner/info', {
                'scan_id': scan_id, 'stamp_ns': t_mid, 'exposure_ns': exp_ns,
                'viewpoint': d.viewpoint, 'station': d.station_name}))
        return out

    def _events_agv_robot(self) -> list[Event]:
        rng = self._rng('agv_robot')
        return [Event(*e) for e in carrier_events(self.motion, self.robot, rng,
                                                  self.duration_ns)]

    def _events_igps(self) -> list[Event]:
        return [Event(*e) for e in self.igps.events(self, self._rng('igps'))]

    def _events_truth(self) -> list[Event]:
        out: list[Event] = []
        if self.motion is None:
            return out
        for _d, scan_id, t_mid in self._scan_list():
            out.append(Event(t_mid, '/sim/truth/scanner_pose', {
                'T': self.T_world_scanner(t_mid), 'covariance': np.eye(6) * TINY_VAR,
                'frame_id': 'world', 'child_frame_id': 'scanner', 'scan_id': scan_id}))
        return out

    # ------------------------------------------------------------------ truth
    def true_calibration(self) -> Calibration:
        """The true ``T_ics_scanner`` as a Calibration (tiny covariance)."""
        if self.T_ics_scanner is None:
            raise InputError('scenario', 'a rig with T_ics_scanner', self.scenario.name)
        return Calibration(self.T_ics_scanner.copy(), np.eye(6) * TINY_VAR, method='truth',
                           provenance={'method': 'truth', 'scenario': self.scenario.name,
                                       'seed': self.seed})

    def true_field(self) -> Field:
        """The true station poses (and GCP positions) as a Field (tiny covariances)."""
        stations = {n: Station(n, T.copy(), np.eye(6) * TINY_VAR)
                    for n, T in self.T_world.items()}
        gcps = {i: (r['xyz'].copy(), np.eye(3) * TINY_VAR) for i, r in self.targets.items()
                if r['type'] == 'nest' and r['kind'] == KINDS['gcp']}
        return Field(stations, gcps, datum='station1', method='truth',
                     provenance={'method': 'truth', 'scenario': self.scenario.name,
                                 'seed': self.seed})

    def certificates(self) -> dict:
        """Published calibration data (not truth): CMM certificates of the artifacts
        (nest/sphere coordinates in the artifact frame and their pairwise distances, with
        the k=1 uncertainty of a distance) and of the rig (ICS nests, iGPS receivers, the
        scanner's data-sheet error model ``rig.scanner``)."""
        arts = {}
        for a in self.scenario.artifacts:
            pts = {e.id: e.xyz for e in a.elements if e.type in ('nest', 'ceramic_sphere',
                                                               'tooling_ball')}
            ids = sorted(pts)
            dists = [{'a': i, 'b': j, 'distance_m': float(np.linalg.norm(pts[i] - pts[j]))}
                     for n, i in enumerate(ids) for j in ids[n + 1:]] if a.certified else []
            arts[a.name] = {
                'type': a.type, 'kind': a.kind, 'certified': a.certified,
                'distance_sigma_m': a.calibration_sigma,
                'points': {i: pts[i] for i in ids},
                'radii': {e.id: e.radius for e in a.elements if e.type != 'plane_patch'
                          and e.radius > 0},
                'distances': dists}
        rig = {}
        if self.ics_nests_cert:
            rig['ics_nests'] = dict(self.ics_nests_cert)
            rig['distance_sigma_m'] = self.scenario.rig.get('calibration_sigma', 0.0)
        if self.receivers_ics:
            rig['igps_receivers'] = [{'id': i, 'sensor': s, 'xyz': x}
                                     for (i, s), x in self.receivers_ics.items()]
        if self.scanner is not None:   # the data sheet's error model, not a draw
            rig['scanner'] = self.scanner.error_model()
        return _plain({'scenario': self.scenario.name, 'artifacts': arts, 'rig': rig})

    def truth(self) -> dict:
        """Everything true, as plain Python types (for ``truth.yaml``)."""
        sc_ = self.scenario
        out: dict[str, Any] = {
            'scenario': sc_.name, 'seed': self.seed, 'world_frame': sc_.world_frame,
            'duration_ns': self.duration_ns,
            'frames': {f'T_world_{n}': T for n, T in self.T_world.items()},
            'targets': [{k: v for k, v in r.items()} for _, r in sorted(self.targets.items())],
        }
        art = {}
        for a in sc_.artifacts:
            ids = [e.id for e in a.elements if e.type in ('nest', 'ceramic_sphere',
                                                        'tooling_ball')]
            d = {f'{i}-{j}': float(np.linalg.norm(self.targets[i]['xyz'] -
                                                  self.targets[j]['xyz']))
                 for n, i in enumerate(ids) for j in ids[n + 1:]}
            art[a.name] = {'T_world_artifact': a.T_world_artifact, 'distances_m': d}
        out['artifacts'] = art
        if self.T_ics_scanner is not None:
            out['calibration'] = {'T_ics_scanner': self.T_ics_scanner,
                                  'T_flange_scanner': self.scenario.rig['T_flange_scanner'],
                                  'ics_nests': self.ics_nests_true}
        if self.receivers_ics:
            out['igps_receivers_ics'] = [{'id': i, 'sensor': s, 'xyz': x}
                                         for (i, s), x in self.receivers_ics.items()]
        out['field'] = {n: T for n, T in self.T_world.items()}
        out['gross_errors'] = [
            {'t_ns': t, 'station': st, 'target_id': tid, 'range_offset_m': float(g)}
            for (t, st, tid, _), g in zip(self._survey_jobs, self._gross, strict=True) if g]
        if self.motion is not None:
            out['scans'] = [{'scan_id': sid, 'stamp_ns': t, 'viewpoint': d.viewpoint,
                             'station': d.station_name, 'T_world_scanner':
                             self.T_world_scanner(t)} for d, sid, t in self._scan_list()]
            out['dwells'] = [{'viewpoint': d.viewpoint, 'station': d.station_name,
                              't_move0_ns': d.t_move0, 't_settled_ns': d.t_settled,
                              't_leave_ns': d.t_leave, 'T_world_scanner': d.T_world_scanner,
                              'T_world_agv': d.T_world_agv} for d in self.motion.dwells]
        return _plain(out)
