"""Scenario and instrument files: YAML, versioned, validated on load.

``load_scenario(name_or_path)`` reads ``config/scenarios/<name>.yaml`` (or a path) and
returns a :class:`Scenario`; ``load_instrument(name_or_path, kind)`` reads
``config/instruments/<name>.yaml``.  Any problem raises
:class:`~lsmetro_ros.errors.FileFormatError` naming the file, the key (dotted path) and
what was expected.  The formats are described in ``docs/sim.md``.

Lengths in metres, angles in degrees where the key says ``_deg``, times in seconds in
the files (integer nanoseconds in the events).  A pose is ``{xyz: [x, y, z],
rpy_deg: [roll, pitch, yaw]}`` (R = Rz(yaw) Ry(pitch) Rx(roll)) or ``{matrix: 4x4}``.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.io.fileio import load_yaml
from lsmetro_ros.io.schema import Int, Map, Num, Reader, Seq, Str
from lsmetro_ros.io.schema import pose_from_xyz_rpy as pose_from_xyz_rpy  # re-exported
from lsmetro_ros.paths import config_dir

SCENARIO_FORMAT = 'lsmetro-scenario'
INSTRUMENT_FORMAT = 'lsmetro-instrument'
VERSION = 1


#: tracker ``kind`` codes of docs/interfaces.md
KINDS = {'gcp': 0, 'ics': 1, 'mnct': 2, 'artifact_sphere': 3, 'monument': 4}
ELEMENT_TYPES = ('nest', 'ceramic_sphere', 'tooling_ball', 'plane_patch', 'cylinder')
INSTRUMENT_TYPES = ('laser_tracker', 'igps', 'structured_light_scanner', 'agv_robot')


def _resolve(name_or_path, sub: str) -> Path:
    p = Path(str(name_or_path))
    if p.suffix in ('.yaml', '.yml') or p.exists() or '/' in str(name_or_path):
        return p
    return config_dir() / sub / f'{name_or_path}.yaml'


def list_scenarios() -> list[str]:
    """Names of the built-in scenarios (files starting with ``_`` are shared bases)."""
    return sorted(p.stem for p in (config_dir() / 'scenarios').glob('*.yaml')
                  if not p.stem.startswith('_'))


def list_instruments() -> list[str]:
    """Names of the instrument files in ``config/instruments/``."""
    return sorted(p.stem for p in (config_dir() / 'instruments').glob('*.yaml'))


# ----------------------------------------------------------------------------- validation
#: the reader of every file validator (lsmetro_ros.io.schema); the old private name stays for
#: code written against it
_Reader = Reader


def _header(reader: Reader, data, expected_format):
    reader.header(data, expected_format, VERSION)


# ----------------------------------------------------------------------------- instruments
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
    path = _resolve(name_or_path, 'instruments')
    rd = Reader(path)
    data = load_yaml(path)
    _header(rd, data, INSTRUMENT_FORMAT)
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


# ----------------------------------------------------------------------------- scenario
@dataclass
class Element:
    """One element of an artifact, in the artifact frame (certificate values, metres)."""

    id: int                      # global id (artifact id_base + local id)
    type: str                    # one of ELEMENT_TYPES
    xyz: np.ndarray              # centre (nest / sphere / patch), base (cylinder)
    radius: float = 0.0          # sphere or ball radius; cylinder radius
    normal: np.ndarray | None = None   # patch normal / cylinder axis / stem direction
    x_axis: np.ndarray | None = None
    size: tuple[float, float] = (0.0, 0.0)
    thickness: float = 0.0
    length: float = 0.0
    holes: list[dict] = field(default_factory=list)   # {id (global), uv (2,), diameter}
    scan_ball: bool = False      # nest: a ceramic ball of the same size is scanned
    stem: float = 0.0            # sphere: stem length (cylinder of 0.3 r) along -normal
    igps_receiver: bool = False  # nest (monument): the iGPS also measures it


@dataclass
class Artifact:
    """A rigid group of elements with its true pose in ``world`` and its kind."""

    name: str
    type: str
    T_world_artifact: np.ndarray
    kind: int
    elements: list[Element]
    calibration_sigma: float     # k=1 uncertainty of certificate coordinates' distances (m)
    certified: bool
    occludes: bool

    def nest_ids(self) -> list[int]:
        """Ids of the SMR nests of this artifact."""
        return [e.id for e in self.elements if e.type == 'nest']


@dataclass
class Scenario:
    """A validated scenario (see docs/sim.md)."""

    name: str
    path: Path
    description: str
    source: str
    world_frame: str
    volume: tuple[np.ndarray, np.ndarray]
    instruments: dict[str, InstrumentSpec]
    stations: dict[str, np.ndarray]            # tracker_<k> -> T_world_tracker_k (true)
    artifacts: list[Artifact]
    rig: dict[str, Any]
    igps: dict[str, Any]
    plan: dict[str, Any]
    options: dict[str, Any]
    raw: dict[str, Any]

    def artifact(self, name: str) -> Artifact:
        """The artifact called ``name`` (KeyError if there is none)."""
        for a in self.artifacts:
            if a.name == name:
                return a
        raise KeyError(name)

    def elements(self) -> dict[int, tuple[Artifact, Element]]:
        """Every element by global id."""
        return {e.id: (a, e) for a in self.artifacts for e in a.elements}


def _merge(base, child):
    """Deep-merge mappings (child wins, ``null`` deletes); lists and scalars are replaced.

    An explicitly empty mapping replaces the base's mapping (``stations: {}`` means no
    stations, never the base's stations)."""
    if isinstance(base, dict) and isinstance(child, dict):
        out = dict(base)
        for k, v in child.items():
            if v is None:
                out.pop(k, None)
            elif v == {} or (isinstance(v, dict) and 'matrix' in v):
                out[k] = copy.deepcopy(v)   # {} is no inheritance; a matrix is a whole pose
            else:
                out[k] = _merge(base[k], v) if k in base else copy.deepcopy(v)
        return out
    return copy.deepcopy(child)


