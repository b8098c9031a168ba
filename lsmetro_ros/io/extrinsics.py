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

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lsmetro_ros.core.plain import to_plain as _plain
from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.io.fileio import load_yaml, write_yaml_atomic
from lsmetro_ros.io.schema import AnyOf, Bool, Free, Int, Map, Null, Num, Reader, Seq, Str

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

    @property
    def poorly_determined(self) -> str | None:
        """The reason, when the file was written with ``--accept-poorly-determined``."""
        return self.extra.get('poorly_determined')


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

    @property
    def poorly_determined(self) -> str | None:
        """The reason, when the file was written with ``--accept-poorly-determined``."""
        return self.extra.get('poorly_determined')

    def T_world(self, frame: str) -> np.ndarray:
        """``T_world_<frame>``; a frame the field does not hold raises ``KeyError``."""
        return self.stations[frame].T_world_station


class PoorlyDeterminedWarning(UserWarning):
    """A calibration or field file written with ``--accept-poorly-determined``."""


#: keys of a calibration file beside ``T_<parent>_<child>``; ``Free`` values are information
#: (never used for computation), the others are typed
CALIB_KEYS = {
    'format': Str(), 'version': Int(), 'parent_frame': Str(), 'child_frame': Str(),
    'covariance': Free(), 'covariance_order': Str(), 'method': Str(),
    'residuals': Map(values=Free()), 'provenance': Map(values=Free()),
    'condition': Map(values=Free()), 'n_positions': AnyOf((Int(min=0), Null()), 'an integer'),
    'sigma_translation_m': Num(min=0.0), 'sigma_rotation_rad': Num(min=0.0),
    'poorly_determined': Str(),
}
#: keys of a field file
FIELD_KEYS = {
    'format': Str(), 'version': Int(), 'world_frame': Str(), 'datum': Str(), 'method': Str(),
    'covariance_order': Str(), 'stations': Free(), 'gcps': Free(),
    'variance_factor': AnyOf((Num(min=0.0), Null()), 'a number >= 0 or null'),
    'residuals': Map(values=Free()), 'provenance': Map(values=Free()),
    'covariance_scale': Str(), 'chi2_test_passed': AnyOf((Bool(), Null()), 'true, false or null'),
    'chi2_bounds': AnyOf((Seq(Num(), 2, 2), Null()), 'a list [low, high] or null'),
    'dof': AnyOf((Int(min=0), Null()), 'an integer or null'),
    'rejected': Seq(Map(values=Free())), 'gcps_are': Str(), 'poorly_determined': Str(),
}
_TRANSFORM_KEY = re.compile(r'^T_([A-Za-z0-9]+(?:_[0-9]+)?)_([A-Za-z0-9]+(?:_[0-9]+)?)$')


def _typed(rd: Reader, data: dict, table: dict, exempt=()) -> None:
    """Refuse keys of ``data`` outside ``table`` (and ``exempt``), check the typed ones."""
    for k, v in data.items():
        if k in exempt:
            continue
        if k not in table:
            raise FileFormatError(rd.path, f'unknown key (allowed here: '
                                  f'{", ".join(sorted({*table, *exempt}))})', str(k))
        rd.check(v, table[k], k)


def _warn_poorly_determined(path, data) -> None:
    if data.get('poorly_determined'):
        warnings.warn(f'{path}: poorly determined ({data["poorly_determined"]}); written with '
                      '--accept-poorly-determined', PoorlyDeterminedWarning, stacklevel=3)


def _header(path, expected_format) -> tuple[Reader, dict]:
    rd = Reader(path)
    return rd, rd.header(load_yaml(path), expected_format, VERSION)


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


