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
from scipy.spatial.transform import Rotation

from lsmetro_ros.core.se3 import check_transform, make_transform
from lsmetro_ros.errors import FileFormatError, InputError
from lsmetro_ros.io.fileio import load_yaml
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
class _Reader:
    """Typed access to a YAML mapping that raises FileFormatError(path, expectation, key)."""

    def __init__(self, path):
        self.path = Path(path)

    def fail(self, key, expected, got=None):
        msg = f'expected {expected}' + ('' if got is None else f', got {got!r}')
        raise FileFormatError(self.path, msg, key)

    def mapping(self, d, key, *, required=True) -> dict:
        v = d.get(key.rsplit('.', 1)[-1]) if isinstance(d, dict) else None
        if v is None:
            if required:
                self.fail(key, 'a mapping (missing)')
            return {}
        if not isinstance(v, dict):
            self.fail(key, 'a mapping', type(v).__name__)
        return v

    def items(self, d, key, *, required=True) -> list:
        v = d.get(key.rsplit('.', 1)[-1]) if isinstance(d, dict) else None
        if v is None:
            if required:
                self.fail(key, 'a list (missing)')
            return []
        if not isinstance(v, list):
            self.fail(key, 'a list', type(v).__name__)
        return v

    def number(self, d, key, *, default=None, min=None, max=None, positive=False) -> float:
        v = d.get(key.rsplit('.', 1)[-1], default) if isinstance(d, dict) else default
        if v is None:
            self.fail(key, 'a number (missing)')
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(key, 'a number', v)
        v = float(v)
        if not np.isfinite(v):
            self.fail(key, 'a finite number', v)
        if positive and v <= 0:
            self.fail(key, 'a positive number', v)
        if min is not None and v < min:
            self.fail(key, f'a number >= {min}', v)
        if max is not None and v > max:
            self.fail(key, f'a number <= {max}', v)
        return v

    def integer(self, d, key, *, default=None, min=None) -> int:
        v = d.get(key.rsplit('.', 1)[-1], default) if isinstance(d, dict) else default
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(key, 'an integer' + (' (missing)' if v is None else ''), v)
        if min is not None and v < min:
            self.fail(key, f'an integer >= {min}', v)
        return int(v)

    def string(self, d, key, *, default=None, choices=None) -> str:
        v = d.get(key.rsplit('.', 1)[-1], default) if isinstance(d, dict) else default
        if not isinstance(v, str):
            self.fail(key, 'a string' + (' (missing)' if v is None else ''), v)
        if choices is not None and v not in choices:
            self.fail(key, f'one of {list(choices)}', v)
        return v

    def vector(self, d, key, n=3, *, default=None, unit=False) -> np.ndarray:
        v = d.get(key.rsplit('.', 1)[-1], default) if isinstance(d, dict) else default
        if v is None:
            self.fail(key, f'a list of {n} numbers (missing)')
        try:
            arr = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            self.fail(key, f'a list of {n} numbers', v)
        if arr.shape != (n,) or not np.all(np.isfinite(arr)):
            self.fail(key, f'a list of {n} finite numbers', v)
        if unit:
            nrm = np.linalg.norm(arr)
            if nrm < 1e-12:
                self.fail(key, 'a non-zero direction', v)
            arr = arr / nrm
        return arr

    def pose(self, d, key, *, default=None) -> np.ndarray:
        v = d.get(key.rsplit('.', 1)[-1], default) if isinstance(d, dict) else default
        if v is None:
            self.fail(key, 'a pose {xyz: [..], rpy_deg: [..]} or {matrix: 4x4} (missing)')
        if not isinstance(v, dict):
            self.fail(key, 'a pose mapping {xyz, rpy_deg} or {matrix}', v)
        if 'matrix' in v:
            try:
                T = np.asarray(v['matrix'], dtype=np.float64)
                if T.shape == (4, 4) and v.get('orthonormalize', False):
                    # a matrix printed with few decimals: project onto SO(3) (<= 1e-3 off)
                    U, _, Vt = np.linalg.svd(T[:3, :3])
                    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
                    if np.abs(R - T[:3, :3]).max() > 1e-3:
                        raise InputError('matrix', 'a rotation to 1e-3', 'a larger deviation')
                    T = T.copy()
                    T[:3, :3] = R
                return check_transform(T, 'matrix', tol=1e-5)
            except (TypeError, ValueError, InputError) as e:
                self.fail(f'{key}.matrix', 'a 4x4 rigid transform', str(e))
        if 'orthonormalize' in v:
            self.fail(f'{key}.orthonormalize', 'only beside a matrix')
        unknown = set(v) - {'xyz', 'rpy_deg'}
        if unknown:
            self.fail(key, 'only the keys xyz and rpy_deg (or matrix)', sorted(unknown))
        xyz = self.vector(v, f'{key}.xyz', default=[0.0, 0.0, 0.0])
        rpy = self.vector(v, f'{key}.rpy_deg', default=[0.0, 0.0, 0.0])
        return pose_from_xyz_rpy(xyz, rpy)