#: the top-level keys of a scenario file (``extends`` is resolved before validation)
SCENARIO_KEYS = ('format', 'version', 'extends', 'name', 'description', 'source',
                 'world_frame', 'volume', 'instruments', 'stations', 'designs', 'igps',
                 'artifacts', 'rig', 'plan', 'options')
_ARTIFACT_KEYS = ('name', 'design', 'type', 'pose', 'frame', 'kind', 'id_base', 'elements',
                  'calibration_sigma_m', 'certified', 'occludes')
_ELEMENT_KEYS = {
    'nest': ('ball_diameter_m', 'scan_ball', 'igps_receiver', 'normal'),
    'ceramic_sphere': ('diameter_m', 'normal', 'stem_m'),
    'tooling_ball': ('diameter_m', 'normal', 'stem_m'),
    'plane_patch': ('normal', 'x_axis', 'size_m', 'thickness_m', 'holes'),
    'cylinder': ('axis', 'radius_m', 'length_m'),
}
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
        parent_path = _resolve(parent_name, 'scenarios')
        if not parent_path.is_absolute() and not parent_path.exists():
            parent_path = path.parent / parent_path
        parent = _load_raw(parent_path, depth + 1)
        child = {k: v for k, v in data.items() if k != 'extends'}
        data = _merge(parent, child)
    return data


def load_scenario(name_or_path) -> Scenario:
    """Load and validate a scenario (a built-in name or a path to a YAML file)."""
    path = _resolve(name_or_path, 'scenarios')
    if not path.exists() and not Path(str(name_or_path)).suffix:
        raise FileFormatError(path, f'no scenario {name_or_path!r}; built-ins: '
                              f'{", ".join(list_scenarios())}')
    data = _load_raw(path)
    rd = Reader(path)
    _header(rd, data, SCENARIO_FORMAT)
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
        ipath = _resolve(ref, 'instruments')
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
        rd.only(d, f'designs.{dname}', _ARTIFACT_KEYS)
    igps = _igps(rd, rd.mapping(data, 'igps', required=False))
    frames = dict(stations)
    if igps:
        frames['igps'] = igps['T_world_igps']
    artifacts = []
    seen_ids: dict[int, str] = {}
    for i, a in enumerate(rd.items(data, 'artifacts', required=False)):
        artifacts.append(_artifact(rd, a, f'artifacts[{i}]', designs, seen_ids, frames))
    names = [a.name for a in artifacts]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        rd.fail('artifacts', 'unique artifact names', sorted(dup))

    rig = _rig(rd, rd.mapping(data, 'rig', required=False), seen_ids)
    if igps and 'igps' not in instruments:
        rd.fail('instruments.igps', 'an igps instrument when an igps section is given')
    plan = _plan(rd, rd.mapping(data, 'plan'), stations, artifacts, seen_ids, instruments,
                 rig, igps)
    return Scenario(
        name=name, path=path, description=rd.string(data, 'description', default=''),
        source=rd.string(data, 'source', default=''), world_frame=world,
        volume=(vmin, vmax), instruments=instruments, stations=stations,
        artifacts=artifacts, rig=rig, igps=igps, plan=plan,
        options=rd.check(rd.mapping(data, 'options', required=False), OPTIONS, 'options'),
        raw=data)


