"""Scanner clouds into the world frame, fast, with first-order uncertainty.

The chain (frames as DESIGN.md)::

    T_world_scanner = T_world_station @ T_station_ics(t) @ T_ics_scanner

``T_world_station`` is from the field file (``station`` is ``tracker_<k>`` or ``igps``),
``T_station_ics(t)`` from the pose stream interpolated at the cloud's stamp, and
``T_ics_scanner`` from the calibration file; each comes with a 6x6 covariance (REP 103
order, parent-frame perturbation, m and rad), composed to first order by
:func:`lsmetro_ros.core.se3.compose_covariance`.

Pieces, all numpy, no ROS:

* :func:`parse_pointcloud2_cdr` / :func:`build_pointcloud2_cdr`: the byte layout of a
  serialised ``sensor_msgs/PointCloud2`` (classic CDR, little-endian, as rmw_fastrtps and
  rosbag2 carry it), so that a node can work on the bytes DDS hands it and publish bytes,
  without building a Python message object for a million-point cloud.
* :func:`check_cloud`: validation of a cloud's layout (raises :class:`CloudRejected` with a
  reason code).
* :class:`CloudTransformer`: the transform of one input layout into the output layout,
  float64 x y z (``precision``), the input's other fields passed through, optional
  ``sigma_x/y/z`` or ``cov_xx..cov_zz`` fields; it works in cache-sized blocks on strided
  views of the input buffer and writes into the output buffer (no per-point Python).
* :func:`check_pose`, :class:`PoseBuffer`: validation of pose messages, SLERP + linear
  interpolation within a maximum gap (never extrapolating) and the stability gate of
  RLSHS Sec. 2.1 (the pose must stay within a motion threshold over the exposure window).
* :func:`scanner_pose_world`: the composed pose and covariance.

Reason codes (the node counts drops by these, on ``/diagnostics``): see :data:`REASONS`.
"""
from __future__ import annotations

import struct
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from lsmetro_ros.core import _affine_jit
from lsmetro_ros.core.se3 import (
    boxminus_fast,
    compose_covariance,
    interpolate_pose_fast,
    skew,
)
from lsmetro_ros.errors import InputError, LsmetroError

__all__ = [
    'REASONS', 'CloudRejected', 'CloudHeader', 'parse_pointcloud2_cdr', 'build_pointcloud2_cdr',
    'pointcloud2_cdr_size', 'check_cloud', 'CloudTransformer', 'check_pose', 'PoseSample',
    'PoseBuffer', 'scanner_pose_world', 'point_cov_coefficients', 'Extrinsics',
    'GlobalizerConfig', 'GlobalCloud', 'Globalizer', 'OutputBuffers', 'parse_pose_cdr',
    'pose_with_covariance_cdr',
]

#: Why a cloud or a pose was not used (the keys of the drop counters).
REASONS = {
    # clouds
    'malformed': 'the serialised message cannot be parsed as a PointCloud2',
    'no_xyz': 'the cloud has no x, y and z fields',
    'bad_xyz_type': 'x, y or z is not a float32/float64 scalar field',
    'bad_point_step': 'point_step smaller than the fields it holds',
    'bad_row_step': 'row_step is not width * point_step',
    'bad_data_length': 'len(data) is not width * height * point_step',
    'big_endian': 'is_bigendian is set',
    'nonfinite': 'NaN or infinite coordinates',
    'wrong_frame': 'the cloud is not in the scanner frame',
    'no_pose': 'no pose brackets the stamp (pose stream absent, stopped or too old)',
    'pose_gap': 'the bracketing poses are further apart than max_pose_gap',
    'unstable': 'the pose moved more than the stability threshold over the exposure',
    'queue_full': 'too many clouds waiting for their pose',
    'lost': 'a scan announced on /scanner/info whose cloud never arrived (lost in transport)',
    # poses
    'pose_malformed': 'the serialised message cannot be parsed as a pose',
    'pose_unknown_frame': 'the pose is in a frame the field file does not hold',
    'pose_nonfinite': 'NaN or infinity in the pose',
    'pose_non_unit_quaternion': 'the orientation is not a unit quaternion',
    'pose_bad_covariance': 'the covariance is not symmetric positive semi-definite',
    'pose_duplicate_stamp': 'a pose with the same stamp was already received',
    'pose_out_of_order': 'a pose older than the newest one received',
}


