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
import time
from collections import deque
from pathlib import Path

import numpy as np
import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from lsmetro_ros.core import globalize as G
from lsmetro_ros.errors import LsmetroError
from lsmetro_ros.nodes import _common as C

DEFAULTS = {
    'calibration_file': '',
    'field_file': '',
    'cloud_topic': '/scanner/points',
    'pose_topic': '/tracker/ics_pose',
    'output_topic': '/global/points',
    'pose_output_topic': '/global/scanner_pose',
    'info_topic': '/scanner/info',
    'scanner_frame': 'scanner',
    'world_frame': 'world',
    'output_precision': 'float64',
    'uncertainty': 'none',
    'scanner_sigma_m': 0.0,
    'max_pose_gap_s': 0.1,
    'exposure_s': 0.0,
    'stability_translation_m': 50e-6,
    'stability_rotation_rad': 50e-6,
    'max_wait_s': 1.0,
    'max_pending': 8,
    'pose_history_s': 10.0,
    'publish_scanner_pose': True,
    'diagnostics_period_s': 1.0,
    'reload_check_period_s': 1.0,
    'depth': 10,
}
_PRECISION = {'float64': 'f8', 'float32': 'f4'}


DDS_PROFILE = 'lsmetro_fastdds.xml'


def dds_profile_path() -> Path | None:
    """The package's Fast DDS transport profile (config/dds/), installed or in the source tree."""
    candidates = [Path(__file__).resolve().parents[2] / 'config' / 'dds' / DDS_PROFILE]
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.insert(0, Path(get_package_share_directory('lsmetro_ros')) / 'config' /
                          'dds' / DDS_PROFILE)
    except Exception:  # noqa: BLE001 - not installed as an ament package
        pass
    return next((c for c in candidates if c.is_file()), None)


def dds_profile_env() -> dict[str, str]:
    """``FASTDDS_DEFAULT_PROFILES_FILE`` of the package's profile, unless the user chose one
    (``FASTDDS_DEFAULT_PROFILES_FILE`` set) or opted out (``LSMETRO_DDS_PROFILE=none``),
    or the RMW is not Fast DDS; ``LSMETRO_DDS_PROFILE=PATH`` picks another file."""
    choice = os.environ.get('LSMETRO_DDS_PROFILE', '')
    if choice == 'none' or 'FASTDDS_DEFAULT_PROFILES_FILE' in os.environ:
        return {}
    if os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return {}
    path = Path(choice) if choice else dds_profile_path()
    return {'FASTDDS_DEFAULT_PROFILES_FILE': str(path)} if path else {}


def apply_dds_profile() -> None:
    """Put :func:`dds_profile_env` into this process' environment (before ``rclpy.init``)."""
    os.environ.update(dds_profile_env())


def load_extrinsics(calibration_file: str, field_file: str) -> G.Extrinsics:
    """Read both files (raises :class:`lsmetro_ros.errors.FileFormatError` naming the file)."""
    from lsmetro_ros.errors import FileFormatError
    from lsmetro_ros.io.extrinsics import read_calibration, read_field

    if not calibration_file:
        raise FileFormatError('<calibration_file>', 'parameter calibration_file is not set')
    if not field_file:
        raise FileFormatError('<field_file>', 'parameter field_file is not set')
    return G.Extrinsics.from_files(read_calibration(calibration_file), read_field(field_file),
                                   {'calibration_file': calibration_file,
                                    'field_file': field_file})


def _file_key(path: str):
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


class OutputBuffers:
    """Reusable output messages by size: a bytearray is written in place and published
    (rclpy copies it), so no 30 MB allocation and page faults per cloud."""

    def __init__(self, keep: int = 2):
        self._bufs: dict[int, bytearray] = {}
        self.keep = keep

    def get(self, size: int) -> bytearray:
        buf = self._bufs.get(size)
        if buf is None:
            if len(self._bufs) >= self.keep:
                self._bufs.pop(next(iter(self._bufs)))
            buf = self._bufs[size] = bytearray(size)
        return buf


