"""Pose samples of ``ics`` in a station frame: validation, interpolation, the stability gate.

* :func:`check_pose`: validation of a pose message's numbers (``pose_*`` reasons).
* :class:`PoseBuffer`: one station's time-ordered samples; SLERP + linear interpolation
  within a maximum gap (never extrapolating) and the stability gate of RLSHS Sec. 2.1 (the
  pose must stay within a motion threshold over the exposure window).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from lsmetro_ros.core.cdr import CloudRejected
from lsmetro_ros.core.se3 import boxminus_fast, interpolate_pose_fast


@dataclass
class PoseSample:
    """One validated pose of ``ics`` in ``frame`` at ``stamp_ns``: 4x4 and 6x6 covariance."""

    stamp_ns: int
    frame: str
    T: np.ndarray
    cov: np.ndarray


_COV_OK: dict[bytes, bool] = {}   # covariances already validated (streams repeat theirs)


def _R_from_unit_q(x: float, y: float, z: float, w: float) -> np.ndarray:
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def check_pose(stamp_ns: int, frame: str, position, q_xyzw, covariance, *,
               q_tol: float = 1e-6, cov_tol: float = 1e-9) -> PoseSample:
    """Validate one pose message's numbers; raise :class:`CloudRejected` (``pose_*``).

    ``position`` (3,) m, ``q_xyzw`` (4,), ``covariance`` 36 or 6x6 (REP 103, m and rad).
    A quaternion whose norm differs from 1 by more than ``q_tol`` is refused; the
    covariance must be finite, symmetric and have no eigenvalue below ``-cov_tol`` times
    its largest magnitude (checked once per distinct covariance: a stream that repeats
    its covariance costs one eigen-decomposition).
    """
    p = np.asarray(position, dtype=np.float64).reshape(3)
    q = np.asarray(q_xyzw, dtype=np.float64).reshape(4)
    cov = np.asarray(covariance, dtype=np.float64).reshape(6, 6)
    if not (np.isfinite(p).all() and np.isfinite(q).all()):
        raise CloudRejected('pose_nonfinite')
    norm = float(np.sqrt(q @ q))
    if abs(norm - 1.0) > q_tol:
        raise CloudRejected('pose_non_unit_quaternion', f'|q| = {norm:.9g}')
    key = cov.tobytes()
    if key not in _COV_OK:
        if not np.isfinite(cov).all():
            raise CloudRejected('pose_nonfinite', 'covariance')
        scale = max(float(np.abs(cov).max()), 1e-300)
        if np.abs(cov - cov.T).max() > cov_tol * scale:
            raise CloudRejected('pose_bad_covariance', 'not symmetric')
        eig = np.linalg.eigvalsh(cov)
        if eig.min() < -cov_tol * scale:
            raise CloudRejected('pose_bad_covariance', f'eigenvalue {eig.min():.3g}')
        if len(_COV_OK) > 1024:
            _COV_OK.clear()
        _COV_OK[key] = True
    x, y, z, w = (q / norm).tolist()
    T = np.eye(4)
    T[:3, :3] = _R_from_unit_q(x, y, z, w)
    T[:3, 3] = p
    return PoseSample(int(stamp_ns), str(frame), T, cov)


@dataclass
class PoseLookup:
    """The pose at a cloud's stamp: ``T_station_ics`` 4x4, covariance 6x6, ``station``."""

    T: np.ndarray
    cov: np.ndarray
    station: str
    motion_m: float = 0.0
    motion_rad: float = 0.0
    chi2: float = 0.0


