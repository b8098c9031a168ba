"""``globalizer``: every scanner cloud into the ``world`` frame as it arrives, with uncertainty.

Subscribes ``/scanner/points`` (PointCloud2, ``scanner``) raw, and the pose stream of
``ics`` (``/tracker/ics_pose`` in ``tracker_<k>`` or ``/igps/sensor_pose`` in ``igps``:
``pose_topic``); publishes ``/global/points`` (PointCloud2 in ``world``, float64 x y z, the
input's other fields, optional ``sigma_*`` / ``cov_*`` fields) as serialised bytes and
``/global/scanner_pose`` (PoseWithCovarianceStamped, ``T_world_scanner``).  The transform
is :class:`lsmetro_ros.core.globalize.CloudTransformer` on the received CDR bytes; no Python
message object is built for a cloud.  Drops are counted by reason (``dropped_<reason>``)
on ``/diagnostics`` and logged.  See docs/globalizer.md for every parameter.

Example::

    globalizer --ros-args -p calibration_file:=calib.yaml -p field_file:=field.yaml
"""
from __future__ import annotations

import os

# The transform's matrix products are small (3x4 by 4 x 16k): BLAS threads only spin against
# the DDS processes on a small machine. Before numpy loads; a user setting wins.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
import struct
import time
from collections import deque

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node

from lsmetro_ros.core import _affine_jit
from lsmetro_ros.core import globalize as G
from lsmetro_ros.errors import LsmetroError
from lsmetro_ros.nodes import _common as C
from lsmetro_ros.nodes._serialized import (
    publish_serialized,  # re-exported
    take_in_place,
)

_P = C.Param
PARAMS = {
    'calibration_file': _P('', 'T_ics_scanner (lsmetro calibrate), required; a change '
                           'reloads it'),
    'field_file': _P('', 'T_world_station of each station (lsmetro field build), required; '
                     'a change reloads it'),
    'cloud_topic': _P('/scanner/points', 'input clouds (scanner frame)', read_only=True,
                      check=C.TOPIC),
    'pose_topic': _P('/tracker/ics_pose', 'pose stream of ics (/igps/sensor_pose for the '
                     'iGPS)', read_only=True, check=C.TOPIC),
    'output_topic': _P('/global/points', 'world-frame clouds', read_only=True, check=C.TOPIC),
    'pose_output_topic': _P('/global/scanner_pose', 'T_world_scanner of each output cloud',
                            read_only=True, check=C.TOPIC),
    'info_topic': _P('/scanner/info', 'scan info (exposure per scan)', read_only=True,
                     check=C.TOPIC),
    'scanner_frame': _P('scanner', 'frame_id the input clouds must have'),
    'world_frame': _P('world', 'frame_id of the outputs'),
    'output_precision': _P('float64', 'type of the output x y z', choices=('float64',
                                                                           'float32')),
    'uncertainty': _P('none', 'per-point uncertainty fields of the output',
                      choices=('none', 'sigma', 'covariance')),
    'scanner_sigma_m': _P(0.0, 'isotropic scanner noise in the uncertainty fields (m)',
                          '[0, 1]'),
    'max_pose_gap_s': _P(3.0, 'bracketing poses of a cloud at most this far apart (s)',
                         '(0, 3600]'),
    'exposure_s': _P(0.0, 'exposure time when /scanner/info does not give it (s)',
                     '[0, 60]'),
    'stability_translation_m': _P(200e-6, 'pose motion allowed around the exposure (m)',
                                  '[0, 1000]'),
    'stability_rotation_rad': _P(2e-3, 'pose rotation allowed around the exposure (rad)',
                                 '[0, 3.2]'),
    'stability_chi2': _P(22.46, 'Mahalanobis limit of that motion; 0 = off', '[0, 1e9]'),
    'max_wait_s': _P(2.0, 'wait for the pose after the exposure at most this long (wall s)',
                     '[0, 3600]'),
    'max_pending': _P(16, 'clouds waiting for their pose at most', '[1, 100000]'),
    'pose_history_s': _P(10.0, 'pose history kept behind the newest pose (s)', '(0, 3600]',
                         read_only=True),
    'publish_scanner_pose': _P(True, 'publish T_world_scanner of each cloud'),
    'diagnostics_period_s': _P(1.0, 'period of the /diagnostics status (s)', '[0.01, 3600]',
                               read_only=True),
    'reload_check_period_s': _P(1.0, 'period of the file replacement check (s); 0 = never',
                                '[0, 3600]', read_only=True,
                                check=(lambda v: v == 0 or v >= 0.01, '0 or >= 0.01')),
    'depth': _P(10, 'reliable keep-last depth of the cloud topics', '[1, 100000]',
                read_only=True),
    'compute_threads': _P(_affine_jit.DEFAULT_THREADS, 'threads of the compiled point loop; '
                          '0 = one per core', '[0, 1024]', read_only=True),
    'max_pose_lead_s': _P(1.0, "a pose stamped more than this ahead of the node's clock is "
                          'rejected (s)', '[0, 3600]'),
    'health_window_s': _P(10.0, 'window of the drop ratio of the health status (s)',
                          '(0, 3600]'),
    'drop_warn_ratio': _P(0.01, 'health WARN above this drop ratio over the window',
                          '[0, 1]'),
    'drop_error_ratio': _P(0.2, 'health ERROR above this drop ratio over the window',
                           '[0, 1]'),
    'clock_timeout_s': _P(2.0, 'with use_sim_time, health WARN when no /clock arrived for '
                          'this long (wall s)', '(0, 600]'),
}
_PRECISION = {'float64': 'f8', 'float32': 'f4'}
#: wall seconds by which /clock may trail the poses in sim time (see GlobalizerNode._now_ns)
CLOCK_LAG_ALLOWANCE_S = 0.5
#: sim-time rate above which the extrapolation stops trusting /clock's pace
CLOCK_RATE_MAX = 1000.0
#: keep-last depth of the /scanner/info subscription
INFO_DEPTH = 10000


