"""AGV + robot (or handheld) carrying the scanner through a measurement plan.

The plan (scenario ``plan.agv_stations``) is a list of AGV stations, each with robot
viewpoints.  :func:`build_motion` turns it into a timeline of :class:`Dwell` (one per
viewpoint): the AGV drives, the robot moves, the pose settles (a damped vibration), and
the scanner takes its scans while the pose is at rest.  ``Motion.T_world_scanner(t_ns)``
is the true pose at any time.

Errors (instrument file ``type: agv_robot``, spec read as MPE = ``coverage_k`` sigma):

* the AGV stops within ``agv.placement_mpe_m`` / ``agv.placement_mpe_deg`` of its nominal
  station; its odometry reports the nominal pose with ``agv.odometry_mpe_m`` error;
* the robot is guided by the tracker/iGPS to the viewpoint (the AGV's true pose is used to
  command it, RLSHS section 2.1 "fine positioning"), and misses it by its absolute accuracy
  ``robot.absolute_accuracy_m`` (a fixed error per viewpoint) plus its repeatability
  ``robot.repeatability_m`` (per visit).  It reports the commanded pose: its own idea,
  never good enough for metrology.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lsmetro_ros.core.se3 import boxplus, interpolate_pose, invert, make_transform
from lsmetro_ros.io.schema import Reader as _Reader
from lsmetro_ros.sim.instruments import InstrumentSpec, instrument_spec
from lsmetro_ros.sim.scene import orthonormal_frame

NS = 1_000_000_000


def s_to_ns(t_s: float) -> int:
    """Seconds to integer nanoseconds (rounded)."""
    return int(round(t_s * NS))


class AgvRobot:
    """The AGV + robot model built from an instrument file (``type: agv_robot``)."""

    def __init__(self, spec: InstrumentSpec | str):
        self.spec = spec = instrument_spec(spec, 'agv_robot')
        rd = _Reader(spec.path)
        k = spec.coverage_k
        rb = rd.mapping(spec.params, 'robot')
        agv = rd.mapping(spec.params, 'agv')
        st = rd.mapping(spec.params, 'settling', required=False)
        rates = rd.mapping(spec.params, 'rates', required=False)
        self.robot_model = str(rb.get('model', 'industrial robot'))
        self.repeatability = rd.number(rb, 'robot.repeatability_m', positive=True,
                                       max=0.01) / k
        self.absolute = rd.number(rb, 'robot.absolute_accuracy_m', positive=True, max=0.05) / k
        self.absolute_rot = np.deg2rad(rd.number(rb, 'robot.absolute_accuracy_deg',
                                                 default=0.01, min=0.0, max=5.0)) / k
        if self.repeatability > self.absolute:
            rd.fail('robot.repeatability_m', 'a repeatability not larger than the absolute '
                    'accuracy', spec.params['robot'].get('repeatability_m'))
        self.agv_placement = rd.number(agv, 'agv.placement_mpe_m', default=0.01, min=0.0) / k
        self.agv_placement_rot = np.deg2rad(rd.number(agv, 'agv.placement_mpe_deg',
                                                      default=0.5, min=0.0)) / k
        self.odometry = rd.number(agv, 'agv.odometry_mpe_m', default=0.02, min=0.0) / k
        self.odometry_rot = np.deg2rad(rd.number(agv, 'agv.odometry_mpe_deg', default=0.5,
                                                 min=0.0)) / k
        self.settle_amplitude = rd.number(st, 'settling.amplitude_m', default=5e-5, min=0.0)
        self.settle_hz = rd.number(st, 'settling.frequency_hz', default=4.0, positive=True)
        self.settle_tau = rd.number(st, 'settling.time_constant_s', default=0.2, positive=True)
        self.odom_hz = rd.number(rates, 'rates.odom_hz', default=5.0, positive=True)
        self.flange_hz = rd.number(rates, 'rates.flange_hz', default=10.0, positive=True)
        self.moving_hz = rd.number(rates, 'rates.moving_hz', default=2.0, positive=True)


@dataclass
class Dwell:
    """One viewpoint visit: move, settle, rest (scans), in integer nanoseconds."""

    index: int
    station: int                   # index into plan stations
    station_name: str
    viewpoint: str
    carrier: str
    tracker_station: str | None
    t_move0: int
    t_move1: int
    t_settled: int
    t_leave: int
    scans: list[tuple[int, int]]   # (scan_id, exposure mid-time ns)
    T_world_scanner: np.ndarray    # true, at rest
    T_world_agv: np.ndarray | None        # true
    T_world_agv_nominal: np.ndarray | None
    T_agv_flange_cmd: np.ndarray | None   # the robot's own idea at rest
    vib_dir: np.ndarray = field(default_factory=lambda: np.zeros(6))


@dataclass
class StationVisit:
    """One plan station: its time span and the tracker survey done at its end."""

    index: int
    name: str
    tracker_station: str | None
    t_arrive: int
    t_survey0: int
    t_leave: int
    survey: list[int]
    survey_repeats: int


class Motion:
    """The true scanner trajectory and the carrier's own pose estimates."""

    def __init__(self, dwells: list[Dwell], visits: list[StationVisit],
                 T_flange_scanner: np.ndarray, robot: AgvRobot | None):
        self.dwells = dwells
        self.visits = visits
        self.T_flange_scanner = T_flange_scanner
        self.robot = robot
        self._t_move0 = np.array([d.t_move0 for d in dwells], dtype=np.int64)

    def _dwell_at(self, t_ns: int) -> int:
        i = int(np.searchsorted(self._t_move0, t_ns, side='right')) - 1
        return max(i, 0)

    def T_world_scanner(self, t_ns: int) -> np.ndarray:
        """True pose of the scanner at ``t_ns`` (moves interpolated, settling vibration)."""
        if not self.dwells:
            raise ValueError('no motion in this scenario')
        i = self._dwell_at(t_ns)
        d = self.dwells[i]
        if t_ns < d.t_move0:
            return d.T_world_scanner
        if t_ns < d.t_move1 and i > 0:
            a = (t_ns - d.t_move0) / max(d.t_move1 - d.t_move0, 1)
            a = a * a * (3 - 2 * a)  # smoothstep
            return interpolate_pose(self.dwells[i - 1].T_world_scanner, d.T_world_scanner, a)
        if t_ns < d.t_settled and self.robot is not None:
            tau = (t_ns - d.t_move1) / NS
            amp = np.exp(-tau / self.robot.settle_tau) * np.sin(
                2 * np.pi * self.robot.settle_hz * tau)
            return boxplus(d.T_world_scanner, amp * d.vib_dir)
        return d.T_world_scanner

    def moving(self, t_ns: int) -> bool:
        """True while the carrier moves or settles."""
        i = self._dwell_at(t_ns)
        d = self.dwells[i]
        return d.t_move0 <= t_ns < d.t_settled

    def flange_cmd(self, t_ns: int):
        """The robot's own idea (T_agv_flange) and the AGV's nominal pose at ``t_ns``."""
        i = self._dwell_at(t_ns)
        d = self.dwells[i]
        if i > 0 and d.t_move0 <= t_ns < d.t_move1 and \
                self.dwells[i - 1].station == d.station:
            a = (t_ns - d.t_move0) / max(d.t_move1 - d.t_move0, 1)
            a = a * a * (3 - 2 * a)
            return interpolate_pose(self.dwells[i - 1].T_agv_flange_cmd, d.T_agv_flange_cmd,
                                    a), d
        return d.T_agv_flange_cmd, d