def _artifact(rd: Reader, a, key, designs, seen_ids, frames) -> Artifact:
    if not isinstance(a, dict):
        rd.fail(key, 'an artifact mapping', a)
    rd.only(a, key, _ARTIFACT_KEYS)
    name = rd.string(a, f'{key}.name')
    key = f'artifacts.{name}'
    elems_raw = a.get('elements')
    if 'design' in a:
        dname = rd.string(a, f'{key}.design')
        if dname not in designs:
            rd.fail(f'{key}.design', f'one of the designs {sorted(designs)}', dname)
        d = designs[dname]
        if not isinstance(d, dict):
            rd.fail(f'designs.{dname}', 'a mapping with elements', d)
        if elems_raw is None:
            elems_raw = d.get('elements')
        a = _merge({k: v for k, v in d.items() if k != 'elements'}, a)
    typ = rd.string(a, f'{key}.type', default='fixture')
    T = rd.pose(a, f'{key}.pose')
    frame = rd.string(a, f'{key}.frame', default='world')
    if frame != 'world':
        if frame not in frames:
            rd.fail(f'{key}.frame', f'world or one of {sorted(frames)}', frame)
        T = frames[frame] @ T
    kind_name = rd.string(a, f'{key}.kind', default='artifact_sphere', choices=list(KINDS))
    id_base = rd.integer(a, f'{key}.id_base', default=0, min=0)
    if not isinstance(elems_raw, list) or not elems_raw:
        rd.fail(f'{key}.elements', 'a non-empty list of elements', elems_raw)
    sigma = rd.number(a, f'{key}.calibration_sigma_m', default=0.0, min=0.0)
    elements = []
    for j, e in enumerate(elems_raw):
        elements.append(_element(rd, e, f'{key}.elements[{j}]', id_base, seen_ids, name))
    return Artifact(name, typ, T, KINDS[kind_name], elements, sigma,
                    rd.boolean(a, f'{key}.certified', default=sigma > 0),
                    rd.boolean(a, f'{key}.occludes', default=True))


def _claim(rd, seen_ids, gid, key, owner):
    if gid in seen_ids:
        rd.fail(key, f'a unique target id (id {gid} is already used by {seen_ids[gid]})',
                gid)
    seen_ids[gid] = owner