def publish_serialized(pub, data) -> None:
    """Publish serialised CDR ``data`` (bytes or bytearray) without a bytes copy if rclpy
    accepts the buffer (its C++ side copies it anyway)."""
    if isinstance(data, bytes):
        pub.publish(data)
        return
    try:
        with pub.handle:
            pub.handle.publish_raw(data)
    except TypeError:
        pub.publish(bytes(data))


class GlobalizerNode(Node):
    """Raw clouds + poses -> core/globalize -> serialised world-frame clouds."""

    def __init__(self, **kwargs):
        super().__init__('globalizer', **kwargs)
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from sensor_msgs.msg import PointCloud2
        from std_msgs.msg import String

        C.use_sim_time_by_default(self)
        p = self.p = C.declare_params(self, DEFAULTS)
        if p['output_precision'] not in _PRECISION:
            raise LsmetroError(f"output_precision: expected 'float64' or 'float32', got "
                               f"{p['output_precision']!r}")
        if p['uncertainty'] not in ('none', 'sigma', 'covariance'):
            raise LsmetroError(f"uncertainty: expected 'none', 'sigma' or 'covariance', got "
                               f"{p['uncertainty']!r}")
        self.ext = load_extrinsics(p['calibration_file'], p['field_file'])  # refuse to start
        self._file_keys = {k: _file_key(v) for k, v in self.ext.sources.items()}
        self.poses = G.PoseBuffer(max_gap_ns=int(p['max_pose_gap_s'] * 1e9),
                                  keep_ns=int(p['pose_history_s'] * 1e9))
        self.pending: deque = deque()   # (t_received, header, raw bytes)
        self.exposures: dict[int, int] = {}
        self.transformers: dict = {}
        self.out_bufs = OutputBuffers()
        s = float(p['scanner_sigma_m'])
        self.cov_points_scanner = np.eye(3) * s * s if s > 0 else None
        self.diag = C.Diagnostics(self, 'globalizer')
        self.diag.counters['published'] = 0
        self._last_log = 0.0
        self._timing = bool(os.environ.get('LSMETRO_GLOBALIZER_TIMING'))
        self._unlogged: dict[str, int] = {}
        depth = int(p['depth'])
        self.pub = self.create_publisher(PointCloud2, p['output_topic'], C.qos_subscriber(depth))
        self.pose_pub = self.create_publisher(PoseWithCovarianceStamped, p['pose_output_topic'],
                                              C.qos_subscriber(depth))
        self.create_subscription(PointCloud2, p['cloud_topic'], self._on_cloud,
                                 C.qos_subscriber(depth), raw=True)
        self.create_subscription(PoseWithCovarianceStamped, p['pose_topic'], self._on_pose,
                                 C.qos_subscriber(1000))
        self.create_subscription(String, p['info_topic'], self._on_info, C.qos_subscriber(100))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(0.05, self._expire)
        self.create_timer(float(p['diagnostics_period_s']), self._publish_diagnostics)
        if p['reload_check_period_s'] > 0:
            self.create_timer(float(p['reload_check_period_s']), self._check_files)
        self.diag.set(C.Diagnostics.OK, 'running')
        self.get_logger().info(
            f"globalizer: {p['cloud_topic']} + {p['pose_topic']} -> {p['output_topic']} "
            f"({p['output_precision']}, uncertainty {p['uncertainty']}); calibration "
            f"{p['calibration_file']}, field {p['field_file']} (stations "
            f"{sorted(self.ext.stations)})")

    # --- drops -----------------------------------------------------------------------------

    def drop(self, reason: str, detail: str = '') -> None:
        """Count a drop by reason and log it (at most one log line per second, with counts)."""
        self.diag.count(f'dropped_{reason}')
        self._unlogged[reason] = self._unlogged.get(reason, 0) + 1
        now = time.monotonic()
        if now - self._last_log >= 1.0:
            counts = ', '.join(f'{k}: {v}' for k, v in sorted(self._unlogged.items()))
            self.get_logger().warning(f'dropped ({counts}); last: {reason}: '
                                      f'{detail or G.REASONS.get(reason, "")}')
            self._unlogged.clear()
            self._last_log = now

    # --- inputs ---------------------------------------------------------------------------

    def _on_info(self, msg) -> None:
        import json

        try:
            info = json.loads(msg.data)
            self.exposures[int(info['stamp_ns'])] = int(info['exposure_ns'])
        except (ValueError, KeyError, TypeError):
            return
        while len(self.exposures) > 200:
            self.exposures.pop(next(iter(self.exposures)))

    def _on_pose(self, msg) -> None:
        from lsmetro_ros.io.messages import stamp_to_ns

        try:
            p, o = msg.pose.pose.position, msg.pose.pose.orientation
            frame = msg.header.frame_id
            if frame not in self.ext.stations:
                raise G.CloudRejected('pose_unknown_frame', f'{frame!r}')
            sample = G.check_pose(stamp_to_ns(msg.header.stamp), frame, [p.x, p.y, p.z],
                                  [o.x, o.y, o.z, o.w], msg.pose.covariance)
            self.poses.add(sample)
        except G.CloudRejected as e:
            self.drop(e.reason, e.detail)
            return
        self._process()

    def _on_cloud(self, raw: bytes) -> None:
        try:
            h = G.parse_pointcloud2_cdr(raw)
            G.check_cloud(h, frame_id=self.p['scanner_frame'])
        except G.CloudRejected as e:
            self.drop(e.reason, e.detail)
            return
        if len(self.pending) >= int(self.p['max_pending']):
            self.pending.popleft()
            self.drop('queue_full')
        self.pending.append((time.monotonic(), h, raw))
        self._process()

    # --- processing ------------------------------------------------------------------------

    def _exposure_ns(self, stamp_ns: int) -> int:
        return self.exposures.get(stamp_ns, int(self.p['exposure_s'] * 1e9))

    def _process(self) -> None:
        keep = deque()
        while self.pending:
            item = self.pending.popleft()
            t_recv, h, raw = item
            half = self._exposure_ns(h.stamp_ns) // 2
            oldest = self.poses._samples[0].stamp_ns if len(self.poses) else None
            if oldest is not None and h.stamp_ns - half < oldest:
                self.drop('no_pose', f'cloud stamp {h.stamp_ns} ns before the oldest pose')
                continue
            if not self.poses.ready(h.stamp_ns, half):
                keep.append(item)
                continue
            self._globalize(h, raw)
        self.pending = keep

    def _expire(self) -> None:
        now = time.monotonic()
        wait = float(self.p['max_wait_s'])
        while self.pending and now - self.pending[0][0] > wait:
            _, h, _ = self.pending.popleft()
            self.drop('no_pose', f'no pose after stamp {h.stamp_ns} ns within {wait} s')

    def _transformer(self, h: G.CloudHeader) -> G.CloudTransformer:
        key = (tuple((f.name, f.offset, f.datatype, f.count) for f in h.fields), h.point_step)
        tr = self.transformers.get(key)
        if tr is None:
            if len(self.transformers) > 16:
                self.transformers.clear()
            tr = self.transformers[key] = G.CloudTransformer(
                h.fields, h.point_step, precision=_PRECISION[self.p['output_precision']],
                uncertainty=self.p['uncertainty'])
        return tr

    def _globalize(self, h: G.CloudHeader, raw: bytes) -> None:
        t0 = time.perf_counter()
        ext = self.ext   # one consistent set, even if a reload swaps it meanwhile
        p = self.p
        try:
            look = self.poses.lookup(h.stamp_ns, exposure_ns=self._exposure_ns(h.stamp_ns),
                                     max_motion_m=float(p['stability_translation_m']),
                                     max_motion_rad=float(p['stability_rotation_rad']))
            T_ws, cov_ws = G.scanner_pose_world(ext, look.station, look.T, look.cov)
        except G.CloudRejected as e:
            self.drop(e.reason, e.detail)
            return
        tr = self._transformer(h)
        n = h.n_points
        frame = p['world_frame']
        size = G.pointcloud2_cdr_size(frame, tr.out_fields, n, tr.out_step)
        buf = self.out_bufs.get(size)
        msg, data = G.build_pointcloud2_cdr(stamp_ns=h.stamp_ns, frame_id=frame,
                                            fields=tr.out_fields, n_points=n,
                                            point_step=tr.out_step, out=buf)
        src = memoryview(raw)[h.data_offset:h.data_offset + h.data_nbytes]
        if not tr.transform(src, data, n, T_ws, cov_world_scanner=cov_ws,
                            cov_points_scanner=self.cov_points_scanner):
            self.drop('nonfinite', f'cloud at {h.stamp_ns} ns')
            return
        t1 = time.perf_counter()
        publish_serialized(self.pub, msg)
        self.diag.values['publish_ms'] = round((time.perf_counter() - t1) * 1e3, 2)
        if p['publish_scanner_pose']:
            from lsmetro_ros.io.messages import pose_to_msg

            self.pose_pub.publish(pose_to_msg(T_ws, cov_ws, frame_id=frame,
                                              stamp_ns=h.stamp_ns))
        self.diag.count('published')
        dt = (time.perf_counter() - t0) * 1e3
        self.diag.values['process_ms'] = round(dt, 2)
        if self._timing:
            self.get_logger().info(f'cloud {h.stamp_ns}: {dt:.1f} ms, publish '
                                   f'{self.diag.values["publish_ms"]} ms')
        self.diag.values['last_stamp_ns'] = h.stamp_ns
        self.diag.values['last_motion_um'] = round(look.motion_m * 1e6, 3)

    # --- configuration --------------------------------------------------------------------

    def _on_set_parameters(self, params) -> SetParametersResult:
        new = {x.name: x.value for x in params}
        files = {k: new.get(k, self.p[k]) for k in ('calibration_file', 'field_file')}
        if any(k in new for k in files):
            try:
                ext = load_extrinsics(files['calibration_file'], files['field_file'])
            except LsmetroError as e:
                self.get_logger().error(f'parameter change refused: {e}')
                return SetParametersResult(successful=False, reason=str(e))
            self._swap(ext, 'parameter change')
        for k, v in new.items():
            if k in self.p and k not in ('calibration_file', 'field_file'):
                if k in ('output_precision', 'uncertainty'):
                    ok = (v in _PRECISION) if k == 'output_precision' else \
                        (v in ('none', 'sigma', 'covariance'))
                    if not ok:
                        return SetParametersResult(successful=False, reason=f'{k}: {v!r}')
                    self.transformers.clear()
                if k == 'scanner_sigma_m':
                    s = float(v)
                    self.cov_points_scanner = np.eye(3) * s * s if s > 0 else None
                if k == 'max_pose_gap_s':
                    self.poses.max_gap_ns = int(float(v) * 1e9)
                self.p[k] = v
        self.p.update(files)
        return SetParametersResult(successful=True)

    def _swap(self, ext: G.Extrinsics, why: str) -> None:
        self.ext = ext     # a single reference assignment: never half-applied
        self._file_keys = {k: _file_key(v) for k, v in ext.sources.items()}
        self.diag.count('reloads')
        self.get_logger().info(f'extrinsics reloaded ({why}): {ext.sources}')

    def _check_files(self) -> None:
        keys = {k: _file_key(v) for k, v in self.ext.sources.items()}
        if keys == self._file_keys:
            return
        try:
            ext = load_extrinsics(self.ext.sources['calibration_file'],
                                  self.ext.sources['field_file'])
        except LsmetroError as e:
            self._file_keys = keys     # report once per change, keep the old extrinsics
            self.diag.count('reload_failed')
            self.diag.set(C.Diagnostics.WARN, f'reload failed, previous extrinsics kept: {e}')
            self.get_logger().error(f'reload failed, previous extrinsics kept: {e}')
            return
        self.diag.set(C.Diagnostics.OK, 'running')
        self._swap(ext, 'file replaced')

    def _publish_diagnostics(self) -> None:
        self.diag.values['pending'] = len(self.pending)
        self.diag.values['poses_buffered'] = len(self.poses)
        self.diag.publish()


def main(args=None):
    import sys

    apply_dds_profile()
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = GlobalizerNode()
        except LsmetroError as e:
            print(f'error: globalizer: {e}', file=sys.stderr)
            return 1
        C.spin_until_shutdown(node)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