def pose_from_xyz_rpy(xyz, rpy_deg) -> np.ndarray:
    """4x4 from a translation (m) and roll, pitch, yaw (deg): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    R = Rotation.from_euler('ZYX', np.asarray(rpy_deg, float)[::-1], degrees=True).as_matrix()
    return make_transform(R, xyz)


def _header(reader: _Reader, data, expected_format):
    if not isinstance(data, dict):
        reader.fail(None, 'a mapping at the top level', type(data).__name__)
    if data.get('format') != expected_format:
        reader.fail('format', repr(expected_format), data.get('format'))
    if data.get('version') != VERSION:
        reader.fail('version', f'{VERSION} (the version this software reads)',
                    data.get('version'))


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


def load_instrument(name_or_path, kind: str | None = None) -> InstrumentSpec:
    """Read and validate an instrument file; ``kind`` (an instrument type) is checked."""
    path = _resolve(name_or_path, 'instruments')
    rd = _Reader(path)
    data = load_yaml(path)
    _header(rd, data, INSTRUMENT_FORMAT)
    typ = rd.string(data, 'type', choices=INSTRUMENT_TYPES)
    if kind is not None and typ != kind:
        rd.fail('type', f'a {kind} instrument file', typ)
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
        for a in self.artifacts:
            if a.name == name:
                return a
        raise KeyError(name)

    def elements(self) -> dict[int, tuple[Artifact, Element]]:
        """Every element by global id."""
        return {e.id: (a, e) for a in self.artifacts for e in a.elements}


def _merge(base, child):
    """Deep-merge mappings (child wins, ``null`` deletes); lists and scalars are replaced."""
    if isinstance(base, dict) and isinstance(child, dict):
        out = dict(base)
        for k, v in child.items():
            if v is None:
                out.pop(k, None)
            else:
                out[k] = _merge(base[k], v) if k in base else copy.deepcopy(v)
        return out
    return copy.deepcopy(child)


def _load_raw(path: Path, depth: int = 0) -> dict:
    rd = _Reader(path)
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
    rd = _Reader(path)
    _header(rd, data, SCENARIO_FORMAT)
    name = rd.string(data, 'name')
    world = rd.string(data, 'world_frame', default='world')
    vol = rd.mapping(data, 'volume')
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
        name=name, path=path, description=str(data.get('description', '')),
        source=rd.string(data, 'source', default=''), world_frame=world,
        volume=(vmin, vmax), instruments=instruments, stations=stations,
        artifacts=artifacts, rig=rig, igps=igps, plan=plan,
        options=dict(data.get('options') or {}), raw=data)


def _artifact(rd: _Reader, a, key, designs, seen_ids, frames) -> Artifact:
    if not isinstance(a, dict):
        rd.fail(key, 'an artifact mapping', a)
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
                    bool(a.get('certified', sigma > 0)), bool(a.get('occludes', True)))


def _claim(rd, seen_ids, gid, key, owner):
    if gid in seen_ids:
        rd.fail(key, f'a unique target id (id {gid} is already used by {seen_ids[gid]})',
                gid)
    seen_ids[gid] = owner


def _element(rd: _Reader, e, key, id_base, seen_ids, owner) -> Element:
    if not isinstance(e, dict):
        rd.fail(key, 'an element mapping', e)
    typ = rd.string(e, f'{key}.type', choices=ELEMENT_TYPES)
    gid = id_base + rd.integer(e, f'{key}.id', min=0)
    _claim(rd, seen_ids, gid, f'{key}.id', owner)
    xyz = rd.vector(e, f'{key}.xyz')
    el = Element(gid, typ, xyz)
    if typ == 'nest':
        el.radius = rd.number(e, f'{key}.ball_diameter_m', default=0.0381, positive=True) / 2
        el.scan_ball = bool(e.get('scan_ball', False))
        el.igps_receiver = bool(e.get('igps_receiver', False))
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


def _rig(rd: _Reader, rig, seen_ids) -> dict:
    if not rig:
        return {}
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
        recv.append((rd.integer(n, f'{k}.id', min=0), rd.integer(n, f'{k}.sensor', min=0),
                     rd.vector(n, f'{k}.xyz')))
    if recv and len(recv) < 3:
        rd.fail('rig.igps_receivers', 'at least 3 receivers', len(recv))
    out['igps_receivers'] = recv
    return out


def _igps(rd: _Reader, ig) -> dict:
    if not ig:
        return {}
    out = {'T_world_igps': rd.pose(ig, 'igps.T_world_igps'), 'transmitters': []}
    for i, t in enumerate(rd.items(ig, 'igps.transmitters')):
        k = f'igps.transmitters[{i}]'
        if not isinstance(t, dict):
            rd.fail(k, 'a mapping {id, pose}', t)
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


def _plan(rd: _Reader, plan, stations, artifacts, seen_ids, instruments, rig, igps) -> dict:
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
        carrier = rd.string(s, f'{k}.carrier', default='agv_robot',
                            choices=['agv_robot', 'handheld'])
        if carrier == 'agv_robot' and 'agv_robot' not in instruments:
            rd.fail('instruments.agv_robot', 'an agv_robot instrument for AGV stations')
        if 'scanner' not in instruments:
            rd.fail('instruments.scanner', 'a scanner instrument for scan stations')
        entry = {'name': str(s.get('name', f'station{i + 1}')), 'carrier': carrier,
                 'pose': rd.pose(s, f'{k}.pose') if carrier == 'agv_robot' else None,
                 'tracker_station': None, 'survey': [], 'viewpoints': []}
        ts = s.get('tracker_station', plan.get('tracker_station'))
        if ts is not None:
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
            look = v.get('look_at')
            R_frame = None
            if isinstance(look, dict):  # {artifact: name, xyz: [..]}: a point of an artifact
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
                'name': str(v.get('name', f'{entry["name"]}/vp{j + 1}')),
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