def _element(rd: Reader, e, key, id_base, seen_ids, owner) -> Element:
    if not isinstance(e, dict):
        rd.fail(key, 'an element mapping', e)
    typ = rd.string(e, f'{key}.type', choices=ELEMENT_TYPES)
    rd.only(e, key, ('type', 'id', 'xyz', *_ELEMENT_KEYS[typ]))
    gid = id_base + rd.integer(e, f'{key}.id', min=0)
    _claim(rd, seen_ids, gid, f'{key}.id', owner)
    xyz = rd.vector(e, f'{key}.xyz')
    el = Element(gid, typ, xyz)
    if typ == 'nest':
        el.radius = rd.number(e, f'{key}.ball_diameter_m', default=0.0381, positive=True) / 2
        el.scan_ball = rd.boolean(e, f'{key}.scan_ball', default=False)
        el.igps_receiver = rd.boolean(e, f'{key}.igps_receiver', default=False)
        el.normal = rd.vector(e, f'{key}.normal', default=[0, 0, 1], unit=True)
    elif typ in ('ceramic_sphere', 'tooling_ball'):
        el.radius = rd.number(e, f'{key}.diameter_m', positive=True) / 2
        el.normal = rd.vector(e, f'{key}.normal', default=[0, 0, 1], unit=True)
        el.stem = rd.number(e, f'{key}.stem_m', default=0.0, min=0.0)
    elif typ == 'plane_patch':
        el.normal = rd.vector(e, f'{key}.normal', unit=True)
        el.x_axis = rd.vector(e, f'{key}.x_axis', default=[1, 0, 0], unit=True)
        if abs(el.x_axis @ el.normal) > 0.99:
            rd.fail(f'{key}.x_axis', 'a direction not parallel to the normal', el.x_axis)
        size = rd.vector(e, f'{key}.size_m', 2)
        if np.any(size <= 0):
            rd.fail(f'{key}.size_m', 'positive width and height', size.tolist())
        el.size = (float(size[0]), float(size[1]))
        el.thickness = rd.number(e, f'{key}.thickness_m', default=0.005, min=0.0)
        for h, hole in enumerate(rd.items(e, f'{key}.holes', required=False)):
            hk = f'{key}.holes[{h}]'
            if not isinstance(hole, dict):
                rd.fail(hk, 'a hole mapping {id, uv_m, diameter_m}', hole)
            rd.only(hole, hk, ('id', 'uv_m', 'diameter_m'))
            hid = id_base + rd.integer(hole, f'{hk}.id', min=0)
            _claim(rd, seen_ids, hid, f'{hk}.id', owner)
            uv = rd.vector(hole, f'{hk}.uv_m', 2)
            dia = rd.number(hole, f'{hk}.diameter_m', positive=True)
            if np.any(np.abs(uv) + dia / 2 > np.array(el.size) / 2):
                rd.fail(hk, 'a hole inside its patch', {'uv_m': uv.tolist(), 'diameter_m': dia})
            el.holes.append({'id': hid, 'uv': uv, 'diameter': dia})
    elif typ == 'cylinder':
        el.normal = rd.vector(e, f'{key}.axis', unit=True)
        el.radius = rd.number(e, f'{key}.radius_m', positive=True)
        el.length = rd.number(e, f'{key}.length_m', positive=True)
    return el


def _rig(rd: Reader, rig, seen_ids) -> dict:
    if not rig:
        return {}
    rd.only(rig, 'rig', ('T_ics_scanner', 'T_flange_scanner', 'calibration_sigma_m', 'id_base',
                         'ics_nests', 'igps_receivers'))
    out: dict[str, Any] = {
        'T_ics_scanner': rd.pose(rig, 'rig.T_ics_scanner'),
        'T_flange_scanner': rd.pose(rig, 'rig.T_flange_scanner',
                                    default={'xyz': [0, 0, 0.1]}),
        'calibration_sigma': rd.number(rig, 'rig.calibration_sigma_m', default=1e-6, min=0),
    }
    id_base = rd.integer(rig, 'rig.id_base', default=9000, min=0)
    nests = []
    for i, n in enumerate(rd.items(rig, 'rig.ics_nests', required=False)):
        k = f'rig.ics_nests[{i}]'
        if not isinstance(n, dict):
            rd.fail(k, 'a mapping {id, xyz}', n)
        rd.only(n, k, ('id', 'xyz'))
        gid = id_base + rd.integer(n, f'{k}.id', min=0)
        _claim(rd, seen_ids, gid, f'{k}.id', 'rig')
        nests.append((gid, rd.vector(n, f'{k}.xyz')))
    if nests and len(nests) < 3:
        rd.fail('rig.ics_nests', 'at least 3 ICS nests', len(nests))
    out['ics_nests'] = nests
    recv = []
    for i, n in enumerate(rd.items(rig, 'rig.igps_receivers', required=False)):
        k = f'rig.igps_receivers[{i}]'
        if not isinstance(n, dict):
            rd.fail(k, 'a mapping {id, sensor, xyz}', n)
        rd.only(n, k, ('id', 'sensor', 'xyz'))
        recv.append((rd.integer(n, f'{k}.id', min=0), rd.integer(n, f'{k}.sensor', min=0),
                     rd.vector(n, f'{k}.xyz')))
    if recv and len(recv) < 3:
        rd.fail('rig.igps_receivers', 'at least 3 receivers', len(recv))
    out['igps_receivers'] = recv
    return out


def _igps(rd: Reader, ig) -> dict:
    if not ig:
        return {}
    rd.only(ig, 'igps', ('T_world_igps', 'transmitters'))
    out = {'T_world_igps': rd.pose(ig, 'igps.T_world_igps'), 'transmitters': []}
    for i, t in enumerate(rd.items(ig, 'igps.transmitters')):
        k = f'igps.transmitters[{i}]'
        if not isinstance(t, dict):
            rd.fail(k, 'a mapping {id, pose}', t)
        rd.only(t, k, ('id', 'pose'))
        out['transmitters'].append((rd.integer(t, f'{k}.id', min=0), rd.pose(t, f'{k}.pose')))
    if len(out['transmitters']) < 2:
        rd.fail('igps.transmitters', 'at least 2 transmitters', len(out['transmitters']))
    return out


