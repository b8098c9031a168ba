"""PointCloud2 layout <-> numpy structured dtypes, without importing any message package.

Works on anything with the PointCloud2 fields' attributes (``name``, ``offset``,
``datatype``, ``count``): rclpy messages, rosbags messages, or :class:`FieldSpec`.
The data buffer is viewed, not copied: ``cloud_array(fields, point_step, data)``.

The PointField table, :class:`FieldSpec` (the wire format's
:class:`lsmetro_ros.core.cdr.FieldInfo`), :func:`dtype_from_fields` and
:func:`fields_from_dtype` are :mod:`lsmetro_ros.core.cdr`'s: one table for the package.
"""
from __future__ import annotations

import numpy as np

from lsmetro_ros.core.cdr import (  # the PointField names, re-exported
    FLOAT32,
    FLOAT64,
    INT8,
    INT16,
    INT32,
    UINT8,
    UINT16,
    UINT32,
    dtype_from_fields,
    fields_from_dtype,
)
from lsmetro_ros.core.cdr import FieldInfo as FieldSpec
from lsmetro_ros.errors import InputError

__all__ = ['FieldSpec', 'dtype_from_fields', 'fields_from_dtype', 'cloud_array', 'xyz_dtype',
           'points_to_structured', 'structured_xyz', 'INT8', 'UINT8', 'INT16', 'UINT16',
           'INT32', 'UINT32', 'FLOAT32', 'FLOAT64']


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
