"""Scanner clouds into the world frame, fast, with first-order uncertainty.

The chain (frames as docs/conventions.md)::

    T_world_scanner = T_world_station @ T_station_ics(t) @ T_ics_scanner

``T_world_station`` is from the field file (``station`` is ``tracker_<k>`` or ``igps``),
``T_station_ics(t)`` from the pose stream interpolated at the cloud's stamp, and
``T_ics_scanner`` from the calibration file; each comes with a 6x6 covariance (REP 103
order, parent-frame perturbation, m and rad), composed to first order by
:func:`lsmetro_ros.core.se3.compose_covariance`.

:class:`Globalizer` is the whole pipeline, shared by the node and the offline command; the
pieces are :mod:`lsmetro_ros.core.cdr` (the wire format), :mod:`.pose_buffer` and
:mod:`.cloud_transform`. Reason codes (the drop counters): :data:`lsmetro_ros.core.cdr.REASONS`.
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from lsmetro_ros.core.cdr import (
    CloudHeader,
    CloudRejected,
    build_pointcloud2_cdr,
    check_cloud,
    parse_pointcloud2_cdr,
    pointcloud2_cdr_size,
)
from lsmetro_ros.core.cloud_transform import CloudTransformer
from lsmetro_ros.core.pose_buffer import StationPoses, check_pose
from lsmetro_ros.core.se3 import compose_covariance

# --- the composed pose ---------------------------------------------------------------------

@dataclass
class Extrinsics:
    """The calibration and field in force: applied as one object, swapped whole on reload.

    ``T_ics_scanner`` 4x4 with ``cov_ics_scanner`` 6x6; ``stations`` maps a station frame
    (``tracker_1``, ``igps``) to ``(T_world_station, cov_world_station)``.
    """

    T_ics_scanner: np.ndarray
    cov_ics_scanner: np.ndarray
    stations: dict[str, tuple[np.ndarray, np.ndarray]]
    sources: dict[str, str] = field(default_factory=dict)

    @classmethod
    def from_files(cls, calibration, fld, sources: dict[str, str] | None = None) -> Extrinsics:
        """From :class:`lsmetro_ros.io.extrinsics.Calibration` and ``Field`` objects."""
        return cls(np.asarray(calibration.T_ics_scanner, dtype=np.float64),
                   np.asarray(calibration.covariance, dtype=np.float64),
                   {k: (np.asarray(s.T_world_station, dtype=np.float64),
                        np.asarray(s.covariance, dtype=np.float64))
                    for k, s in fld.stations.items()},
                   dict(sources or {}))


def scanner_pose_world(ext: Extrinsics, station: str, T_station_ics, cov_station_ics,
                       ) -> tuple[np.ndarray, np.ndarray]:
    """``T_world_scanner`` (4x4) and its 6x6 covariance (world-frame perturbation).

    ``T_world_scanner = T_world_station @ T_station_ics @ T_ics_scanner``, the three
    covariances independent, composed to first order. Raises :class:`CloudRejected`
    (``pose_unknown_frame``) if ``station`` is not in the field.
    """
    if station not in ext.stations:
        raise CloudRejected('pose_unknown_frame', f'{station!r} not in the field '
                            f'({sorted(ext.stations)})')
    T_ws, cov_ws = ext.stations[station]
    T_wi, cov_wi = compose_covariance(T_ws, cov_ws, T_station_ics, cov_station_ics)
    return compose_covariance(T_wi, cov_wi, ext.T_ics_scanner, ext.cov_ics_scanner)


# --- the whole pipeline, shared by the node and the offline command ------------------------

#: announced clouds (``/scanner/info``) waiting for their cloud, at most
_MAX_ANNOUNCED = 4096


@dataclass
class GlobalizerConfig:
    """Settings of :class:`Globalizer` (SI units; times in ns)."""

    scanner_frame: str = 'scanner'
    world_frame: str = 'world'
    precision: str = 'f8'
    uncertainty: str = 'none'
    scanner_sigma_m: float = 0.0
    max_pose_gap_ns: int = 3_000_000_000
    exposure_ns: int = 0
    max_motion_m: float = 200e-6
    max_motion_rad: float = 5e-3
    max_chi2: float = 22.46      # chi-square, 6 dof, p = 0.999
    max_pending: int = 16
    pose_history_ns: int = 10_000_000_000
    #: a pose stamped more than this after the clock given to :meth:`Globalizer.add_pose`
    #: is ``pose_future`` (None: no limit)
    max_pose_lead_ns: int | None = 1_000_000_000


@dataclass
class GlobalCloud:
    """One output: the serialised world-frame cloud and the pose used for it.

    ``message`` is only valid inside the ``emit`` callback (its buffer is reused).
    """

    stamp_ns: int
    message: bytearray
    n_points: int
    T_world_scanner: np.ndarray
    cov_world_scanner: np.ndarray
    station: str
    motion_m: float


class OutputBuffers:
    """Reusable output messages by size (no large allocation and page faults per cloud)."""

    def __init__(self, keep: int = 2):
        self._bufs: dict[int, bytearray] = {}
        self.keep = keep

    def get(self, size: int) -> bytearray:
        """The buffer of ``size`` bytes, made on first use (the oldest of ``keep`` goes)."""
        buf = self._bufs.get(size)
        if buf is None:
            if len(self._bufs) >= self.keep:
                self._bufs.pop(next(iter(self._bufs)))
            buf = self._bufs[size] = bytearray(size)
        return buf


class Globalizer:
    """Serialised scanner clouds + validated poses -> serialised world-frame clouds.

    Feed it in arrival order: :meth:`add_pose` (the numbers of one pose message) and
    :meth:`add_cloud` (the CDR bytes of one PointCloud2). A cloud waits until a pose at or
    after the end of its exposure window is in (never extrapolating), then goes out
    through ``emit(GlobalCloud)``; anything not used goes to ``on_drop(reason, detail)`` and
    :attr:`counters` (``dropped_<reason>``). :meth:`expire` drops clouds that waited too
    long, :meth:`flush` all that still wait (end of a bag). ``extrinsics`` may be replaced
    between calls (:attr:`extrinsics` is read once per cloud).

    Poses are kept per station (the pose's frame): a cloud is globalized with the station
    whose poses are ready for it, and if two are, the one whose composed
    ``T_world_scanner`` has the smaller position variance (trace). An empty cloud (width or
    height 0) is published empty (counted ``published`` and ``empty``). A clock that jumps
    back (:meth:`observe_clock`) or a pose stream that restarts (a pose older than the
    newest of its station by more than ``pose_history_ns``) resets the pose buffers and the
    waiting clouds (:meth:`reset`: counted ``resets``, the clouds ``dropped_clock_reset``,
    ``on_reset(why)`` called), as tf2 clears its buffer on a jump back.
    """

    def __init__(self, extrinsics: Extrinsics, config: GlobalizerConfig, *, emit, on_drop=None,
                 on_reset=None):
        self.extrinsics, self.cfg = extrinsics, config
        self.emit, self.on_drop, self.on_reset = emit, on_drop, on_reset
        self.poses = StationPoses(max_gap_ns=config.max_pose_gap_ns,
                                  keep_ns=config.pose_history_ns)
        self.pending: deque = deque()        # (t_arrival, header, raw)
        self.exposures: dict[int, int] = {}  # cloud stamp -> exposure (from /scanner/info)
        self.announced: dict[int, float] = {}   # announced cloud stamps not yet seen
        self.counters: dict[str, int] = {'published': 0}
        self.transformers: dict = {}
        self.buffers = OutputBuffers()
        self.last_process_s = 0.0
        self.clock_ns: int | None = None         # the newest clock seen (observe_clock)
        self._seen: deque = deque(maxlen=64)     # stamps of the clouds received lately
        self._last_scan_id: int | None = None

    def _count(self, key: str, n: int = 1) -> None:
        self.counters[key] = self.counters.get(key, 0) + n

    def drop(self, reason: str, detail: str = '') -> None:
        """Count a dropped cloud under ``reason`` and tell ``on_drop``."""
        self._count(f'dropped_{reason}')
        if self.on_drop is not None:
            self.on_drop(reason, detail)

    def cloud_drops(self) -> int:
        """Clouds counted dropped or lost so far (every ``dropped_<reason>`` but the poses')."""
        return sum(v for k, v in self.counters.items()
                   if k.startswith('dropped_') and not k.startswith('dropped_pose_'))

    def reset(self, why: str) -> None:
        """Forget every pose and drop every waiting cloud (``clock_reset``): after a jump
        back in time neither matches the new time line."""
        self._count('resets')
        self.poses.clear()
        while self.pending:
            _, h, _ = self.pending.popleft()
            self.drop('clock_reset', f'cloud of stamp {h.stamp_ns} ns waiting when {why}')
        if self.on_reset is not None:
            self.on_reset(why)

    def observe_clock(self, now_ns: int) -> bool:
        """The node's clock (``/clock`` in sim time): a value before the previous one is a
        jump back, which :meth:`reset` s the buffers. Returns True on a reset."""
        now_ns = int(now_ns)
        jumped = self.clock_ns is not None and now_ns < self.clock_ns
        if jumped:
            self.reset(f'the clock jumped back by {(self.clock_ns - now_ns) / 1e9:.3f} s '
                       f'(to {now_ns / 1e9:.3f} s)')
        self.clock_ns = now_ns
        return jumped

    def set_exposure(self, stamp_ns: int, exposure_ns: int, *, t_arrival: float = 0.0,
                     scan_id=None) -> None:
        """A scan announced (``/scanner/info``): its exposure (overrides the config's), and a
        cloud to expect: one that never arrives is counted ``lost`` (:meth:`expire`).
        ``scan_id`` (an int, if the announcement has one): a gap in the ids is counted
        ``info_gaps`` (announcements lost: the clouds of those scans cannot be accounted)."""
        stamp_ns = int(stamp_ns)
        self._count('announced')
        if isinstance(scan_id, int):
            if self._last_scan_id is not None and scan_id > self._last_scan_id + 1:
                self._count('info_gaps', scan_id - self._last_scan_id - 1)
            self._last_scan_id = scan_id
        self.exposures[stamp_ns] = int(exposure_ns)
        while len(self.exposures) > _MAX_ANNOUNCED:
            self.exposures.pop(next(iter(self.exposures)))
        if stamp_ns not in self._seen:
            self.announced[stamp_ns] = t_arrival
        while len(self.announced) > _MAX_ANNOUNCED:
            self.announced.pop(next(iter(self.announced)))
            self.drop('lost', f'more than {_MAX_ANNOUNCED} announced clouds missing')

    def add_pose(self, stamp_ns: int, frame: str, position, q_xyzw, covariance, *,
                 now_ns: int | None = None) -> bool:
        """Validate and buffer one pose of ``ics`` in ``frame``; process waiting clouds.
        ``now_ns``: the node's clock, if it has one (a pose stamped more than
        ``max_pose_lead_ns`` after it is ``pose_future``). Returns False if the pose was
        dropped."""
        try:
            if frame not in self.extrinsics.stations:
                raise CloudRejected('pose_unknown_frame', f'{frame!r} not in the field')
            lead = self.cfg.max_pose_lead_ns
            if now_ns is not None and lead is not None and stamp_ns - now_ns > lead:
                raise CloudRejected('pose_future', f'stamp {stamp_ns / 1e9:.3f} s is '
                                    f'{(stamp_ns - now_ns) / 1e9:.3f} s ahead of the clock '
                                    f'(max_pose_lead_s {lead / 1e9:g})')
            sample = check_pose(stamp_ns, frame, position, q_xyzw, covariance)
            newest = self.poses.newest_ns(frame)
            if newest is not None and sample.stamp_ns < newest - self.cfg.pose_history_ns:
                self.reset(f'the pose stream of {frame} jumped back by '
                           f'{(newest - sample.stamp_ns) / 1e9:.3f} s')
            self.poses.add(sample)
        except CloudRejected as e:
            self.drop(e.reason, e.detail)
            return False
        self._process()
        return True

    def add_cloud(self, raw, *, t_arrival: float = 0.0) -> bool:
        """Validate one serialised cloud and queue it; process. False if it was dropped."""
        try:
            h = parse_pointcloud2_cdr(raw)
            self._seen.append(h.stamp_ns)
            self.announced.pop(h.stamp_ns, None)
            check_cloud(h, frame_id=self.cfg.scanner_frame)
        except CloudRejected as e:
            self.drop(e.reason, e.detail)
            return False
        if len(self.pending) >= self.cfg.max_pending:
            self.pending.popleft()
            self.drop('queue_full')
        self.pending.append((t_arrival, h, raw))
        self._process()
        return True

    def expire(self, now: float, max_wait: float) -> None:
        """Drop (``no_pose``) the clouds that arrived more than ``max_wait`` before ``now``;
        count (``lost``) the announced clouds not received within ``2 max_wait``."""
        while self.pending and now - self.pending[0][0] > max_wait:
            _, h, _ = self.pending.popleft()
            self.drop('no_pose', f'no pose after stamp {h.stamp_ns} ns within {max_wait} s')
        for stamp, t in list(self.announced.items()):
            if now - t > 2 * max_wait:
                del self.announced[stamp]
                self.drop('lost', f'cloud of stamp {stamp} ns announced, never received')

    def flush(self) -> None:
        """Drop (``no_pose``) every cloud still waiting for its pose, count (``lost``) every
        announced cloud not received."""
        while self.pending:
            _, h, _ = self.pending.popleft()
            self.drop('no_pose', f'no pose after stamp {h.stamp_ns} ns')
        for stamp in list(self.announced):
            del self.announced[stamp]
            self.drop('lost', f'cloud of stamp {stamp} ns announced, never received')

    def _exposure_ns(self, stamp_ns: int) -> int:
        return self.exposures.get(stamp_ns, self.cfg.exposure_ns)

    def _process(self) -> None:
        keep = deque()
        while self.pending:
            item = self.pending.popleft()
            _, h, raw = item
            half = self._exposure_ns(h.stamp_ns) // 2
            if self.poses.all_newer_than(h.stamp_ns - half):
                self.drop('no_pose', f'cloud stamp {h.stamp_ns} ns before the oldest pose')
                continue
            stations = self.poses.ready_stations(h.stamp_ns, half)
            if not stations:
                keep.append(item)
                continue
            self._globalize(h, raw, stations)
        self.pending = keep

    def transformer(self, h: CloudHeader) -> CloudTransformer:
        """The cached transformer of ``h``'s point layout (built on first use)."""
        key = (tuple((f.name, f.offset, f.datatype, f.count) for f in h.fields), h.point_step)
        tr = self.transformers.get(key)
        if tr is None:
            if len(self.transformers) > 16:
                self.transformers.clear()
            tr = self.transformers[key] = CloudTransformer(
                h.fields, h.point_step, precision=self.cfg.precision,
                uncertainty=self.cfg.uncertainty)
        return tr

    def _pose_for(self, h: CloudHeader, stations: list[str], ext: Extrinsics):
        """The lookup and composed pose of the best station of ``stations`` (the smallest
        position variance); raises the first station's :class:`CloudRejected` if none
        passes."""
        cfg, best, first = self.cfg, None, None
        for st in stations:
            try:
                look = self.poses[st].lookup(h.stamp_ns,
                                             exposure_ns=self._exposure_ns(h.stamp_ns),
                                             max_motion_m=cfg.max_motion_m,
                                             max_motion_rad=cfg.max_motion_rad,
                                             max_chi2=cfg.max_chi2)
                T_ws, cov_ws = scanner_pose_world(ext, look.station, look.T, look.cov)
            except CloudRejected as e:
                first = first or e
                continue
            var = float(np.trace(cov_ws[:3, :3]))
            if best is None or var < best[0]:
                best = (var, look, T_ws, cov_ws)
        if best is None:
            raise first
        return best[1:]

    def _globalize(self, h: CloudHeader, raw, stations: list[str]) -> None:
        t0 = time.perf_counter()
        ext, cfg = self.extrinsics, self.cfg     # one consistent set per cloud
        try:
            look, T_ws, cov_ws = self._pose_for(h, stations, ext)
        except CloudRejected as e:
            self.drop(e.reason, e.detail)
            return
        tr = self.transformer(h)
        n = h.n_points
        size = pointcloud2_cdr_size(cfg.world_frame, tr.out_fields, n, tr.out_step)
        msg, data = build_pointcloud2_cdr(stamp_ns=h.stamp_ns, frame_id=cfg.world_frame,
                                          fields=tr.out_fields, n_points=n,
                                          point_step=tr.out_step, out=self.buffers.get(size))
        src = memoryview(raw)[h.data_offset:h.data_offset + h.data_nbytes]
        s = float(cfg.scanner_sigma_m)
        cov_pts = np.eye(3) * s * s if s > 0 else None
        if not tr.transform(src, data, n, T_ws, cov_world_scanner=cov_ws,
                            cov_points_scanner=cov_pts):
            self.drop('nonfinite', f'cloud at {h.stamp_ns} ns')
            return
        self.last_process_s = time.perf_counter() - t0
        self.counters['published'] += 1
        if n == 0:
            self._count('empty')
        self.emit(GlobalCloud(h.stamp_ns, msg, n, T_ws, cov_ws, look.station, look.motion_m))
