"""The wire format: serialised ``sensor_msgs/PointCloud2`` and
``geometry_msgs/PoseWithCovarianceStamped`` (classic CDR, little-endian, as rmw_fastrtps
and rosbag2 carry them), and the one PointField table of the package.

* :func:`parse_pointcloud2_cdr` / :func:`build_pointcloud2_cdr`: the byte layout of a
  serialised PointCloud2, so that a node can work on the bytes DDS hands it and publish
  bytes without building a Python message object for a million-point cloud.
* :func:`check_cloud`: validation of a cloud's layout (raises :class:`CloudRejected` with a
  reason code of :data:`REASONS`).
* :func:`parse_pose_cdr` / :func:`pose_with_covariance_cdr`: the pose message.
* :class:`FieldInfo` (one PointField), :func:`dtype_from_fields`,
  :func:`fields_from_dtype`: PointField layouts <-> numpy structured dtypes (also
  re-exported by :mod:`lsmetro_ros.io.pointcloud2`, whose ``FieldSpec`` is this class).

Why hand-written parsers and not rosbags' ``deserialize_cdr`` (``lsmetro bench cdr
--json``, this machine, medians): a 1M-point PointCloud2 (16 MB) parses in 13 µs here
(header only, the data a zero-copy view) against 12.3 ms for rosbags, which copies the
data (949x); at 20k points 13 µs vs 47 µs (3.6x); a PoseWithCovarianceStamped 8.9 µs vs
20.6 µs (2.3x). Both measurably win on the node's per-message path, so both stay; rosbags
still reads everything else (io/bag.py).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from lsmetro_ros.errors import InputError, LsmetroError

#: Why a cloud or a pose was not used (the keys of the drop counters).
REASONS = {
    # clouds
    'malformed': 'the serialised message cannot be parsed as a PointCloud2',
    'no_xyz': 'the cloud has no x, y and z fields',
    'duplicate_field': 'two fields of one name (which one is x?)',
    'overlapping_fields': 'two fields share bytes (e.g. x, y and z at one offset)',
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
    'clock_reset': 'waiting for its pose when the clock jumped back (the buffers were reset)',
    'lost': 'a scan announced on /scanner/info whose cloud never arrived (lost in transport)',
    'dds_lost': 'a cloud the RMW reported lost (QoS message-lost event), no /scanner/info',
    # poses
    'pose_malformed': 'the serialised message cannot be parsed as a pose',
    'pose_unknown_frame': 'the pose is in a frame the field file does not hold',
    'pose_nonfinite': 'NaN or infinity in the pose',
    'pose_non_unit_quaternion': 'the orientation is not a unit quaternion',
    'pose_bad_covariance': 'the covariance is not symmetric positive semi-definite',
    'pose_duplicate_stamp': 'a pose with the same stamp was already received',
    'pose_out_of_order': 'a pose older than the newest one received',
    'pose_future': 'a pose stamped more than max_pose_lead_s ahead of the node clock',
}


class CloudRejected(LsmetroError):
    """A cloud or pose that cannot be used; ``reason`` is a key of :data:`REASONS`."""

    def __init__(self, reason: str, detail: str = ''):
        self.reason, self.detail = reason, detail
        super().__init__(f'{reason}: {detail or REASONS.get(reason, "")}')


# --- PointCloud2 on the wire ---------------------------------------------------------------

_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')

# sensor_msgs/PointField datatypes: the package's one table (code -> numpy format, size)
INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)
NP_FORMAT = {INT8: 'i1', UINT8: 'u1', INT16: 'i2', UINT16: 'u2', INT32: 'i4', UINT32: 'u4',
             FLOAT32: 'f4', FLOAT64: 'f8'}
DATATYPE_SIZE = {k: np.dtype(v).itemsize for k, v in NP_FORMAT.items()}
_CODE_OF_DTYPE = {np.dtype('<' + v): k for k, v in NP_FORMAT.items()}


@dataclass
class FieldInfo:
    """One PointField: name, byte offset, datatype code 1..8, count.

    Anything with these four attributes (an rclpy or rosbags PointField) is accepted
    wherever a FieldInfo is.
    """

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
        """Number of points (width x height)."""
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


# --- PointField layouts <-> numpy dtypes ---------------------------------------------------

def dtype_from_fields(fields, point_step: int, *, is_bigendian: bool = False) -> np.dtype:
    """The numpy structured dtype (itemsize ``point_step``) of a PointCloud2 layout.

    Raises :class:`lsmetro_ros.errors.InputError` for a big-endian cloud, an unknown
    datatype, a field past ``point_step`` or two fields of one name.
    """
    if is_bigendian:
        raise InputError('is_bigendian', 'a little-endian cloud', 'big-endian')
    names, formats, offsets = [], [], []
    for f in fields:
        if f.datatype not in NP_FORMAT:
            raise InputError(f'field {f.name!r}', 'a PointField datatype 1..8', f.datatype)
        if f.name in names:
            raise InputError(f'field {f.name!r}', 'one field of each name', 'two')
        base = np.dtype('<' + NP_FORMAT[f.datatype])
        fmt = base if f.count == 1 else np.dtype((base, (f.count,)))
        if f.offset + fmt.itemsize > point_step:
            raise InputError('point_step', f'>= {f.offset + fmt.itemsize} for field '
                             f'{f.name!r}', point_step)
        names.append(f.name)
        formats.append(fmt)
        offsets.append(f.offset)
    return np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                     'itemsize': point_step})


def fields_from_dtype(dtype: np.dtype) -> list[FieldInfo]:
    """PointField specs of a structured dtype (packed or padded)."""
    out = []
    for name in dtype.names:
        sub, off = dtype.fields[name][:2]
        base, shape = (sub.base, sub.shape) if sub.shape else (sub, ())
        code = _CODE_OF_DTYPE.get(base.newbyteorder('<'))
        if code is None:
            raise InputError(f'field {name!r}', 'a PointField-compatible dtype', str(base))
        out.append(FieldInfo(name, off, code, int(np.prod(shape)) if shape else 1))
    return out


# --- validation of a cloud -----------------------------------------------------------------

def check_cloud(h: CloudHeader, *, frame_id: str | None = None) -> None:
    """Raise :class:`CloudRejected` if the cloud's layout cannot be globalized."""
    if frame_id is not None and h.frame_id != frame_id:
        raise CloudRejected('wrong_frame', f'frame_id {h.frame_id!r}, expected {frame_id!r}')
    if h.is_bigendian:
        raise CloudRejected('big_endian')
    names = {}
    for f in h.fields:
        if f.name in names:
            raise CloudRejected('duplicate_field', f'two fields named {f.name!r}')
        names[f.name] = f
    for c in 'xyz':
        if c not in names:
            raise CloudRejected('no_xyz', f'fields {[f.name for f in h.fields]}')
        f = names[c]
        if f.datatype not in (7, 8) or f.count != 1:
            raise CloudRejected('bad_xyz_type', f'field {c!r} datatype {f.datatype} count '
                                f'{f.count}')
    for f in h.fields:
        size = DATATYPE_SIZE.get(f.datatype)
        if size is None:
            raise CloudRejected('malformed', f'field {f.name!r} datatype {f.datatype}')
        if f.offset + size * max(f.count, 1) > h.point_step:
            raise CloudRejected('bad_point_step', f'point_step {h.point_step} < end of field '
                                f'{f.name!r} ({f.offset + size * f.count})')
    spans = sorted((f.offset, f.offset + DATATYPE_SIZE[f.datatype] * max(f.count, 1), f.name)
                   for f in h.fields)
    end, a = -1, ''
    for start, stop, b in spans:
        if start < end:
            raise CloudRejected('overlapping_fields', f'fields {a!r} and {b!r} share bytes '
                                f'{start}..{min(end, stop) - 1}')
        if stop > end:
            end, a = stop, b
    if h.height > 1 and h.row_step != h.width * h.point_step:
        raise CloudRejected('bad_row_step', f'row_step {h.row_step} != width {h.width} * '
                            f'point_step {h.point_step}')
    if h.height <= 1 and h.row_step not in (h.width * h.point_step, 0):
        raise CloudRejected('bad_row_step', f'row_step {h.row_step} != width {h.width} * '
                            f'point_step {h.point_step}')
    if h.data_nbytes != h.n_points * h.point_step:
        raise CloudRejected('bad_data_length', f'{h.data_nbytes} bytes, expected {h.width} x '
                            f'{h.height} x {h.point_step} = {h.n_points * h.point_step}')


# --- poses on the wire ---------------------------------------------------------------------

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