class CloudRejected(LsmetroError):
    """A cloud or pose that cannot be used; ``reason`` is a key of :data:`REASONS`."""

    def __init__(self, reason: str, detail: str = ''):
        self.reason, self.detail = reason, detail
        super().__init__(f'{reason}: {detail or REASONS.get(reason, "")}')


# --- PointCloud2 on the wire ---------------------------------------------------------------

_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_DTYPE_SIZE = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 8: 8}
_NP = {1: 'i1', 2: 'u1', 3: 'i2', 4: 'u2', 5: 'i4', 6: 'u4', 7: 'f4', 8: 'f8'}
_CODE = {'f4': 7, 'f8': 8}


@dataclass
class FieldInfo:
    """One PointField (name, byte offset, datatype code 1..8, count)."""

    name: str
    offset: int
    datatype: int
    count: int = 1


@dataclass
class CloudHeader:
    """A parsed PointCloud2 (everything but the data, which ``data_offset`` locates)."""

    stamp_ns: int
    frame_id: str
    height: int
    width: int
    fields: list[FieldInfo]
    is_bigendian: bool
    point_step: int
    row_step: int
    data_offset: int
    data_nbytes: int
    is_dense: bool

    @property
    def n_points(self) -> int:
        return self.width * self.height


def _align(pos: int, n: int) -> int:
    # CDR alignment is relative to the end of the 4-byte encapsulation header
    return pos + (-(pos - 4)) % n