def read_calibration(path, *, parent: str = 'ics', child: str = 'scanner') -> Calibration:
    """Read and validate a calibration file; any problem raises :class:`FileFormatError`.

    ``parent``/``child``: the frames the consumer uses the transform as (every consumer in
    the package: ``ics`` -> the globalizer's ``scanner_frame``).  A file of other frames
    (``parent_frame``/``child_frame`` or its ``T_<parent>_<child>`` key) is refused.  A file
    marked ``poorly_determined`` is read with a :class:`PoorlyDeterminedWarning`.
    """
    rd, data = _header(path, CALIB_FORMAT)
    want = f'T_{parent}_{child}'
    pf = rd.string(data, 'parent_frame', default=parent)
    cf = rd.string(data, 'child_frame', default=child)
    held = [k for k in data if isinstance(k, str) and _TRANSFORM_KEY.match(k)]
    if (pf, cf) != (parent, child) or (held and want not in held):
        got = f'{pf} -> {cf}' if (pf, cf) != (parent, child) else ', '.join(held)
        raise FileFormatError(path, f'a calibration {parent} -> {child} is needed here (key '
                              f'{want}), the file holds {got}', 'parent_frame'
                              if (pf, cf) != (parent, child) else held[0])
    _typed(rd, data, CALIB_KEYS, exempt=(want,))
    cal = Calibration(
        T_ics_scanner=rd.rigid(data, want),
        covariance=rd.covariance(data, 'covariance', 6),
        method=rd.string(data, 'method', default='unknown'),
        residuals=dict(data.get('residuals') or {}),
        provenance=dict(data.get('provenance') or {}),
        extra={k: v for k, v in data.items() if k not in _CALIB_CORE and k != want},
    )
    _warn_poorly_determined(path, data)
    return cal


_CALIB_CORE = {'format', 'version', 'parent_frame', 'child_frame', 'covariance',
               'covariance_order', 'method', 'residuals', 'provenance'}
_FIELD_CORE = {'format', 'version', 'world_frame', 'datum', 'method', 'covariance_order',
               'stations', 'gcps', 'variance_factor', 'residuals', 'provenance'}
#: the station frames a field holds: the pose frames of the tracker stations and the iGPS
STATION_FRAME = re.compile(r'^(tracker_[1-9][0-9]*|igps)$')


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


def read_field(path, *, world_frame: str = 'world') -> Field:
    """Read and validate a field file; any problem raises :class:`FileFormatError`.

    ``world_frame``: the frame the consumer publishes in (the nodes' ``world_frame``); a
    field of another world frame is refused, and so is a station that is not a pose frame
    of the package (``tracker_<k>``, ``igps``: :data:`STATION_FRAME`).
    """
    rd, data = _header(path, FIELD_FORMAT)
    _typed(rd, data, FIELD_KEYS)
    wf = rd.string(data, 'world_frame', default='world')
    if wf != world_frame:
        rd.fail('world_frame', f'{world_frame!r} (the frame this consumer publishes in)', wf)
    raw = rd.mapping(data, 'stations', non_empty=True)
    stations = {}
    for name, entry in raw.items():
        key = f'stations.{name}'
        if not isinstance(name, str) or not STATION_FRAME.match(name):
            rd.fail(key, 'a station frame tracker_<k> or igps', name)
        rd.mapping(raw, key, allowed=(f'T_world_{name}', 'covariance'))
        stations[name] = Station(name, rd.rigid(entry, f'{key}.T_world_{name}'),
                                 rd.covariance(entry, f'{key}.covariance', 6))
    gcps = {}
    for k, g in enumerate(rd.items(data, 'gcps', required=False)):
        key = f'gcps[{k}]'
        if not isinstance(g, dict):
            rd.fail(key, 'a mapping {id, xyz, covariance}', g)
        rd.only(g, key, ('id', 'xyz', 'covariance'))
        gid = rd.integer(g, f'{key}.id', min=0)
        if gid in gcps:
            rd.fail(f'{key}.id', 'a GCP id not used before', gid)
        gcps[gid] = (rd.vector(g, f'{key}.xyz'), rd.covariance(g, f'{key}.covariance', 3))
    fld = Field(
        stations=stations, gcps=gcps, datum=rd.string(data, 'datum', default='station1'),
        method=rd.string(data, 'method', default='unknown'),
        variance_factor=rd.optional_number(data, 'variance_factor', min=0.0),
        residuals=dict(data.get('residuals') or {}),
        provenance=dict(data.get('provenance') or {}),
        world_frame=wf,
        extra={k: v for k, v in data.items() if k not in _FIELD_CORE},
    )
    _warn_poorly_determined(path, data)
    return fld
