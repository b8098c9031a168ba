"""Instrument files (``config/instruments/<name>.yaml``): their keys and their reader.

``load_instrument(name_or_path, kind)`` validates the header and the keys of a file; the
models in sim/ read the values they need through the same reader, so the messages name
file and key.  The formats are described in ``docs/sim.md``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.io.fileio import load_yaml
from lsmetro_ros.io.schema import Reader
from lsmetro_ros.paths import config_dir
from lsmetro_ros.sim._files import VERSION, resolve

INSTRUMENT_FORMAT = 'lsmetro-instrument'
INSTRUMENT_TYPES = ('laser_tracker', 'igps', 'structured_light_scanner', 'agv_robot')


def list_instruments() -> list[str]:
    """Names of the instrument files in ``config/instruments/``."""
    return sorted(p.stem for p in (config_dir() / 'instruments').glob('*.yaml'))


@dataclass
class InstrumentSpec:
    """A validated instrument file: ``type``, ``model``, ``source`` and the raw ``params``."""

    path: Path
    type: str
    model: str
    source: str
    coverage_k: float
    params: dict[str, Any]


_REQUIRED = {
    'laser_tracker': ('range', 'angle'),
    'igps': ('transmitter', 'noise'),
    'structured_light_scanner': ('fov_m', 'depth_range_m', 'accuracy'),
    'agv_robot': ('robot', 'agv'),
}

_HEADER_KEYS = ('format', 'version', 'type', 'model', 'source', 'coverage_k')

#: the keys of each instrument type: top-level key -> None (a value) or its sub-keys (the
#: models in sim/ read exactly these, with their types and ranges)
INSTRUMENT_KEYS: dict[str, dict[str, tuple[str, ...] | None]] = {
    'laser_tracker': {
        'range': ('mode', 'mpe_const_m', 'mpe_per_m'),
        'angle': ('mpe_arcsec', 'mpe_const_m', 'mpe_per_m'),
        'limits': ('min_range_m', 'max_range_m', 'max_elevation_deg'),
        'timing': ('point_time_s', 'ics_point_time_s', 'slew_s'),
    },
    'igps': {
        'transmitter': ('fan_tilt_deg', 'max_range_m', 'min_range_m'),
        'noise': ('fan_angle_arcsec', 'systematic_fan_angle_arcsec'),
        'output_rate_hz': None,
    },
    'structured_light_scanner': {
        'fov_m': None, 'depth_range_m': None, 'standoff_m': None, 'xy_spacing_m': None,
        'grid_spacing_m': None, 'max_points': None, 'outlier_fraction': None,
        'max_incidence_deg': None, 'exposure_s': None,
        'accuracy': ('vde_m', 'per_scan_strain', 'per_scan_rotation_deg',
                     'per_scan_translation_m'),
        'self_positioning': ('target_sigma_m', 'view_radius_m', 'frame_step_m', 'min_targets'),
    },
    'agv_robot': {
        'robot': ('model', 'repeatability_m', 'absolute_accuracy_m', 'absolute_accuracy_deg'),
        'agv': ('placement_mpe_m', 'placement_mpe_deg', 'odometry_mpe_m', 'odometry_mpe_deg'),
        'settling': ('amplitude_m', 'frequency_hz', 'time_constant_s'),
        'rates': ('flange_hz', 'moving_hz', 'odom_hz'),
    },
}


def load_instrument(name_or_path, kind: str | None = None) -> InstrumentSpec:
    """Read and validate an instrument file; ``kind`` (an instrument type) is checked."""
    path = resolve(name_or_path, 'instruments')
    rd = Reader(path)
    data = load_yaml(path)
    rd.header(data, INSTRUMENT_FORMAT, VERSION)
    typ = rd.string(data, 'type', choices=INSTRUMENT_TYPES)
    if kind is not None and typ != kind:
        rd.fail('type', f'a {kind} instrument file', typ)
    keys = INSTRUMENT_KEYS[typ]
    rd.only(data, None, (*_HEADER_KEYS, *keys))
    for key, sub in keys.items():
        if sub is not None:
            rd.mapping(data, key, required=False, allowed=sub)
    source = rd.string(data, 'source')
    if not source.strip():
        rd.fail('source', 'the spec source (datasheet or paper section)', source)
    k = rd.number(data, 'coverage_k', default=2.0, positive=True)
    for key in _REQUIRED[typ]:
        if key not in data:
            rd.fail(key, f'a {typ} parameter (missing)')
    spec = InstrumentSpec(path, typ, rd.string(data, 'model'), source, k, data)
    # type-specific validation happens in the model's constructor (it reads the keys it
    # needs through the same reader, so the messages name file and key)
    return spec


def instrument_spec(spec: InstrumentSpec | str | Path, kind: str) -> InstrumentSpec:
    """``spec`` itself if it is an :class:`InstrumentSpec` of type ``kind``, else load it;
    a file of another type raises :class:`FileFormatError` naming its ``type`` key."""
    if not isinstance(spec, InstrumentSpec):
        return load_instrument(spec, kind)
    if spec.type != kind:
        raise FileFormatError(spec.path, f'expected a {kind} file, got {spec.type}', 'type')
    return spec
