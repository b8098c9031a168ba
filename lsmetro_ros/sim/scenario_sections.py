"""Readers of a scenario's sections: artifacts and their elements, the rig, the iGPS and
the plan.  Each takes the file's :class:`~lsmetro_ros.io.schema.Reader`, so a problem names
the file and the dotted key."""
from __future__ import annotations

from typing import Any

import numpy as np

from lsmetro_ros.io.schema import Reader
from lsmetro_ros.sim._files import merge
from lsmetro_ros.sim.scenario_model import ELEMENT_TYPES, KINDS, Artifact, Element

#: the keys of an artifact (and of a design it names)
ARTIFACT_KEYS = ('name', 'design', 'type', 'pose', 'frame', 'kind', 'id_base', 'elements',
                 'calibration_sigma_m', 'certified', 'occludes')
#: the keys of each element type besides type, id and xyz
ELEMENT_KEYS = {
    'nest': ('ball_diameter_m', 'scan_ball', 'igps_receiver', 'normal'),
    'ceramic_sphere': ('diameter_m', 'normal', 'stem_m'),
    'tooling_ball': ('diameter_m', 'normal', 'stem_m'),
    'plane_patch': ('normal', 'x_axis', 'size_m', 'thickness_m', 'holes'),
    'cylinder': ('axis', 'radius_m', 'length_m'),
}


def read_artifact(rd: Reader, a, key, designs, seen_ids, frames) -> Artifact:
    """One ``artifacts[i]`` entry (merged onto its design), its pose resolved in ``world``."""
    if not isinstance(a, dict):
        rd.fail(key, 'an artifact mapping', a)
    rd.only(a, key, ARTIFACT_KEYS)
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
        a = merge({k: v for k, v in d.items() if k != 'elements'}, a)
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
    rd.only(e, key, ('type', 'id', 'xyz', *ELEMENT_KEYS[typ]))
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


def read_rig(rd: Reader, rig, seen_ids) -> dict:
    """The ``rig`` section: scanner mounting, ICS nests and iGPS receivers."""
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


def read_igps(rd: Reader, ig) -> dict:
    """The ``igps`` section: the iGPS frame in ``world`` and its transmitters."""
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


def read_plan(rd: Reader, plan, stations, artifacts, seen_ids, instruments, rig,
              igps) -> dict:
    """The ``plan`` section: timing, tracker surveys and scan stations with viewpoints."""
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
