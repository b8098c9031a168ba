"""Schemas of the configuration files read as plain dicts: verification configs
(``config/verify/*.yaml``), node graphs (``config/graphs/*.yaml``), certificates and bar
calibrations (``certificates.yaml``, ``bars.yaml``).

Each ``load_*`` reads the file with :func:`lsmetro_ros.io.fileio.load_yaml` and checks it
against its :mod:`lsmetro_ros.io.schema` spec: unknown keys and wrong types are refused by
key path before any consumer looks at the data (the consumers read the checked dict).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from lsmetro_ros.io.fileio import load_yaml
from lsmetro_ros.io.schema import AnyOf, Bool, Free, Int, Map, Null, Num, Reader, Seq, Str

VERSION = 1
_POS = Num(positive=True)
_NONNEG = Num(min=0.0)
_XYZ = Seq(Num(), 3, 3)
_GRID = {'grid_spacing_m': _POS, 'grid_spacing_m_quick': _POS}
_PAIR = Map({'name': Str(), 'a': Int(min=0), 'b': Int(min=0), 'calibrated_mm': _POS},
            required=('name', 'a', 'b'))

#: ``format: lsmetro-verify``: the sections the acceptance tests and reproductions read
VERIFY = Map({
    'format': Str(('lsmetro-verify',)), 'version': Int(VERSION, VERSION), 'paper': Str(),
    'lengths': Map({'scenario': Str(), 'mpe_limit_mm': _POS, 'ball_diameter_mm': _POS,
                    'scanner_sigma_mm': _POS, 'scanner_accuracy_mm': _POS,
                    'adm_const_um': _NONNEG, 'adm_per_m_um': _NONNEG, **_GRID}),
    'ring': Map({'scenario': Str(), 'mpe_limit_mm': _POS, 'crop_mm': _POS, **_GRID}),
    'igps': Map({'scenario': Str(), 'mpe_limit_mm': _POS, 'epochs_per_point': Int(min=1),
                 **_GRID}),
    'sse': Map({'scenario': Str(), 'mpe_limit_mm': _POS, 'sphere_diameter_mm': _POS,
                'scanner_sigma_mm': _POS, 'label_gate_mm': _POS, 'pose_window_s': _POS,
                'plate_aid': AnyOf((Map({'flatness_rad': _POS, 'flatness_m': _POS}), Null()),
                                   'a mapping {flatness_rad, flatness_m} or null'),
                'pairs': Seq(_PAIR, 1), **_GRID}),
    'transfer': Map({'scenario': Str(), 'method': Str(), 'mpe_limit_mm': _POS}),
    'calibration': Map({'scenario': Str(), **_GRID}),
    'alignment': Map({'epochs_per_point': Int(min=1)}),
}, required=('format', 'version'))

#: ROS parameter values: scalars or lists of scalars
_PARAM = AnyOf((Bool(), Int(), Num(), Str(), Seq(AnyOf((Bool(), Int(), Num(), Str()),
                                                     'a scalar'))),
               'a parameter value (bool, integer, number, string or a list of them)')
#: a node graph of ``lsmetro launch``
GRAPH = Map({
    'graph': Str(), 'parameters': Map(values=_PARAM),
    'nodes': Seq(Map({'name': Str(), 'executable': Str(),
                      'parameters': Seq(AnyOf((Str(), Map(values=_PARAM)),
                                              'a parameter file name or a mapping')),
                      'remap': Map(values=Str()), 'required': Bool(),
                      'args': Seq(Str())}, required=('executable',)), 1),
}, required=('nodes',))

_PROVENANCE = Map(values=Free())
#: ``format: lsmetro-certificates`` (``Cell.certificates()``: published calibration data)
CERTIFICATES = Map({
    'format': Str(('lsmetro-certificates',)), 'version': Int(VERSION, VERSION),
    'scenario': Str(), 'provenance': _PROVENANCE,
    'artifacts': Map(values=Map({
        'type': Str(), 'kind': Int(min=0), 'certified': Bool(), 'distance_sigma_m': _NONNEG,
        'points': Map(values=_XYZ), 'radii': Map(values=_NONNEG),
        'distances': Seq(Map({'a': Int(min=0), 'b': Int(min=0), 'distance_m': _POS},
                             required=('a', 'b', 'distance_m')))})),
    'rig': Map({'distance_sigma_m': _NONNEG, 'ics_nests': Map(values=_XYZ),
                'igps_receivers': Seq(Map({'id': Int(min=0), 'sensor': Int(min=0),
                                           'xyz': _XYZ}, required=('id', 'sensor', 'xyz'))),
                'scanner': Map({'model': Str(), 'point_sigma_m': _NONNEG,
                                'per_scan_strain': _NONNEG, 'per_scan_rotation_rad': _NONNEG,
                                'per_scan_translation_m': _NONNEG})}),
}, required=('artifacts',))

#: ``format: lsmetro-bars`` (docs/field.md)
BARS = Map({
    'format': Str(('lsmetro-bars',)), 'version': Int(VERSION, VERSION),
    'provenance': _PROVENANCE,
    'bars': Seq(Map({'name': Str(), 'sigma_m': _NONNEG, 'nests': Map(values=_XYZ),
                     'distances': Seq(Map({'a': Int(min=0), 'b': Int(min=0),
                                           'length_m': AnyOf((_POS, Null()), 'a length or null'),
                                           'sigma_m': _NONNEG},
                                          required=('a', 'b', 'length_m')))}), 1),
}, required=('bars',))


def load_checked(path, spec: Map) -> dict[str, Any]:
    """``path`` parsed and checked against ``spec`` (raises FileFormatError by key path)."""
    return Reader(path).check(load_yaml(path), spec)


def load_verify_config(path) -> dict[str, Any]:
    """A verification config (``format: lsmetro-verify``), checked."""
    return load_checked(path, VERIFY)


def load_graph_file(path) -> dict[str, Any]:
    """A node graph of ``lsmetro launch``, checked (node names and files: cli/launch)."""
    return load_checked(path, GRAPH)


def load_certificates(path) -> dict[str, Any]:
    """A certificates file (``lsmetro-certificates``) or a bars file (``lsmetro-bars``, or
    a mapping with ``bars``), checked."""
    data = load_yaml(path)
    rd = Reader(Path(str(path)))
    if isinstance(data, dict) and (data.get('format') == 'lsmetro-bars' or 'bars' in data):
        return rd.check(data, BARS)
    if isinstance(data, dict) and data.get('format') not in (None, 'lsmetro-certificates'):
        rd.fail('format', "'lsmetro-certificates' or 'lsmetro-bars'", data.get('format'))
    return rd.check(data, CERTIFICATES)