def viewpoint_pose(centre, direction, up, offset_m: float) -> np.ndarray:
    """Desired T_world_scanner: scanner +z along ``direction`` (towards the sensor), origin
    (the middle of the depth range) at ``centre + offset_m * direction``, x near ``up``."""
    R = orthonormal_frame(direction, up)
    return make_transform(R, np.asarray(centre) + offset_m * np.asarray(direction))


def build_motion(plan: dict, targets_world: dict[int, np.ndarray], rig: dict,
                 robot: AgvRobot | None, scanner_exposure_s: float,
                 rng: np.random.Generator, *, t_start_ns: int,
                 survey_point_s: float = 2.5) -> Motion:
    """Schedule the plan's AGV stations from ``t_start_ns`` and draw the carrier's errors.

    ``targets_world`` maps target ids to (true world centre (3,), R_world_artifact 3x3), for
    ``look_at`` ids (a viewpoint with ``frame: artifact`` has its direction in the
    artifact's frame).
    ``rng`` is the truth stream (placement, absolute and repeatability errors).
    ``survey_point_s`` is the tracker's time per surveyed target (a station's survey runs
    after its viewpoints, the scanner resting at the last one).
    """
    tim = plan['timing']
    T_flange_scanner = rig.get('T_flange_scanner', make_transform(np.eye(3), [0, 0, 0.1]))
    T_scanner_flange = invert(T_flange_scanner)
    dwells: list[Dwell] = []
    visits: list[StationVisit] = []
    t = t_start_ns
    scan_id = 0
    abs_err: dict[tuple[int, int], np.ndarray] = {}
    prev_ts = None
    for si, st in enumerate(plan['stations']):
        drive_s = tim['agv_drive_s']
        if si > 0 and st['tracker_station'] != prev_ts:
            drive_s = max(drive_s, tim['station_change_s'])  # the tracker moves meanwhile
        prev_ts = st['tracker_station']
        t_station = t
        t_arrive = t + s_to_ns(drive_s)
        T_agv_nom = st['pose']
        T_agv = None
        if st['carrier'] == 'agv_robot':
            err = np.concatenate([robot.agv_placement * rng.standard_normal(2), [0.0],
                                  [0.0, 0.0], robot.agv_placement_rot * rng.standard_normal(1)])
            T_agv = boxplus(T_agv_nom, err)
        for vi, vp in enumerate(st['viewpoints']):
            look = vp['look_at']
            direction, up = vp['direction'], vp['up']
            if isinstance(look, int):
                centre, R_art = targets_world[look]
                if vp['frame'] == 'artifact':
                    direction, up = R_art @ direction, R_art @ up
            else:
                centre = look
                if vp['frame'] == 'artifact' and vp.get('R_frame') is not None:
                    direction, up = vp['R_frame'] @ direction, vp['R_frame'] @ up
            T_des = viewpoint_pose(centre, direction, up, vp['offset_m'])
            if st['carrier'] == 'agv_robot':
                cmd = invert(T_agv) @ T_des @ T_scanner_flange
                key = (si, vi)
                if key not in abs_err:
                    abs_err[key] = np.concatenate([robot.absolute * rng.standard_normal(3),
                                                   robot.absolute_rot * rng.standard_normal(3)])
                rep = np.concatenate([robot.repeatability * rng.standard_normal(3),
                                      robot.repeatability / 0.5 * rng.standard_normal(3)])
                T_true = T_agv @ boxplus(boxplus(cmd, abs_err[key]), rep) @ T_flange_scanner
                vib = rng.standard_normal(6)
                vib[:3] *= robot.settle_amplitude / np.linalg.norm(vib[:3])
                vib[3:] *= robot.settle_amplitude / 0.5 / np.linalg.norm(vib[3:])
            else:  # handheld: the operator holds it roughly at the viewpoint
                dev = np.concatenate([0.003 * rng.standard_normal(3),
                                      np.deg2rad(1.0) * rng.standard_normal(3)])
                T_true, cmd, vib = boxplus(T_des, dev), None, np.zeros(6)
            move0 = t if vi > 0 else t_station
            move1 = (t + s_to_ns(tim['robot_move_s'])) if vi > 0 else \
                t_arrive + s_to_ns(tim['robot_move_s'])
            settled = move1 + s_to_ns(tim['settle_s'])
            scans = []
            # scans from dwell_s / 2 after settling, the last one dwell_s / 2 before leaving:
            # the tracker completes whole ICS cycles at rest on both sides of every scan
            n = vp['scans']
            half = max(0.5 * tim['dwell_s'], scanner_exposure_s)
            first = settled + s_to_ns(half)
            for k in range(n):
                scans.append((scan_id, first + k * s_to_ns(tim['scan_repeat_s'])))
                scan_id += 1
            leave = scans[-1][1] + s_to_ns(half)
            dwells.append(Dwell(len(dwells), si, st['name'], vp['name'], st['carrier'],
                                st['tracker_station'], move0, move1, settled, leave, scans,
                                T_true, T_agv, T_agv_nom, cmd, vib))
            t = leave
        t_survey0 = t
        t += s_to_ns(survey_point_s * len(st['survey']) * st['survey_repeats'])
        dwells[-1].t_leave = t
        visits.append(StationVisit(si, st['name'], st['tracker_station'], t_station,
                                   t_survey0, t, st['survey'], st['survey_repeats']))
    return Motion(dwells, visits, T_flange_scanner, robot)


