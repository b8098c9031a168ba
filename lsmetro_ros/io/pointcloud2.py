"""PointCloud2 layout <-> numpy structured dtypes, without importing any message package.

Works on anything with the PointCloud2 fields' attributes (``name``, ``offset``,
``datatype``, ``count``): rclpy messages, rosbags messages, or :class:`FieldSpec`.
The data buffer is viewed, not copied: ``cloud_array(fields, point_step, data)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lsmetro_ros.errors import InputError

# sensor_msgs/PointField datatypes
INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)
_NP = {INT8: 'i1', UINT8: 'u1', INT16: 'i2', UINT16: 'u2', INT32: 'i4', UINT32: 'u4',
       FLOAT32: 'f4', FLOAT64: 'f8'}
_DT = {np.dtype(v).newbyteorder('<'): k for k, v in _NP.items()}


@dataclass(frozen=True)
class FieldSpec:
    """One PointField: name, byte offset, datatype code, count."""

    name: str
    offset: int
    datatype: int
    count: int = 1


def dtype_from_fields(fields, point_step: int, *, is_bigendian: bool = False) -> np.dtype:
    """The numpy structured dtype (itemsize ``point_step``) of a PointCloud2 layout."""
    if is_bigendian:
        raise InputError('is_bigendian', 'a little-endian cloud', 'big-endian')
    names, formats, offsets = [], [], []
    for f in fields:
        if f.datatype not in _NP:
            raise InputError(f'field {f.name!r}', 'a PointField datatype 1..8', f.datatype)
        base = np.dtype('<' + _NP[f.datatype])
        fmt = base if f.count == 1 else np.dtype((base, (f.count,)))
        if f.offset + fmt.itemsize > point_step:
            raise InputError('point_step', f'>= {f.offset + fmt.itemsize} for field '
                             f'{f.name!r}', point_step)
        names.append(f.name)
        formats.append(fmt)
        offsets.append(f.offset)
    return np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                     'itemsize': point_step})


def fields_from_dtype(dtype: np.dtype) -> list[FieldSpec]:
    """PointField specs of a structured dtype (packed or padded)."""
    out = []
    for name in dtype.names:
        sub, off = dtype.fields[name][:2]
        base, shape = (sub.base, sub.shape) if sub.shape else (sub, ())
        code = _DT.get(base.newbyteorder('<'))
        if code is None:
            raise InputError(f'field {name!r}', 'a PointField-compatible dtype', str(base))
        out.append(FieldSpec(name, off, code, int(np.prod(shape)) if shape else 1))
    return out


def cloud_array(fields, point_step: int, data, width: int, height: int = 1, *,
                is_bigendian: bool = False) -> np.ndarray:
    """View ``data`` (bytes-like) as a structured array of width*height points (no copy)."""
    dt = dtype_from_fields(fields, point_step, is_bigendian=is_bigendian)
    n = int(width) * int(height)
    buf = memoryview(data).cast('B') if not isinstance(data, np.ndarray) else data
    nbytes = len(buf) if not isinstance(buf, np.ndarray) else buf.nbytes
    if nbytes != n * point_step:
        raise InputError('data', f'{n} points x {point_step} bytes = {n * point_step} bytes',
                         f'{nbytes} bytes')
    return np.frombuffer(buf, dtype=dt, count=n)


def xyz_dtype(extra: list[tuple[str, str]] | None = None, *, precision: str = 'f8') -> np.dtype:
    """A packed dtype with x, y, z of ``precision`` and optional extra (name, format) fields."""
    return np.dtype([('x', precision), ('y', precision), ('z', precision)] + list(extra or []))


def points_to_structured(points, extra: dict[str, np.ndarray] | None = None, *,
                         precision: str = 'f8') -> np.ndarray:
    """(N, 3) points (+ named per-point columns) to a packed structured array."""
    pts = np.asarray(points)
    extra = extra or {}
    dt = xyz_dtype([(k, np.asarray(v).dtype.str) for k, v in extra.items()], precision=precision)
    out = np.empty(pts.shape[0], dtype=dt)
    out['x'], out['y'], out['z'] = pts[:, 0], pts[:, 1], pts[:, 2]
    for k, v in extra.items():
        out[k] = v
    return out


def structured_xyz(arr: np.ndarray) -> np.ndarray:
    """(N, 3) float64 copy of the x, y, z fields of a structured array."""
    return np.stack([arr['x'], arr['y'], arr['z']], axis=1).astype(np.float64)