def load_extrinsics(calibration_file: str, field_file: str, *, scanner_frame: str = 'scanner',
                    world_frame: str = 'world') -> G.Extrinsics:
    """Read both files (raises :class:`lsmetro_ros.errors.FileFormatError` naming the file);
    the calibration must be ``ics -> scanner_frame``, the field's world ``world_frame``."""
    from lsmetro_ros.errors import FileFormatError
    from lsmetro_ros.io.extrinsics import read_calibration, read_field

    if not calibration_file:
        raise FileFormatError('<calibration_file>', 'parameter calibration_file is not set')
    if not field_file:
        raise FileFormatError('<field_file>', 'parameter field_file is not set')
    return G.Extrinsics.from_files(read_calibration(calibration_file, child=scanner_frame),
                                   read_field(field_file, world_frame=world_frame),
                                   {'calibration_file': calibration_file,
                                    'field_file': field_file})


def _file_key(path: str):
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


class GlobalizerNode(Node):
    """Raw clouds + poses -> :class:`lsmetro_ros.core.globalize.Globalizer` -> serialised
    world-frame clouds."""

    def __init__(self, **kwargs):
        super().__init__('globalizer', **kwargs)
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from sensor_msgs.msg import PointCloud2
        from std_msgs.msg import String

        self._sim_time = C.use_sim_time_by_default(self)
        p = self.p = C.declare_params(self, PARAMS, apply=self._apply_params)
        ext = load_extrinsics(p['calibration_file'], p['field_file'],  # refuses to start
                              scanner_frame=p['scanner_frame'], world_frame=p['world_frame'])
        self._file_keys = {k: _file_key(v) for k, v in ext.sources.items()}
        self.core = G.Globalizer(ext, self._config(), emit=self._emit, on_drop=self._on_drop,
                                 on_reset=self._on_reset)
        self.diag = C.Diagnostics(self, 'globalizer')
        self.diag.counters = self.core.counters     # the core's counters, published as is
        self._t_start = time.monotonic()
        self._last_clock_wall: float | None = None   # wall time of the last /clock
        self._clock_rate = 1.0     # sim seconds per wall second, from /clock (EWMA)
        self._clock_rate_seen = False
        self._health_samples: deque = deque()      # (wall s, published, cloud drops)
        self._reload_problem = ''
        self._last_log = 0.0
        self._unlogged: dict[str, int] = {}
        self._timing = bool(os.environ.get('LSMETRO_GLOBALIZER_TIMING'))
        self._arrival = (float('nan'), time.perf_counter())
        self._cloud_ms: deque = deque(maxlen=64)   # transform + publish of the last clouds
        _affine_jit.set_threads(p['compute_threads'])
        # load the compiled point loop (numba's cache, filled by scripts/setup.sh: about a
        # second) before subscribing: meanwhile the first clouds would overflow the DDS
        # queue and be lost. Not in a thread: a compiler thread holding the GIL could delay
        # a Ctrl-C and hang the interpreter's exit
        t0 = time.monotonic()
        _affine_jit.warm_up()
        if time.monotonic() - t0 > 3.0:
            self.get_logger().info(f'point loop compiled in {time.monotonic() - t0:.1f} s '
                                   '(cached for the next start)')
        depth = int(p['depth'])
        self.pub = self.create_publisher(PointCloud2, p['output_topic'], C.qos_subscriber(depth))
        self.pose_pub = self.create_publisher(PoseWithCovarianceStamped, p['pose_output_topic'],
                                              C.qos_subscriber(depth))
        events = SubscriptionEventCallbacks(message_lost=self._on_message_lost)
        take_in_place(self.create_subscription(PointCloud2, p['cloud_topic'], self._on_cloud,
                                               C.qos_subscriber(depth), raw=True,
                                               event_callbacks=events))
        self.create_subscription(PoseWithCovarianceStamped, p['pose_topic'], self._on_pose,
                                 C.qos_subscriber(1000), raw=True)
        # the announcements are how lost clouds are counted: a queue deep enough that no
        # overload overwrites them (a few hundred bytes each; 100 lost a third at 5x)
        self.create_subscription(String, p['info_topic'], self._on_info,
                                 C.qos_subscriber(INFO_DEPTH))
        if self._sim_time:     # the clock's arrival (health) and its jumps back (reset)
            from rosgraph_msgs.msg import Clock as ClockMsg

            self.create_subscription(ClockMsg, '/clock', self._on_clock, C.qos_clock(10))
        # expiry, diagnostics and file checks on the wall clock: in sim time without /clock
        # the node's own timers would never fire (clouds waiting forever, no diagnostics)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.05, self._expire, clock=wall)
        self.create_timer(float(p['diagnostics_period_s']), self._publish_diagnostics,
                          clock=wall)
        if p['reload_check_period_s'] > 0:
            self.create_timer(float(p['reload_check_period_s']), self._check_files, clock=wall)
        self.get_logger().info(
            f"globalizer: {p['cloud_topic']} + {p['pose_topic']} -> {p['output_topic']} "
            f"({p['output_precision']}, uncertainty {p['uncertainty']}); calibration "
            f"{p['calibration_file']}, field {p['field_file']} (stations "
            f"{sorted(ext.stations)})")

    def _config(self) -> G.GlobalizerConfig:
        p = self.p
        return G.GlobalizerConfig(
            scanner_frame=p['scanner_frame'], world_frame=p['world_frame'],
            precision=_PRECISION[p['output_precision']], uncertainty=p['uncertainty'],
            scanner_sigma_m=float(p['scanner_sigma_m']),
            max_pose_gap_ns=int(float(p['max_pose_gap_s']) * 1e9),
            exposure_ns=int(float(p['exposure_s']) * 1e9),
            max_motion_m=float(p['stability_translation_m']),
            max_motion_rad=float(p['stability_rotation_rad']),
            max_chi2=float(p['stability_chi2']) if p['stability_chi2'] > 0 else float('inf'),
            max_pending=int(p['max_pending']),
            pose_history_ns=int(float(p['pose_history_s']) * 1e9),
            max_pose_lead_ns=int(float(p['max_pose_lead_s']) * 1e9))

    # --- drops and outputs ----------------------------------------------------------------

    def _on_drop(self, reason: str, detail: str) -> None:
        """Log drops (at most one line per second, with the counts since the last one)."""
        self._unlogged[reason] = self._unlogged.get(reason, 0) + 1
        now = time.monotonic()
        if now - self._last_log >= 1.0:
            counts = ', '.join(f'{k}: {v}' for k, v in sorted(self._unlogged.items()))
            self.get_logger().warning(f'dropped ({counts}); last: {reason}: '
                                      f'{detail or G.REASONS.get(reason, "")}')
            self._unlogged.clear()
            self._last_log = now

    def _on_reset(self, why: str) -> None:
        self.get_logger().warning(f'{why}: pose buffer and waiting clouds reset')

    def _on_message_lost(self, info) -> None:
        """Clouds the RMW reports lost before they reached this node's queue (the QoS
        message-lost event). Where ``/scanner/info`` announces the scans, their
        announcements count every lost cloud as ``lost`` and this event only some of the
        same clouds: then it is the diagnostic ``dds_lost``. Without announcements (none
        taken yet) it is the only count there is: each is a drop, ``dds_lost``."""
        n = int(info.total_count_change)
        c = self.core.counters
        if c.get('announced', 0):
            c['dds_lost'] = c.get('dds_lost', 0) + n
        else:
            for _ in range(n):
                self.core.drop('dds_lost', 'lost in the DDS input queue (QoS event)')

    def _emit(self, out: G.GlobalCloud) -> None:
        t1 = time.perf_counter()
        publish_serialized(self.pub, out.message)
        publish_ms = (time.perf_counter() - t1) * 1e3
        if self.p['publish_scanner_pose']:
            from lsmetro_ros.io.messages import pose_to_msg

            self.pose_pub.publish(pose_to_msg(out.T_world_scanner, out.cov_world_scanner,
                                              frame_id=self.p['world_frame'],
                                              stamp_ns=out.stamp_ns))
        v = self.diag.values
        v['last_stamp_ns'] = out.stamp_ns
        v['last_motion_um'] = round(out.motion_m * 1e6, 3)
        v['transform_ms'] = round(self.core.last_process_s * 1e3, 2)
        v['publish_ms'] = round(publish_ms, 2)
        # the node's pace, robust to a slow first cloud or a stalled one (bench soak)
        self._cloud_ms.append(self.core.last_process_s * 1e3 + publish_ms)
        v['cloud_ms_median'] = round(float(np.median(self._cloud_ms)), 3)
        v['cloud_ms_samples'] = len(self._cloud_ms)
        if self._timing:
            age, t_in = self._arrival
            self.get_logger().info(f'cloud {out.stamp_ns}: received {age:.1f} ms after its '
                                   f'stamp, transform {v["transform_ms"]} ms, publish '
                                   f'{v["publish_ms"]} ms, done '
                                   f'{(time.perf_counter() - t_in) * 1e3:.1f} ms after receipt')

    # --- inputs ---------------------------------------------------------------------------

    def _on_info(self, msg) -> None:
        import json

        try:
            info = json.loads(msg.data)
            self.core.set_exposure(int(info['stamp_ns']), int(info['exposure_ns']),
                                   t_arrival=time.monotonic(), scan_id=info.get('scan_id'))
        except (ValueError, KeyError, TypeError):
            return

    def _on_clock(self, msg) -> None:
        now_wall, t_ns = time.monotonic(), msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        last_ns, last_wall = self.core.clock_ns, self._last_clock_wall
        if last_ns is not None and last_wall is not None and t_ns > last_ns and \
                now_wall - last_wall > 1e-3:
            rate = (t_ns - last_ns) / 1e9 / (now_wall - last_wall)
            prev = self._clock_rate if self._clock_rate_seen else rate   # first: as measured
            self._clock_rate = min(0.8 * prev + 0.2 * rate, CLOCK_RATE_MAX)
            self._clock_rate_seen = True
        self._last_clock_wall = now_wall
        self.core.observe_clock(t_ns)

    def _now_ns(self) -> int | None:
        """The node's clock for the pose-lead check; None in sim time before any /clock.

        In sim time the newest /clock is extrapolated at its observed rate, plus
        :data:`CLOCK_LAG_ALLOWANCE_S` of wall time: /clock messages queue behind the poses
        in the executor, so at a sim rate of 50 a valid pose was 1.6 s "ahead" of the last
        /clock received (the demo lost a cloud to the pose gap that left).  A pose far
        ahead (the hour of the issue) is still refused."""
        if self._sim_time:
            if self.core.clock_ns is None or self._last_clock_wall is None:
                return self.core.clock_ns
            ahead_s = time.monotonic() - self._last_clock_wall + CLOCK_LAG_ALLOWANCE_S
            return self.core.clock_ns + int(self._clock_rate * ahead_s * 1e9)
        return self.get_clock().now().nanoseconds

    def _on_pose(self, raw: bytes) -> None:
        try:
            stamp_ns, frame, position, q_xyzw, cov = G.parse_pose_cdr(raw)
        except G.CloudRejected as e:
            self.core.drop(e.reason, e.detail)
            return
        self.core.add_pose(stamp_ns, frame, position, q_xyzw, cov, now_ns=self._now_ns())

    def _on_cloud(self, raw) -> None:       # bytes, or a memoryview (in-place take)
        if self._timing:   # wall clock - stamp: meaningful for live wall-clock stamps only
            sec, nsec = struct.unpack_from('<iI', raw, 4)
            self._arrival = ((time.time_ns() - sec * 10**9 - nsec) / 1e6, time.perf_counter())
        self.core.add_cloud(raw, t_arrival=time.monotonic())

    def _expire(self) -> None:
        self.core.expire(time.monotonic(), float(self.p['max_wait_s']))

    # --- configuration --------------------------------------------------------------------

    def _apply_params(self, new: dict) -> None:
        """A parameter change (checked against PARAMS already): new files are read first
        (an error refuses the change, naming the file), then the core's configuration is
        replaced; the read-only parameters never get here."""
        files = {k: new.get(k, self.p[k]) for k in ('calibration_file', 'field_file')}
        ext = None
        if any(k in new for k in files):
            try:
                frames = {k: new.get(k, self.p[k]) for k in ('scanner_frame', 'world_frame')}
                ext = load_extrinsics(files['calibration_file'], files['field_file'], **frames)
            except LsmetroError as e:
                self.get_logger().error(f'parameter change refused: {e}')
                raise
        self.p.update(new)
        cfg = self._config()
        if (cfg.precision, cfg.uncertainty) != (self.core.cfg.precision,
                                                self.core.cfg.uncertainty):
            self.core.transformers.clear()
        self.core.cfg = cfg
        self.core.poses.max_gap_ns = cfg.max_pose_gap_ns
        if ext is not None:
            self._swap(ext, 'parameter change')

    def _swap(self, ext: G.Extrinsics, why: str) -> None:
        self.core.extrinsics = ext     # a single reference assignment: never half-applied
        self._file_keys = {k: _file_key(v) for k, v in ext.sources.items()}
        self.core.counters['reloads'] = self.core.counters.get('reloads', 0) + 1
        self.get_logger().info(f'extrinsics reloaded ({why}): {ext.sources}')

    def _check_files(self) -> None:
        sources = self.core.extrinsics.sources
        keys = {k: _file_key(v) for k, v in sources.items()}
        if keys == self._file_keys:
            return
        try:
            ext = load_extrinsics(sources['calibration_file'], sources['field_file'],
                                  scanner_frame=self.p['scanner_frame'],
                                  world_frame=self.p['world_frame'])
        except LsmetroError as e:
            self._file_keys = keys     # report once per change, keep the old extrinsics
            c = self.core.counters
            c['reload_failed'] = c.get('reload_failed', 0) + 1
            self._reload_problem = f'reload failed, previous extrinsics kept: {e}'
            self.get_logger().error(self._reload_problem)
            return
        self._reload_problem = ''
        self._swap(ext, 'file replaced')

    def health(self, now: float) -> tuple[int, str]:
        """Level and message of the status at wall time ``now`` (monotonic s).

        WARN when, in sim time, no ``/clock`` arrived for ``clock_timeout_s``; WARN / ERROR
        when the clouds dropped or lost over the last ``health_window_s`` are more than
        ``drop_warn_ratio`` / ``drop_error_ratio`` of the clouds received or lost in it;
        WARN while a reload failed.
        """
        p, core = self.p, self.core
        level, why = C.Diagnostics.OK, []
        if self._sim_time:
            last = self._t_start if self._last_clock_wall is None else self._last_clock_wall
            if now - last > p['clock_timeout_s']:
                level = C.Diagnostics.WARN
                why.append('no /clock ' + ('yet' if self._last_clock_wall is None else
                                           f'for {now - last:.1f} s') + ' (use_sim_time)')
        s = self._health_samples
        s.append((now, core.counters['published'], core.cloud_drops()))
        while len(s) > 2 and now - s[1][0] >= p['health_window_s']:
            s.popleft()
        published, dropped = s[-1][1] - s[0][1], s[-1][2] - s[0][2]
        ratio = dropped / (published + dropped) if published + dropped else 0.0
        self.diag.values['drop_ratio'] = round(ratio, 4)
        if ratio > p['drop_error_ratio'] or ratio > p['drop_warn_ratio']:
            level = max(level, C.Diagnostics.ERROR if ratio > p['drop_error_ratio']
                        else C.Diagnostics.WARN)
            why.append(f'{dropped} of {published + dropped} clouds dropped over the last '
                       f'{now - s[0][0]:.0f} s ({100 * ratio:.1f} %)')
        if self._reload_problem:
            level = max(level, C.Diagnostics.WARN)
            why.append(self._reload_problem)
        return level, '; '.join(why) or 'running'

    def _publish_diagnostics(self) -> None:
        self.diag.values['pending'] = len(self.core.pending)
        self.diag.values['poses_buffered'] = len(self.core.poses)
        self.diag.values['announced_waiting'] = len(self.core.announced)
        self.diag.set(*self.health(time.monotonic()))
        self.diag.publish()


def main(args=None) -> int:
    return C.run_node(GlobalizerNode, args)     # with nodes/_dds.prepare


if __name__ == '__main__':
    raise SystemExit(main())