def carrier_events(motion: Motion, robot: AgvRobot, rng: np.random.Generator,
                   t_end_ns: int) -> list[tuple[int, str, dict]]:
    """/agv/odom, /robot/flange_pose and /robot/moving events over the run."""
    out: list[tuple[int, str, dict]] = []
    if not motion.dwells or robot is None:
        return out
    t0 = motion.dwells[0].t_move0
    odom_err: dict[int, np.ndarray] = {}
    cov_odom = np.diag([robot.odometry ** 2] * 3 + [robot.odometry_rot ** 2] * 3)
    cov_flange = np.diag([robot.absolute ** 2] * 3 + [robot.absolute_rot ** 2] * 3)
    for t in range(t0, t_end_ns, s_to_ns(1.0 / robot.odom_hz)):
        cmd, d = motion.flange_cmd(t)
        if d.T_world_agv_nominal is None:
            continue
        if d.station not in odom_err:
            odom_err[d.station] = np.concatenate([
                robot.odometry * rng.standard_normal(2), [0.0, 0.0, 0.0],
                robot.odometry_rot * rng.standard_normal(1)])
        driving = d.t_move0 <= t < d.t_move1 and (
            d.index == 0 or motion.dwells[d.index - 1].station != d.station)
        T = boxplus(d.T_world_agv_nominal, odom_err[d.station])
        if driving and d.index > 0:
            prev = motion.dwells[d.index - 1]
            a = (t - d.t_move0) / max(d.t_move1 - d.t_move0, 1)
            T = interpolate_pose(prev.T_world_agv_nominal, T, a)
        out.append((t, '/agv/odom', {'T': T, 'covariance': cov_odom, 'frame_id': 'world',
                                     'child_frame_id': 'agv', 'moving': bool(driving)}))
    for t in range(t0, t_end_ns, s_to_ns(1.0 / robot.flange_hz)):
        cmd, d = motion.flange_cmd(t)
        if cmd is None:
            continue
        out.append((t, '/robot/flange_pose', {'T': cmd, 'covariance': cov_flange,
                                              'frame_id': 'agv', 'child_frame_id': 'flange'}))
    last = None
    period = s_to_ns(1.0 / robot.moving_hz)
    edges = sorted({d.t_move0 for d in motion.dwells} | {d.t_settled for d in motion.dwells})
    times = sorted(set(range(t0, t_end_ns, period)) | {e for e in edges if e < t_end_ns})
    for t in times:
        m = motion.moving(t)
        if m != last or t % period == (t0 % period):
            out.append((t, '/robot/moving', {'data': bool(m)}))
        last = m
    return out
