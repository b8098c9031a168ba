"""Scenario and instrument files: YAML, versioned, validated on load.

``load_scenario(name_or_path)`` reads ``config/scenarios/<name>.yaml`` (or a path) and
returns a :class:`Scenario`; ``load_instrument(name_or_path, kind)`` reads
``config/instruments/<name>.yaml``.  Any problem raises
:class:`~lsmetro_ros.errors.FileFormatError` naming the file, the key (dotted path) and
what was expected.  The formats are described in ``docs/sim.md``.

Lengths in metres, angles in degrees where the key says ``_deg``, times in seconds in
the files (integer nanoseconds in the events).  A pose is ``{xyz: [x, y, z],
rpy_deg: [roll, pitch, yaw]}`` (R = Rz(yaw) Ry(pitch) Rx(roll)) or ``{matrix: 4x4}``.

The parts live beside this module: :mod:`~lsmetro_ros.sim.scenario_model` (the dataclasses),
:mod:`~lsmetro_ros.sim.scenario_sections` (the artifact, rig, iGPS and plan readers) and
:mod:`~lsmetro_ros.sim.instruments` (the instrument files); their public names are
importable from here as before.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.io.fileio import load_yaml
from lsmetro_ros.io.schema import Int, Map, Num, Reader, Seq, Str
from lsmetro_ros.io.schema import pose_from_xyz_rpy as pose_from_xyz_rpy  # re-exported
from lsmetro_ros.paths import config_dir
from lsmetro_ros.sim._files import VERSION, merge, resolve
from lsmetro_ros.sim.instruments import (
    INSTRUMENT_FORMAT,
    INSTRUMENT_KEYS,
    INSTRUMENT_TYPES,
    InstrumentSpec,
    instrument_spec,
    list_instruments,
    load_instrument,
)
from lsmetro_ros.sim.scenario_model import (
    ELEMENT_TYPES,
    KINDS,
    Artifact,
    Element,
    Scenario,
)
from lsmetro_ros.sim.scenario_sections import (
    ARTIFACT_KEYS,
    read_artifact,
    read_igps,
    read_plan,
    read_rig,
)

__all__ = [
    'ELEMENT_TYPES', 'INSTRUMENT_FORMAT', 'INSTRUMENT_KEYS', 'INSTRUMENT_TYPES', 'KINDS',
    'OPTIONS', 'SCENARIO_FORMAT', 'SCENARIO_KEYS', 'VERSION', 'Artifact', 'Element',
    'InstrumentSpec', 'Reader', 'Scenario', 'config_dir', 'instrument_spec',
    'list_instruments', 'list_scenarios', 'load_instrument', 'load_scenario',
    'pose_from_xyz_rpy',
]

SCENARIO_FORMAT = 'lsmetro-scenario'


def list_scenarios() -> list[str]:
    """Names of the built-in scenarios (files starting with ``_`` are shared bases)."""
    return sorted(p.stem for p in (config_dir() / 'scenarios').glob('*.yaml')
                  if not p.stem.startswith('_'))


#: the reader of every file validator (lsmetro_ros.io.schema); the old private name stays for
#: code written against it
_Reader = Reader

#: the top-level keys of a scenario file (``extends`` is resolved before validation)
SCENARIO_KEYS = ('format', 'version', 'extends', 'name', 'description', 'source',
                 'world_frame', 'volume', 'instruments', 'stations', 'designs', 'igps',
                 'artifacts', 'rig', 'plan', 'options')
_RANGE = Seq(Num(), 2, 2)
#: ``options``: settings read by the reproductions (verify/chen) and the cell
OPTIONS = Map({
    'tracker_gross_errors': Map({'fraction': Num(0.0, 1.0), 'min_m': Num(min=0.0),
                                 'max_m': Num(min=0.0)},
                                required=('fraction', 'min_m', 'max_m')),
    'rrt': Map({'artifact': Str(),
                'grid': Map({'x': _RANGE, 'y': _RANGE, 'spacing_m': Num(positive=True)},
                            required=('x', 'y', 'spacing_m')),
                'circles': Seq(Map({'radius_m': Num(positive=True),
                                    'spacing_m': Num(positive=True)},
                                   required=('radius_m', 'spacing_m')), 1)},
               required=('artifact',)),
    'sweep': Map({'artifact': Str(),
                  'line': Map({'x': _RANGE, 'y': Num()}, required=('x',)),
                  'arc': Map({'radius_m': Num(positive=True), 'z_m': Num(), 'deg': _RANGE},
                             required=('radius_m', 'deg')),
                  'station_half_width_m': Num(positive=True),
                  'station_half_width_deg': Num(positive=True)},
                 required=('artifact',)),
    'ring': Map({'artifact': Str(), 'hole_id': Int(min=0), 'diameter_mm': Num(positive=True),
                 'height_m': Num(positive=True)},
                required=('artifact', 'diameter_mm', 'height_m')),
})


def _load_raw(path: Path, depth: int = 0) -> dict:
    rd = Reader(path)
    data = load_yaml(path)
    if not isinstance(data, dict):
        rd.fail(None, 'a mapping at the top level', type(data).__name__)
    if 'extends' in data:
        if depth > 4:
            rd.fail('extends', 'at most 4 levels of extends')
        parent_name = rd.string(data, 'extends')
        parent_path = resolve(parent_name, 'scenarios')
        if not parent_path.is_absolute() and not parent_path.exists():
            parent_path = path.parent / parent_path
        parent = _load_raw(parent_path, depth + 1)
        child = {k: v for k, v in data.items() if k != 'extends'}
        data = merge(parent, child)
    return data


def load_scenario(name_or_path) -> Scenario:
    """Load and validate a scenario (a built-in name or a path to a YAML file)."""
    path = resolve(name_or_path, 'scenarios')
    if not path.exists() and not Path(str(name_or_path)).suffix:
        raise FileFormatError(path, f'no scenario {name_or_path!r}; built-ins: '
                              f'{", ".join(list_scenarios())}')
    data = _load_raw(path)
    rd = Reader(path)
    rd.header(data, SCENARIO_FORMAT, VERSION)
    rd.only(data, None, SCENARIO_KEYS)
    name = rd.string(data, 'name')
    world = rd.string(data, 'world_frame', default='world')
    vol = rd.mapping(data, 'volume', allowed=('min', 'max'))
    vmin, vmax = rd.vector(vol, 'volume.min'), rd.vector(vol, 'volume.max')
    if np.any(vmax <= vmin):
        rd.fail('volume', 'max > min on every axis', {'min': vmin.tolist(),
                                                       'max': vmax.tolist()})

    instruments = {}
    kinds = {'tracker': 'laser_tracker', 'igps': 'igps', 'scanner': 'structured_light_scanner',
             'agv_robot': 'agv_robot'}
    for role, ref in rd.mapping(data, 'instruments').items():
        if role not in kinds:
            rd.fail(f'instruments.{role}', f'one of {list(kinds)}', role)
        if not isinstance(ref, str):
            rd.fail(f'instruments.{role}', 'an instrument file name or path', ref)
        ipath = resolve(ref, 'instruments')
        if not ipath.is_absolute() and not ipath.exists():
            ipath = path.parent / ipath
        instruments[role] = load_instrument(ipath, kinds[role])

    stations = {}
    for sname, pose in rd.mapping(data, 'stations', required=False).items():
        if not str(sname).startswith('tracker_') or not str(sname)[8:].isdigit():
            rd.fail(f'stations.{sname}', 'a station name tracker_<k>', sname)
        stations[str(sname)] = rd.pose({str(sname): pose}, f'stations.{sname}')
    if stations and 'tracker' not in instruments:
        rd.fail('instruments.tracker', 'a tracker instrument when stations are given')

    designs = rd.mapping(data, 'designs', required=False)
    for dname, d in designs.items():
        rd.only(d, f'designs.{dname}', ARTIFACT_KEYS)
    igps = read_igps(rd, rd.mapping(data, 'igps', required=False))
    frames = dict(stations)
    if igps:
        frames['igps'] = igps['T_world_igps']
    artifacts = []
    seen_ids: dict[int, str] = {}
    for i, a in enumerate(rd.items(data, 'artifacts', required=False)):
        artifacts.append(read_artifact(rd, a, f'artifacts[{i}]', designs, seen_ids, frames))
    names = [a.name for a in artifacts]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        rd.fail('artifacts', 'unique artifact names', sorted(dup))

    rig = read_rig(rd, rd.mapping(data, 'rig', required=False), seen_ids)
    if igps and 'igps' not in instruments:
        rd.fail('instruments.igps', 'an igps instrument when an igps section is given')
    plan = read_plan(rd, rd.mapping(data, 'plan'), stations, artifacts, seen_ids, instruments,
                 rig, igps)
    return Scenario(
        name=name, path=path, description=rd.string(data, 'description', default=''),
        source=rd.string(data, 'source', default=''), world_frame=world,
        volume=(vmin, vmax), instruments=instruments, stations=stations,
        artifacts=artifacts, rig=rig, igps=igps, plan=plan,
        options=rd.check(rd.mapping(data, 'options', required=False), OPTIONS, 'options'),
        raw=data)
