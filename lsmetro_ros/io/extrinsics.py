"""Calibration and field files: YAML, versioned, validated on load, written atomically.

Calibration file (``format: lsmetro-calibration``, ``version: 1``)::

    T_ics_scanner: 4x4 (metres)       # p_ics = T_ics_scanner @ p_scanner
    covariance: 6x6                   # REP 103 order, parent-frame (ics) perturbation, m, rad
    method: lsmetro | rlshs-mnct | ...
    residuals: {rms_m: .., max_m: .., n: ..}
    provenance: {...}

Field file (``format: lsmetro-field``, ``version: 1``)::

    world_frame: world
    datum: station1 | free
    stations:
      tracker_1: {T_world_tracker_1: 4x4, covariance: 6x6}
      ...                                     # or igps: {T_world_igps: ..., covariance: ...}
    gcps: [{id: 3, xyz: [x, y, z], covariance: 3x3}, ...]
    variance_factor: ..
    residuals: {...}
    provenance: {...}
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lsmetro_ros.core.plain import to_plain as _plain
from lsmetro_ros.core.se3 import check_transform
from lsmetro_ros.errors import FileFormatError, InputError
from lsmetro_ros.io.fileio import load_yaml, write_yaml_atomic

CALIB_FORMAT = 'lsmetro-calibration'
FIELD_FORMAT = 'lsmetro-field'
VERSION = 1


@dataclass
class Calibration:
    """``T_ics_scanner`` (4x4, m) with its 6x6 covariance (REP 103 order, m and rad)."""

    T_ics_scanner: np.ndarray
    covariance: np.ndarray
    method: str = 'unknown'
    residuals: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class Station:
    """One station of the field: ``T_world_<frame>`` and its 6x6 covariance."""

    frame: str
    T_world_station: np.ndarray
    covariance: np.ndarray


@dataclass
class Field:
    """The global measurement field: station poses and GCPs, each with covariance."""

    stations: dict[str, Station]
    gcps: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    datum: str = 'station1'
    method: str = 'unknown'
    variance_factor: float | None = None
    residuals: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    world_frame: str = 'world'
    extra: dict[str, Any] = field(default_factory=dict)

    def T_world(self, frame: str) -> np.ndarray:
        """``T_world_<frame>``; a frame the field does not hold raises ``KeyError``."""
        return self.stations[frame].T_world_station


def _matrix(path, data, key, shape) -> np.ndarray:
    if key not in data:
        raise FileFormatError(path, f'missing (expected a {shape[0]}x{shape[1]} matrix)', key)
    try:
        arr = np.asarray(data[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise FileFormatError(path, 'not a numeric matrix', key) from None
    if arr.shape != shape:
        raise FileFormatError(path, f'expected shape {shape}, got {arr.shape}', key)
    if not np.all(np.isfinite(arr)):
        raise FileFormatError(path, 'contains NaN or infinity', key)
    return arr


def _covariance(path, data, key, n) -> np.ndarray:
    cov = _matrix(path, data, key, (n, n))
    if np.abs(cov - cov.T).max() > 1e-12 * max(1.0, np.abs(cov).max()):
        raise FileFormatError(path, 'covariance is not symmetric', key)
    if np.linalg.eigvalsh(cov).min() < -1e-12 * max(1.0, np.abs(cov).max()):
        raise FileFormatError(path, 'covariance is not positive semi-definite', key)
    return cov


def _rigid(path, data, key) -> np.ndarray:
    T = _matrix(path, data, key, (4, 4))
    try:
        return check_transform(T, key)
    except InputError as e:
        raise FileFormatError(path, str(e), key) from None


def _header(path, expected_format) -> dict:
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise FileFormatError(path, 'expected a mapping at the top level')
    if data.get('format') != expected_format:
        raise FileFormatError(path, f'expected {expected_format!r}, got {data.get("format")!r}',
                              'format')
    if data.get('version') != VERSION:
        raise FileFormatError(path, f'unsupported version {data.get("version")!r} '
                              f'(this software reads {VERSION})', 'version')
    return data


def write_calibration(path, calib: Calibration) -> Path:
    """Write ``calib`` atomically."""
    data = {
        'format': CALIB_FORMAT, 'version': VERSION,
        'parent_frame': 'ics', 'child_frame': 'scanner',
        'T_ics_scanner': np.asarray(calib.T_ics_scanner).tolist(),
        'covariance': np.asarray(calib.covariance).tolist(),
        'covariance_order': 'x y z rx ry rz (REP 103), parent-frame perturbation, m and rad',
        'method': calib.method,
        'residuals': _plain(calib.residuals),
        'provenance': _plain(calib.provenance),
    }
    data.update(_plain(calib.extra))
    return write_yaml_atomic(path, data)


def read_calibration(path) -> Calibration:
    """Read and validate a calibration file; any problem raises :class:`FileFormatError`."""
    data = _header(path, CALIB_FORMAT)
    known = {'format', 'version', 'parent_frame', 'child_frame', 'T_ics_scanner', 'covariance',
             'covariance_order', 'method', 'residuals', 'provenance'}
    return Calibration(
        T_ics_scanner=_rigid(path, data, 'T_ics_scanner'),
        covariance=_covariance(path, data, 'covariance', 6),
        method=str(data.get('method', 'unknown')),
        residuals=dict(data.get('residuals') or {}),
        provenance=dict(data.get('provenance') or {}),
        extra={k: v for k, v in data.items() if k not in known},
    )


def write_field(path, fld: Field) -> Path:
    """Write ``fld`` atomically."""
    stations = {}
    for name, st in fld.stations.items():
        stations[name] = {
            f'T_world_{name}': np.asarray(st.T_world_station).tolist(),
            'covariance': np.asarray(st.covariance).tolist(),
        }
    gcps = [{'id': int(i), 'xyz': np.asarray(x).tolist(), 'covariance': np.asarray(c).tolist()}
            for i, (x, c) in sorted(fld.gcps.items())]
    data = {
        'format': FIELD_FORMAT, 'version': VERSION,
        'world_frame': fld.world_frame, 'datum': fld.datum, 'method': fld.method,
        'covariance_order': 'x y z rx ry rz (REP 103), parent-frame perturbation, m and rad',
        'stations': stations, 'gcps': gcps,
        'variance_factor': None if fld.variance_factor is None else float(fld.variance_factor),
        'residuals': _plain(fld.residuals),
        'provenance': _plain(fld.provenance),
    }
    data.update(_plain(fld.extra))
    return write_yaml_atomic(path, data)


def read_field(path) -> Field:
    """Read and validate a field file; any problem raises :class:`FileFormatError`."""
    data = _header(path, FIELD_FORMAT)
    raw = data.get('stations')
    if not isinstance(raw, dict) or not raw:
        raise FileFormatError(path, 'expected a non-empty mapping of stations', 'stations')
    stations = {}
    for name, entry in raw.items():
        key = f'T_world_{name}'
        if not isinstance(entry, dict):
            raise FileFormatError(path, 'expected a mapping', f'stations.{name}')
        try:
            T = _rigid(path, entry, key)
            cov = _covariance(path, entry, 'covariance', 6)
        except FileFormatError as e:
            raise FileFormatError(path, e.problem, f'stations.{name}.{e.key}') from None
        stations[str(name)] = Station(str(name), T, cov)
    gcps = {}
    for k, g in enumerate(data.get('gcps') or []):
        try:
            gcps[int(g['id'])] = (_matrix(path, {'xyz': [g['xyz']]}, 'xyz', (1, 3))[0],
                                  _covariance(path, g, 'covariance', 3))
        except (KeyError, TypeError):
            raise FileFormatError(path, 'expected id, xyz and covariance', f'gcps[{k}]') from None
    known = {'format', 'version', 'world_frame', 'datum', 'method', 'covariance_order',
             'stations', 'gcps', 'variance_factor', 'residuals', 'provenance'}
    vf = data.get('variance_factor')
    return Field(
        stations=stations, gcps=gcps, datum=str(data.get('datum', 'station1')),
        method=str(data.get('method', 'unknown')),
        variance_factor=None if vf is None else float(vf),
        residuals=dict(data.get('residuals') or {}),
        provenance=dict(data.get('provenance') or {}),
        world_frame=str(data.get('world_frame', 'world')),
        extra={k: v for k, v in data.items() if k not in known},
    )


