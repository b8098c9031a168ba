"""Shared by the scenario and instrument readers: the file version, finding a file by name
or path in ``config/``, and the deep merge behind ``extends`` and ``design``."""
from __future__ import annotations

import copy
from pathlib import Path

from lsmetro_ros.paths import config_dir

VERSION = 1


def resolve(name_or_path, sub: str) -> Path:
    """A path as given (a ``.yaml`` name, an existing file or a path with ``/``), else the
    built-in ``config/<sub>/<name>.yaml``."""
    p = Path(str(name_or_path))
    if p.suffix in ('.yaml', '.yml') or p.exists() or '/' in str(name_or_path):
        return p
    return config_dir() / sub / f'{name_or_path}.yaml'


def merge(base, child):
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
                out[k] = merge(base[k], v) if k in base else copy.deepcopy(v)
        return out
    return copy.deepcopy(child)