def _read_string(buf, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if n == 0 or pos + n > len(buf):
        raise CloudRejected('malformed', f'string of length {n} at byte {pos - 4}')
    s = bytes(buf[pos:pos + n - 1]).decode('utf-8', 'replace')
    return s, pos + n


def parse_pointcloud2_cdr(buf) -> CloudHeader:
    """Parse a serialised ``sensor_msgs/PointCloud2`` (bytes-like, classic CDR).

    Raises :class:`CloudRejected` (``malformed``) if the bytes are not one; the data
    itself is not validated here (see :func:`check_cloud`).
    """
    buf = memoryview(buf).cast('B') if not isinstance(buf, (bytes, bytearray)) else buf
    try:
        if len(buf) < 4 or buf[0] != 0 or buf[1] not in (0, 1):
            raise CloudRejected('malformed', 'not a CDR encapsulation header')
        if buf[1] != 1:
            raise CloudRejected('malformed', 'big-endian CDR encapsulation')
        sec, nsec = _STAMP.unpack_from(buf, 4)
        frame_id, pos = _read_string(buf, 12)
        pos = _align(pos, 4)
        height, width, nfields = struct.unpack_from('<III', buf, pos)
        pos += 12
        if nfields > 4096:
            raise CloudRejected('malformed', f'{nfields} fields')
        fields = []
        for _ in range(nfields):
            name, pos = _read_string(buf, pos)
            pos = _align(pos, 4)
            (offset,) = _U32.unpack_from(buf, pos)
            datatype = buf[pos + 4]
            pos = _align(pos + 5, 4)
            (count,) = _U32.unpack_from(buf, pos)
            pos += 4
            fields.append(FieldInfo(name, offset, datatype, count))
        is_bigendian = bool(buf[pos])
        pos = _align(pos + 1, 4)
        point_step, row_step, ndata = struct.unpack_from('<III', buf, pos)
        pos += 12
        if pos + ndata > len(buf):
            raise CloudRejected('malformed', f'data of {ndata} bytes past the end of the message')
        is_dense = bool(buf[pos + ndata]) if pos + ndata < len(buf) else False
    except (struct.error, IndexError):
        raise CloudRejected('malformed', 'truncated message') from None
    return CloudHeader(sec * 1_000_000_000 + nsec, frame_id, height, width, fields, is_bigendian,
                       point_step, row_step, pos, ndata, is_dense)


def _header_bytes(stamp_ns: int, frame_id: str, height: int, width: int, fields,
                  point_step: int, data_nbytes: int) -> bytearray:
    out = bytearray(b'\x00\x01\x00\x00')

    def pad(n):
        out.extend(b'\x00' * ((-(len(out) - 4)) % n))

    def string(s):
        b = s.encode('utf-8') + b'\x00'
        out.extend(_U32.pack(len(b)))
        out.extend(b)

    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    out.extend(_STAMP.pack(sec, nsec))
    string(frame_id)
    pad(4)
    out.extend(struct.pack('<III', height, width, len(fields)))
    for f in fields:
        string(f.name)
        pad(4)
        out.extend(_U32.pack(f.offset))
        out.append(f.datatype)
        pad(4)
        out.extend(_U32.pack(f.count))
    out.append(0)  # is_bigendian
    pad(4)
    out.extend(struct.pack('<III', point_step, point_step * width, data_nbytes))
    return out


def pointcloud2_cdr_size(frame_id: str, fields, n_points: int, point_step: int) -> int:
    """Size in bytes of the serialised PointCloud2 (height 1) that
    :func:`build_pointcloud2_cdr` makes."""
    return len(_header_bytes(0, frame_id, 1, n_points, fields, point_step, 0)) + \
        n_points * point_step + 1


def build_pointcloud2_cdr(*, stamp_ns: int, frame_id: str, fields, n_points: int,
                          point_step: int, is_dense: bool = True, out=None):
    """A serialised PointCloud2 (height 1) with its data left to fill.

    Returns ``(message, data)``: ``message`` is a writable buffer (``out`` if given: a
    writable bytes-like of :func:`pointcloud2_cdr_size` bytes, else a new ``bytearray``),
    ``data`` the ``uint8`` numpy view of its ``n_points * point_step`` data bytes.
    """
    head = _header_bytes(stamp_ns, frame_id, 1, n_points, fields, point_step,
                         n_points * point_step)
    size = len(head) + n_points * point_step + 1
    msg = bytearray(size) if out is None else out
    view = np.frombuffer(msg, dtype=np.uint8)
    if view.size != size:
        raise InputError('out', f'a buffer of {size} bytes', f'{view.size} bytes')
    view[:len(head)] = np.frombuffer(bytes(head), dtype=np.uint8)
    view[size - 1] = 1 if is_dense else 0
    return msg, view[len(head):size - 1]


# --- validation of a cloud -----------------------------------------------------------------

def check_cloud(h: CloudHeader, *, frame_id: str | None = None) -> None:
    """Raise :class:`CloudRejected` if the cloud's layout cannot be globalized."""
    if frame_id is not None and h.frame_id != frame_id:
        raise CloudRejected('wrong_frame', f'frame_id {h.frame_id!r}, expected {frame_id!r}')
    if h.is_bigendian:
        raise CloudRejected('big_endian')
    names = {f.name: f for f in h.fields}
    for c in 'xyz':
        if c not in names:
            raise CloudRejected('no_xyz', f'fields {[f.name for f in h.fields]}')
        f = names[c]
        if f.datatype not in (7, 8) or f.count != 1:
            raise CloudRejected('bad_xyz_type', f'field {c!r} datatype {f.datatype} count '
                                f'{f.count}')
    for f in h.fields:
        size = _DTYPE_SIZE.get(f.datatype)
        if size is None:
            raise CloudRejected('malformed', f'field {f.name!r} datatype {f.datatype}')
        if f.offset + size * max(f.count, 1) > h.point_step:
            raise CloudRejected('bad_point_step', f'point_step {h.point_step} < end of field '
                                f'{f.name!r} ({f.offset + size * f.count})')
    if h.height > 1 and h.row_step != h.width * h.point_step:
        raise CloudRejected('bad_row_step', f'row_step {h.row_step} != width {h.width} * '
                            f'point_step {h.point_step}')
    if h.height <= 1 and h.row_step not in (h.width * h.point_step, 0):
        raise CloudRejected('bad_row_step', f'row_step {h.row_step} != width {h.width} * '
                            f'point_step {h.point_step}')
    if h.data_nbytes != h.n_points * h.point_step:
        raise CloudRejected('bad_data_length', f'{h.data_nbytes} bytes, expected {h.width} x '
                            f'{h.height} x {h.point_step} = {h.n_points * h.point_step}')


# --- per-point covariance as a quadratic in the rotated point -----------------------------

_MONOMIALS = 10  # 1, qx, qy, qz, qx^2, qy^2, qz^2, qx qy, qx qz, qy qz
_COV_ENTRIES = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def point_cov_coefficients(cov_world_scanner, R_world_scanner,
                           cov_points_scanner=None) -> np.ndarray:
    """(6, 10) coefficients ``W``: the covariance entries xx xy xz yy yz zz (m^2) of a point
    ``p_world = R p_scanner + t`` are ``W @ m(q)``, with ``q = R p_scanner`` (m, world axes)
    and ``m(q) = [1, qx, qy, qz, qx^2, qy^2, qz^2, qx qy, qx qz, qy qz]``.

    Exactly the first-order propagation of :func:`lsmetro_ros.core.se3.point_covariance_from_pose`
    (pose covariance 6x6, parent-frame perturbation) plus ``R C R^T`` for the scanner's
    own noise ``cov_points_scanner`` (3x3, m^2, scanner axes), written as a polynomial so
    that a block of points is one small matrix product.
    """
    S = np.asarray(cov_world_scanner, dtype=np.float64)
    if S.shape != (6, 6):
        raise InputError('cov_world_scanner', 'a 6x6 covariance', f'shape {S.shape}')
    R = np.asarray(R_world_scanner, dtype=np.float64)
    A, B, C = S[:3, :3], S[:3, 3:], S[3:, 3:]
    E = [skew(e) for e in np.eye(3)]          # [q]x = sum_a q_a E_a
    const = A.copy()
    if cov_points_scanner is not None:
        Cp = np.asarray(cov_points_scanner, dtype=np.float64)
        const = const + R @ Cp @ R.T
    # cov(q) = A - B S^T - S B^T + S C S^T with S = [q]x
    lin = [-(B @ E[a].T) - (E[a] @ B.T) for a in range(3)]
    quad = {(a, b): E[a] @ C @ E[b].T for a in range(3) for b in range(3)}
    W = np.zeros((6, _MONOMIALS))
    for k, (i, j) in enumerate(_COV_ENTRIES):
        W[k, 0] = const[i, j]
        for a in range(3):
            W[k, 1 + a] = lin[a][i, j]
            W[k, 4 + a] = quad[(a, a)][i, j]
        W[k, 7] = quad[(0, 1)][i, j] + quad[(1, 0)][i, j]
        W[k, 8] = quad[(0, 2)][i, j] + quad[(2, 0)][i, j]
        W[k, 9] = quad[(1, 2)][i, j] + quad[(2, 1)][i, j]
    return W


# --- the transform ---------------------------------------------------------------------------

_COV_NAMES = ('cov_xx', 'cov_xy', 'cov_xz', 'cov_yy', 'cov_yz', 'cov_zz')
_SIGMA_NAMES = ('sigma_x', 'sigma_y', 'sigma_z')
_UNCERTAINTY = ('none', 'sigma', 'covariance')


def _widest(*values: int) -> int:
    for w in (8, 4, 2, 1):
        if all(v % w == 0 for v in values):
            return w
    return 1


class CloudTransformer:
    """The transform of clouds of one input layout into the world-frame output layout.

    Output layout: ``x y z`` of ``precision`` (``'f8'`` default or ``'f4'``) at offsets 0,
    s, 2s; then the uncertainty fields (``uncertainty='sigma'``: ``sigma_x sigma_y
    sigma_z`` float32, m, standard deviations along the world axes;
    ``'covariance'``: ``cov_xx cov_xy cov_xz cov_yy cov_yz cov_zz`` float32, m^2); then
    every other input field, unchanged, each aligned to its element size; point_step padded
    to a multiple of 4 (the CDR data itself starts 4 mod 8, so 8 would align nothing).

    ``input_fields`` are :class:`FieldInfo` (or anything with name, offset, datatype,
    count) of an input that passed :func:`check_cloud`.
    """

    def __init__(self, input_fields, input_point_step: int, *, precision: str = 'f8',
                 uncertainty: str = 'none', block: int = 16384):
        if precision not in _CODE:
            raise InputError('precision', "'f8' or 'f4'", repr(precision))
        if uncertainty not in _UNCERTAINTY:
            raise InputError('uncertainty', f'one of {_UNCERTAINTY}', repr(uncertainty))
        self.precision, self.uncertainty = precision, uncertainty
        self.block = int(block)
        self.in_step = int(input_point_step)
        fin = {f.name: f for f in input_fields}
        self.in_xyz = [(fin[c].offset, _NP[fin[c].datatype]) for c in 'xyz']
        s = np.dtype(precision).itemsize
        out = [FieldInfo(c, k * s, _CODE[precision]) for k, c in enumerate('xyz')]
        pos = 3 * s
        unames = {'none': (), 'sigma': _SIGMA_NAMES, 'covariance': _COV_NAMES}[uncertainty]
        self.unc_offset = pos
        for name in unames:
            out.append(FieldInfo(name, pos, 7))
            pos += 4
        segments = []   # (in_offset, out_offset, nbytes) of passed-through fields
        for f in sorted(input_fields, key=lambda f: f.offset):
            if f.name in ('x', 'y', 'z') or f.name in unames:
                continue
            size = _DTYPE_SIZE[f.datatype]
            pos += (-pos) % size
            out.append(FieldInfo(f.name, pos, f.datatype, f.count))
            segments.append([f.offset, pos, size * max(f.count, 1)])
            pos += size * max(f.count, 1)
        self.out_step = pos + (-pos) % 4
        self.out_fields = out
        merged = []
        for seg in segments:      # merge fields adjacent in both layouts into one copy
            if merged and merged[-1][0] + merged[-1][2] == seg[0] and \
                    merged[-1][1] + merged[-1][2] == seg[1]:
                merged[-1][2] += seg[2]
            else:
                merged.append(list(seg))
        self.copies = []
        for i_off, o_off, nb in merged:
            w = _widest(i_off, o_off, nb, self.in_step, self.out_step)
            self.copies.append((i_off // w, o_off // w, nb // w, np.dtype(f'<u{w}')))
        self._scratch = None
        #: the compiled one-pass loop (core/_affine_jit.py) for float32/float64 x y z
        #: without uncertainty fields; the numpy block loop otherwise
        self.use_jit = all(np.dtype('<' + d) in _affine_jit.JIT_INPUT_TYPES
                           for _, d in self.in_xyz)

    # The steps below run once per block of ``block`` points, on strided views: the input
    # block is read once (stays in cache for the pass-through copies), the output written
    # once. numpy does the arithmetic (3x4 affine as one matrix product).

    def _views(self, data_in, data_out, n):
        inp = np.frombuffer(data_in, dtype=np.uint8, count=n * self.in_step) \
            if not isinstance(data_in, np.ndarray) else data_in.reshape(-1)[:n * self.in_step]
        if not isinstance(data_out, np.ndarray):
            data_out = np.frombuffer(data_out, dtype=np.uint8)
        out = data_out.reshape(-1)[:n * self.out_step]
        if out.size != n * self.out_step or inp.size != n * self.in_step:
            raise InputError('data', f'{n} points', f'{inp.size} / {out.size} bytes')
        return inp, out

    @staticmethod
    def _field_view(buf, n, step, offset, dtype):
        """(n,) strided view of one scalar field; buf is a uint8 array of n * step bytes."""
        dt = np.dtype(dtype)
        return np.ndarray((n,), dtype=dt, buffer=buf, offset=offset, strides=(step,))

    def transform(self, data_in, data_out, n_points: int, T_world_scanner, *,
                  cov_world_scanner=None, cov_points_scanner=None) -> bool:
        """Write the world-frame cloud of ``n_points`` input points into ``data_out``.

        ``data_in``: bytes-like of ``n_points * input_point_step`` bytes (the input cloud's
        data); ``data_out``: writable bytes-like of ``n_points * out_step`` bytes.
        ``T_world_scanner``: 4x4 (m). ``cov_world_scanner`` (6x6) and
        ``cov_points_scanner`` (3x3, m^2, scanner axes) feed the uncertainty fields (zero
        if not given). Returns False (``data_out`` then holds garbage) if any input
        coordinate is NaN or infinite.
        """
        n = int(n_points)
        inp, out = self._views(data_in, data_out, n)
        T = np.asarray(T_world_scanner, dtype=np.float64)
        M = np.ascontiguousarray(T[:3, :4])         # [R | t]
        R = M[:, :3]
        W = None
        if self.uncertainty != 'none':
            cov6 = np.zeros((6, 6)) if cov_world_scanner is None else cov_world_scanner
            W = point_cov_coefficients(cov6, R, cov_points_scanner)
            if self.uncertainty == 'sigma':
                W = W[[0, 3, 5]]
            W = np.ascontiguousarray(W)
        b = self.block
        if self._scratch is None or self._scratch[0].shape[1] < b:
            self._scratch = (np.empty((4, b)), np.empty((3, b)), np.empty((_MONOMIALS, b)),
                             np.empty((6, b)))
        X, Y, F, V = self._scratch
        X[3] = 1.0
        F[0] = 1.0
        in_xyz = [self._field_view(inp, n, self.in_step, o, d) for o, d in self.in_xyz]
        s = np.dtype(self.precision).itemsize
        out_xyz = np.ndarray((n, 3), dtype=np.dtype(self.precision), buffer=out,
                             strides=(self.out_step, s))
        n_unc = 0 if W is None else W.shape[0]
        out_unc = None
        if n_unc:
            out_unc = np.ndarray((n, n_unc), dtype=np.float32, buffer=out,
                                 offset=self.unc_offset, strides=(self.out_step, 4))
        copies = []
        for i_off, o_off, cnt, dt in self.copies:
            w = dt.itemsize
            src = np.ndarray((n, cnt), dtype=dt, buffer=inp, offset=i_off * w,
                             strides=(self.in_step, w))
            dst = np.ndarray((n, cnt), dtype=dt, buffer=out, offset=o_off * w,
                             strides=(self.out_step, w))
            copies.append((src, dst))
        if n_unc == 0 and self.use_jit and _affine_jit.ready():
            first = copies[0] if copies else (None, None)
            finite = _affine_jit.affine_into(*in_xyz, M, out_xyz, *first)
            for src, dst in copies[1:]:
                np.copyto(dst, src)
            return finite
        finite = True
        matmul, copyto, isfinite = np.matmul, np.copyto, np.isfinite
        for s0 in range(0, n, b):
            s1 = min(n, s0 + b)
            m = s1 - s0
            Xm = X[:, :m]
            for k in range(3):
                copyto(Xm[k], in_xyz[k][s0:s1])
            if not isfinite(Xm[:3].sum()):
                finite = False
                break
            Ym = Y[:, :m]
            matmul(M, Xm, out=Ym)
            for k in range(3):
                copyto(out_xyz[s0:s1, k], Ym[k])
            if n_unc:
                Fm = F[:, :m]
                q = Fm[1:4]              # R p: world axes, relative to the scanner origin
                np.subtract(Ym, M[:, 3:4], out=q)
                np.multiply(q, q, out=Fm[4:7])
                np.multiply(q[0], q[1], out=Fm[7])
                np.multiply(q[0], q[2], out=Fm[8])
                np.multiply(q[1], q[2], out=Fm[9])
                Vm = V[:n_unc, :m]
                matmul(W, Fm, out=Vm)
                if self.uncertainty == 'sigma':
                    np.maximum(Vm, 0.0, out=Vm)
                    np.sqrt(Vm, out=Vm)
                for k in range(n_unc):
                    copyto(out_unc[s0:s1, k], Vm[k], casting='same_kind')
            for src, dst in copies:
                copyto(dst[s0:s1], src[s0:s1])
        return finite

    def output_dtype(self) -> np.dtype:
        """numpy structured dtype of the output layout (itemsize ``out_step``)."""
        names, formats, offsets = [], [], []
        for f in self.out_fields:
            base = np.dtype('<' + _NP[f.datatype])
            names.append(f.name)
            formats.append(base if f.count == 1 else np.dtype((base, (f.count,))))
            offsets.append(f.offset)
        return np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                         'itemsize': self.out_step})


# --- poses -------------------------------------------------------------------------------------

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


def parse_pose_cdr(buf) -> tuple[int, str, np.ndarray, np.ndarray, np.ndarray]:
    """``(stamp_ns, frame_id, position (3,), q_xyzw (4,), covariance (36,))`` of a serialised
    ``geometry_msgs/PoseWithCovarianceStamped``; raises :class:`CloudRejected`
    (``pose_malformed``) on bytes that are not one."""
    try:
        if len(buf) < 4 or buf[0] != 0 or buf[1] != 1:
            raise CloudRejected('pose_malformed', 'not a little-endian CDR message')
        sec, nsec = _STAMP.unpack_from(buf, 4)
        frame, pos = _read_string(buf, 12)
        pos += (-(pos - 4)) % 8
        vals = np.frombuffer(buf, dtype='<f8', count=43, offset=pos)
    except (struct.error, ValueError, CloudRejected) as e:
        raise CloudRejected('pose_malformed', str(e)) from None
    return sec * 1_000_000_000 + nsec, frame, vals[:3], vals[3:7], vals[7:]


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
        return self._samples[-1].stamp_ns if self._samples else None

    def clear(self) -> None:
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
    """

    def __init__(self, extrinsics: Extrinsics, config: GlobalizerConfig, *, emit, on_drop=None):
        self.extrinsics, self.cfg = extrinsics, config
        self.emit, self.on_drop = emit, on_drop
        self.poses = PoseBuffer(max_gap_ns=config.max_pose_gap_ns,
                                keep_ns=config.pose_history_ns)
        self.pending: deque = deque()        # (t_arrival, header, raw)
        self.exposures: dict[int, int] = {}  # cloud stamp -> exposure (from /scanner/info)
        self.announced: dict[int, float] = {}   # announced cloud stamps not yet seen
        self.counters: dict[str, int] = {'published': 0}
        self.transformers: dict = {}
        self.buffers = OutputBuffers()
        self.last_process_s = 0.0
        self._seen: deque = deque(maxlen=64)     # stamps of the clouds received lately

    def drop(self, reason: str, detail: str = '') -> None:
        key = f'dropped_{reason}'
        self.counters[key] = self.counters.get(key, 0) + 1
        if self.on_drop is not None:
            self.on_drop(reason, detail)

    def set_exposure(self, stamp_ns: int, exposure_ns: int, *, t_arrival: float = 0.0) -> None:
        """A scan announced (``/scanner/info``): its exposure (overrides the config's), and a
        cloud to expect: one that never arrives is counted ``lost`` (:meth:`expire`)."""
        stamp_ns = int(stamp_ns)
        self.exposures[stamp_ns] = int(exposure_ns)
        while len(self.exposures) > 256:
            self.exposures.pop(next(iter(self.exposures)))
        if stamp_ns not in self._seen:
            self.announced[stamp_ns] = t_arrival
        while len(self.announced) > 256:
            self.announced.pop(next(iter(self.announced)))
            self.drop('lost', 'more than 256 announced clouds missing')

    def add_pose(self, stamp_ns: int, frame: str, position, q_xyzw, covariance) -> bool:
        """Validate and buffer one pose of ``ics`` in ``frame``; process waiting clouds.
        Returns False if the pose was dropped."""
        try:
            if frame not in self.extrinsics.stations:
                raise CloudRejected('pose_unknown_frame', f'{frame!r} not in the field')
            self.poses.add(check_pose(stamp_ns, frame, position, q_xyzw, covariance))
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
            if len(self.poses) and h.stamp_ns - half < self.poses._samples[0].stamp_ns:
                self.drop('no_pose', f'cloud stamp {h.stamp_ns} ns before the oldest pose')
                continue
            if not self.poses.ready(h.stamp_ns, half):
                keep.append(item)
                continue
            self._globalize(h, raw)
        self.pending = keep

    def transformer(self, h: CloudHeader) -> CloudTransformer:
        key = (tuple((f.name, f.offset, f.datatype, f.count) for f in h.fields), h.point_step)
        tr = self.transformers.get(key)
        if tr is None:
            if len(self.transformers) > 16:
                self.transformers.clear()
            tr = self.transformers[key] = CloudTransformer(
                h.fields, h.point_step, precision=self.cfg.precision,
                uncertainty=self.cfg.uncertainty)
        return tr

    def _globalize(self, h: CloudHeader, raw) -> None:
        import time

        t0 = time.perf_counter()
        ext, cfg = self.extrinsics, self.cfg     # one consistent set per cloud
        try:
            look = self.poses.lookup(h.stamp_ns, exposure_ns=self._exposure_ns(h.stamp_ns),
                                     max_motion_m=cfg.max_motion_m,
                                     max_motion_rad=cfg.max_motion_rad,
                                     max_chi2=cfg.max_chi2)
            T_ws, cov_ws = scanner_pose_world(ext, look.station, look.T, look.cov)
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
        self.emit(GlobalCloud(h.stamp_ns, msg, n, T_ws, cov_ws, look.station, look.motion_m))


def pose_with_covariance_cdr(*, stamp_ns: int, frame_id: str, T, covariance) -> bytes:
    """Serialised ``geometry_msgs/PoseWithCovarianceStamped`` (classic CDR, little-endian)
    of ``T`` (4x4 T_frame_child, m) and its 6x6 covariance (REP 103)."""
    from lsmetro_ros.core.se3 import q_xyzw_from_R

    T = np.asarray(T, dtype=np.float64)
    cov = np.asarray(covariance, dtype=np.float64).reshape(36)
    out = bytearray(b'\x00\x01\x00\x00')
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    out.extend(_STAMP.pack(sec, nsec))
    name = frame_id.encode('utf-8') + b'\x00'
    out.extend(_U32.pack(len(name)))
    out.extend(name)
    out.extend(b'\x00' * ((-(len(out) - 4)) % 8))
    out.extend(struct.pack('<7d', *T[:3, 3], *q_xyzw_from_R(T[:3, :3])))
    out.extend(cov.astype('<f8').tobytes())
    return bytes(out)
