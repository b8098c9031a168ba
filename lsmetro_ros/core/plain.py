"""Plain Python from numpy: what YAML and JSON writers take."""
from __future__ import annotations

from pathlib import PurePath

import numpy as np


def to_plain(obj):
    """Numpy arrays and scalars to lists and Python numbers, paths to strings, mapping keys
    to strings, recursively through dicts, lists and tuples; anything else unchanged."""
    if isinstance(obj, dict):
        return {str(k): to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, PurePath):
        return str(obj)
    return obj


def json_default(obj):
    """``default=`` of ``json.dumps``: numpy arrays and scalars as lists and numbers."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f'not JSON serialisable: {type(obj).__name__}')