class PoseBuffer:
    """Time-ordered pose samples of one stream; interpolation and the stability gate.

    ``max_gap_ns``: the bracketing poses of a stamp may be at most this far apart.
    ``keep_ns``: how much history to keep behind the newest pose.
    """

    def __init__(self, *, max_gap_ns: int, keep_ns: int = 10_000_000_000):
        self.max_gap_ns, self.keep_ns = int(max_gap_ns), int(keep_ns)
        self._samples: deque[PoseSample] = deque()

    def __len__(self) -> int:
        return len(self._samples)

    @property
    def newest_ns(self) -> int | None:
        """Stamp of the newest sample (None when empty)."""
        return self._samples[-1].stamp_ns if self._samples else None

    def clear(self) -> None:
        """Forget every sample."""
        self._samples.clear()

    def add(self, sample: PoseSample) -> None:
        """Append a sample; a duplicate or older stamp raises :class:`CloudRejected`.

        A pose in another frame than the buffer's (another tracker station) restarts
        the buffer: poses of two stations are never interpolated together.
        """
        if self._samples:
            last = self._samples[-1]
            if sample.frame != last.frame:
                self._samples.clear()
            elif sample.stamp_ns == last.stamp_ns:
                raise CloudRejected('pose_duplicate_stamp', f'stamp {sample.stamp_ns} ns')
            elif sample.stamp_ns < last.stamp_ns:
                raise CloudRejected('pose_out_of_order', f'stamp {sample.stamp_ns} ns < '
                                    f'{last.stamp_ns} ns')
        self._samples.append(sample)
        while self._samples and self._samples[0].stamp_ns < sample.stamp_ns - self.keep_ns:
            self._samples.popleft()

    def ready(self, stamp_ns: int, half_window_ns: int = 0) -> bool:
        """True once a pose at or after ``stamp_ns + half_window_ns`` is in the buffer
        (a lookup then has all it will ever get)."""
        return bool(self._samples) and self._samples[-1].stamp_ns >= stamp_ns + half_window_ns

    def _bracket(self, t_ns: int) -> tuple[int, int]:
        s = self._samples
        lo, hi = 0, len(s) - 1
        if not s or t_ns < s[0].stamp_ns or t_ns > s[-1].stamp_ns:
            raise CloudRejected('no_pose', f'stamp {t_ns} ns outside the pose buffer')
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if s[mid].stamp_ns <= t_ns:
                lo = mid
            else:
                hi = mid
        return lo, hi

    def interpolate(self, t_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """``(T, cov)`` at ``t_ns``: SLERP + linear between the bracketing samples.

        Raises :class:`CloudRejected`: ``no_pose`` outside the buffer (never extrapolates),
        ``pose_gap`` if the bracketing samples are more than ``max_gap_ns`` apart. The
        covariance is the linear blend of the two samples' (conservative for correlated
        neighbours; an exact sample is returned as is).
        """
        s = self._samples
        lo, hi = self._bracket(int(t_ns))
        a, b = s[lo], s[hi]
        if a.stamp_ns == t_ns:
            return a.T, a.cov
        if b.stamp_ns == t_ns:
            return b.T, b.cov
        if b.stamp_ns - a.stamp_ns > self.max_gap_ns:
            raise CloudRejected('pose_gap', f'{(b.stamp_ns - a.stamp_ns) / 1e6:.1f} ms between '
                                f'poses > {self.max_gap_ns / 1e6:.1f} ms')
        alpha = (t_ns - a.stamp_ns) / (b.stamp_ns - a.stamp_ns)
        return interpolate_pose_fast(a.T, b.T, alpha), (1 - alpha) * a.cov + alpha * b.cov

    def lookup(self, stamp_ns: int, *, exposure_ns: int = 0, max_motion_m: float = np.inf,
               max_motion_rad: float = np.inf, max_chi2: float = np.inf) -> PoseLookup:
        """The pose at ``stamp_ns`` after the stability gate over the exposure window.

        The window is ``stamp_ns +- exposure_ns / 2``. The gate looks at the pose samples
        from the last one at or before the window's start to the first one at or after its
        end (the tracker's stability check before and after a scan, RLSHS Sec. 2.1): between
        each consecutive pair the motion ``delta = boxminus(T_b, T_a)`` must stay within
        ``max_motion_m`` (translation) and ``max_motion_rad`` (rotation angle), and its
        Mahalanobis distance ``delta^T (cov_a + cov_b)^-1 delta`` within ``max_chi2``
        (motion beyond the poses' own noise; chi-square with 6 degrees of freedom), and no
        two are more than ``max_gap_ns`` apart. Raises :class:`CloudRejected`
        (``no_pose``, ``pose_gap``, ``unstable``).
        """
        stamp_ns = int(stamp_ns)
        T, cov = self.interpolate(stamp_ns)
        half = max(int(exposure_ns) // 2, 0)
        t0, t1 = stamp_ns - half, stamp_ns + half
        self.interpolate(t0)
        self.interpolate(t1)
        s = self._samples
        lo = self._bracket(t0)[0]             # last sample at or before the window's start
        l1, h1 = self._bracket(t1)
        hi = l1 if s[l1].stamp_ns == t1 else h1   # first sample at or after its end
        motion_m = motion_rad = chi2 = 0.0
        for i in range(lo, hi):
            a, b = s[i], s[i + 1]
            if b.stamp_ns - a.stamp_ns > self.max_gap_ns:
                raise CloudRejected('pose_gap', f'{(b.stamp_ns - a.stamp_ns) / 1e6:.1f} ms '
                                    f'between poses > {self.max_gap_ns / 1e6:.1f} ms')
            d = boxminus_fast(b.T, a.T)
            motion_m = max(motion_m, float(np.linalg.norm(d[:3])))
            motion_rad = max(motion_rad, float(np.linalg.norm(d[3:])))
            if np.isfinite(max_chi2):
                C = a.cov + b.cov
                try:
                    chi2 = max(chi2, float(d @ np.linalg.solve(C, d)))
                except np.linalg.LinAlgError:
                    chi2 = max(chi2, float(d @ np.linalg.pinv(C) @ d))
        if motion_m > max_motion_m or motion_rad > max_motion_rad or chi2 > max_chi2:
            raise CloudRejected('unstable', f'{motion_m * 1e6:.1f} um / {motion_rad * 1e6:.1f} '
                                f'urad, chi2 {chi2:.1f} between poses over the exposure '
                                f'(limits {max_motion_m * 1e6:.1f} um / '
                                f'{max_motion_rad * 1e6:.1f} urad / chi2 {max_chi2:.1f})')
        return PoseLookup(T, cov, s[0].frame, motion_m, motion_rad, chi2)


class StationPoses:
    """One :class:`PoseBuffer` per station frame (the pose message's ``frame_id``).

    Two stations interleaved on one pose topic (two trackers measuring the same ICS) are
    kept apart: their poses are never interpolated together, and neither makes the other
    ``pose_out_of_order``. ``max_gap_ns`` and ``keep_ns`` apply to every station.
    """

    def __init__(self, *, max_gap_ns: int, keep_ns: int = 10_000_000_000):
        self._max_gap_ns, self.keep_ns = int(max_gap_ns), int(keep_ns)
        self.buffers: dict[str, PoseBuffer] = {}

    @property
    def max_gap_ns(self) -> int:
        """The largest gap between two samples that is interpolated across (ns)."""
        return self._max_gap_ns

    @max_gap_ns.setter
    def max_gap_ns(self, value: int) -> None:
        self._max_gap_ns = int(value)
        for b in self.buffers.values():
            b.max_gap_ns = self._max_gap_ns

    def __len__(self) -> int:
        return sum(len(b) for b in self.buffers.values())

    def __getitem__(self, station: str) -> PoseBuffer:
        return self.buffers[station]

    def newest_ns(self, station: str) -> int | None:
        """Stamp of the newest pose of ``station`` (None before its first)."""
        b = self.buffers.get(station)
        return None if b is None else b.newest_ns

    def clear(self) -> None:
        """Forget every station's samples."""
        self.buffers.clear()

    def add(self, sample: PoseSample) -> None:
        """Append ``sample`` to its station's buffer (:meth:`PoseBuffer.add`)."""
        b = self.buffers.get(sample.frame)
        if b is None:
            b = self.buffers[sample.frame] = PoseBuffer(max_gap_ns=self._max_gap_ns,
                                                        keep_ns=self.keep_ns)
        b.add(sample)

    def ready_stations(self, stamp_ns: int, half_window_ns: int = 0) -> list[str]:
        """The stations with a pose at or after ``stamp_ns + half_window_ns``, sorted."""
        return sorted(k for k, b in self.buffers.items() if b.ready(stamp_ns, half_window_ns))

    def all_newer_than(self, t_ns: int) -> bool:
        """True if there are poses and every station's oldest pose is after ``t_ns`` (a
        cloud whose window starts at ``t_ns`` can never be bracketed)."""
        return bool(self.buffers) and all(b._samples and b._samples[0].stamp_ns > t_ns
                                          for b in self.buffers.values())