def _targets(rd, ref, key, artifacts, seen_ids) -> list[int]:
    """A plan's target list: artifact names or global ids -> nest ids."""
    if not isinstance(ref, list) or not ref:
        rd.fail(key, 'a non-empty list of artifact names or target ids', ref)
    by_name = {a.name: a for a in artifacts}
    nests = {e.id for a in artifacts for e in a.elements if e.type == 'nest'}
    out = []
    for r in ref:
        if isinstance(r, str):
            if r not in by_name:
                rd.fail(key, f'artifact names from {sorted(by_name)}', r)
            out += by_name[r].nest_ids()
        elif isinstance(r, int) and not isinstance(r, bool):
            if r not in nests:
                rd.fail(key, 'ids of nests in the scenario', r)
            out.append(r)
        else:
            rd.fail(key, 'artifact names or integer target ids', r)
    return out


def _plan(rd: Reader, plan, stations, artifacts, seen_ids, instruments, rig, igps) -> dict:
    rd.only(plan, 'plan', ('timing', 'survey', 'agv_stations', 'tracker_station'))
    timing_raw = rd.mapping(plan, 'plan.timing', required=False)
    defaults = {'agv_drive_s': 20.0, 'robot_move_s': 3.0, 'settle_s': 1.0, 'dwell_s': 6.0,
                'station_change_s': 60.0, 'scan_repeat_s': 1.5, 'start_s': 1.0}
    unknown = set(timing_raw) - set(defaults)
    if unknown:
        rd.fail('plan.timing', f'only the keys {sorted(defaults)}', sorted(unknown))
    timing = {k: rd.number(timing_raw, f'plan.timing.{k}', default=v, min=0.0)
              for k, v in defaults.items()}
    out: dict[str, Any] = {'timing': timing, 'survey': [], 'stations': []}
    for i, s in enumerate(rd.items(plan, 'plan.survey', required=False)):
        k = f'plan.survey[{i}]'
        if not isinstance(s, dict):
            rd.fail(k, 'a mapping {station, targets, repeats}', s)
        rd.only(s, k, ('station', 'targets', 'repeats', 'probe', 'probe_points',
                       'smr_diameter_m'))
        st = rd.string(s, f'{k}.station')
        if st not in stations:
            rd.fail(f'{k}.station', f'one of the stations {sorted(stations)}', st)
        item = {'station': st, 'targets': [], 'probe': [],
                'repeats': rd.integer(s, f'{k}.repeats', default=1, min=1)}
        if s.get('targets') is not None:
            item['targets'] = _targets(rd, s.get('targets'), f'{k}.targets', artifacts,
                                       seen_ids)
        if s.get('probe') is not None:  # SMR probing of spheres (iGPS paper eq. 4)
            spheres = {e.id: e for a in artifacts for e in a.elements
                       if e.type in ('ceramic_sphere', 'tooling_ball')}
            probe = s['probe']
            if not isinstance(probe, list) or not probe or any(
                    i not in spheres for i in probe):
                rd.fail(f'{k}.probe', f'a list of sphere ids from {sorted(spheres)}', probe)
            item['probe'] = list(probe)
            item['probe_points'] = rd.integer(s, f'{k}.probe_points', default=30, min=4)
            item['smr_radius'] = rd.number(s, f'{k}.smr_diameter_m', default=0.0127,
                                           positive=True) / 2
        if not item['targets'] and not item['probe']:
            rd.fail(k, 'targets or probe')
        out['survey'].append(item)
    for i, s in enumerate(rd.items(plan, 'plan.agv_stations', required=False)):
        k = f'plan.agv_stations[{i}]'
        if not isinstance(s, dict):
            rd.fail(k, 'a mapping {name, pose, viewpoints}', s)
        rd.only(s, k, ('name', 'carrier', 'pose', 'tracker_station', 'survey',
                       'survey_repeats', 'viewpoints'))
        carrier = rd.string(s, f'{k}.carrier', default='agv_robot',
                            choices=['agv_robot', 'handheld'])
        if carrier == 'agv_robot' and 'agv_robot' not in instruments:
            rd.fail('instruments.agv_robot', 'an agv_robot instrument for AGV stations')
        if 'scanner' not in instruments:
            rd.fail('instruments.scanner', 'a scanner instrument for scan stations')
        entry = {'name': rd.string(s, f'{k}.name', default=f'station{i + 1}'),
                 'carrier': carrier,
                 'pose': rd.pose(s, f'{k}.pose') if carrier == 'agv_robot' else None,
                 'tracker_station': None, 'survey': [], 'viewpoints': []}
        ts = s.get('tracker_station', plan.get('tracker_station'))
        if ts is not None:
            rd.string({'tracker_station': ts}, f'{k}.tracker_station')
            if ts not in stations:
                rd.fail(f'{k}.tracker_station', f'one of {sorted(stations)}', ts)
            if carrier == 'agv_robot' and not rig.get('ics_nests'):
                rd.fail('rig.ics_nests', 'ICS nests for the tracker to follow the scanner')
            entry['tracker_station'] = ts
        if s.get('survey') is not None:
            if ts is None:
                rd.fail(f'{k}.survey', 'a tracker_station to survey from')
            entry['survey'] = _targets(rd, s.get('survey'), f'{k}.survey', artifacts,
                                       seen_ids)
        entry['survey_repeats'] = rd.integer(s, f'{k}.survey_repeats', default=1, min=1)
        elements = {e.id: (a, e) for a in artifacts for e in a.elements}
        for h in (h for a in artifacts for e in a.elements for h in e.holes):
            elements[h['id']] = None
        for j, v in enumerate(rd.items(s, f'{k}.viewpoints')):
            vk = f'{k}.viewpoints[{j}]'
            if not isinstance(v, dict):
                rd.fail(vk, 'a viewpoint mapping {look_at, direction}', v)
            rd.only(v, vk, ('name', 'look_at', 'direction', 'up', 'offset_m', 'frame', 'scans'))
            look = v.get('look_at')
            R_frame = None
            if isinstance(look, dict):  # {artifact: name, xyz: [..]}: a point of an artifact
                rd.only(look, f'{vk}.look_at', ('artifact', 'xyz'))
                an = rd.string(look, f'{vk}.look_at.artifact')
                arts = {a.name: a for a in artifacts}
                if an not in arts:
                    rd.fail(f'{vk}.look_at.artifact', f'one of {sorted(arts)}', an)
                T_art = arts[an].T_world_artifact
                look = (T_art @ np.append(rd.vector(look, f'{vk}.look_at.xyz'), 1.0))[:3]
                R_frame = T_art[:3, :3]
                if v.get('frame', 'world') not in ('world', 'artifact'):
                    rd.fail(f'{vk}.frame', 'world or artifact', v.get('frame'))
            elif isinstance(look, int) and not isinstance(look, bool):
                if look not in elements:
                    rd.fail(f'{vk}.look_at', 'a target id of the scenario', look)
                if v.get('frame') == 'artifact' and elements[look] is None:
                    rd.fail(f'{vk}.frame', 'world for a hole (holes carry their own normal)')
            elif v.get('frame', 'world') != 'world':
                rd.fail(f'{vk}.frame', 'world when look_at is a world point', v.get('frame'))
            elif not (isinstance(look, list) and len(look) == 3):
                rd.fail(f'{vk}.look_at', 'a target id, a world point [x, y, z] or '
                        '{artifact: name, xyz: [x, y, z]}', look)
            else:
                look = rd.vector(v, f'{vk}.look_at')
            entry['viewpoints'].append({
                'name': rd.string(v, f'{vk}.name', default=f'{entry["name"]}/vp{j + 1}'),
                'look_at': look,
                'direction': rd.vector(v, f'{vk}.direction', default=[0, 0, 1], unit=True),
                'up': rd.vector(v, f'{vk}.up', default=[1, 0, 0], unit=True),
                'offset_m': rd.number(v, f'{vk}.offset_m', default=0.0),
                'frame': rd.string(v, f'{vk}.frame', default='world',
                                   choices=['world', 'artifact']),
                'R_frame': R_frame,
                'scans': rd.integer(v, f'{vk}.scans', default=1, min=1),
            })
        out['stations'].append(entry)
    if not out['survey'] and not out['stations']:
        rd.fail('plan', 'a survey or agv_stations (nothing would be measured)')
    return out
