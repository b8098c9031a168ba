"""Atomic writes, YAML loading with clear errors, and provenance records."""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import yaml

from lsmetro_ros import __version__
from lsmetro_ros.core.plain import json_default as _json_default
from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.io.schema import parse_yaml


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename (never half-written)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # the mode an ordinary open() would give, not 0600
        with os.fdopen(fd, 'w') as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_yaml_atomic(path, data: Any) -> Path:
    """Dump ``data`` (plain Python types) as YAML, atomically."""
    return atomic_write_text(path, yaml.safe_dump(data, sort_keys=False, default_flow_style=None))


def write_json_atomic(path, data: Any) -> Path:
    """Dump ``data`` as indented JSON, atomically."""
    return atomic_write_text(path, json.dumps(data, indent=2, default=_json_default) + '\n')


def load_yaml(path) -> Any:
    """Load a YAML file; a missing, unreadable or malformed file raises
    :class:`FileFormatError` (aliases bounded: :class:`~lsmetro_ros.io.schema.BoundedSafeLoader`).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise FileFormatError(path, 'no such file') from None
    except IsADirectoryError:
        raise FileFormatError(path, 'is a directory, not a file') from None
    except UnicodeDecodeError:
        raise FileFormatError(path, 'not a text file (not UTF-8)') from None
    except OSError as e:
        raise FileFormatError(path, f'cannot read: {e.strerror}') from None
    return parse_yaml(text, path)


def file_sha256(path) -> str:
    """SHA-256 of a file, or of every file in a directory (sorted by name)."""
    path = Path(path)
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob('*') if p.is_file()) if path.is_dir() else [path]
    for p in files:
        h.update(p.name.encode())
        with open(p, 'rb') as f:
            for chunk in iter(lambda: f.read(1 << 20), b''):
                h.update(chunk)
    return h.hexdigest()


def provenance(method: str, inputs: dict[str, Any] | None = None) -> dict[str, Any]:
    """A provenance record: method, software version, UTC time, input paths and checksums.

    ``inputs`` maps a role (``'bag'``) to a path; each gets its SHA-256 beside it.
    """
    rec: dict[str, Any] = {
        'method': method,
        'software': f'lsmetro_ros {__version__}',
        'time_utc': _dt.datetime.now(_dt.UTC).isoformat(timespec='seconds'),
        'inputs': {},
    }
    for role, p in (inputs or {}).items():
        p = Path(p)
        rec['inputs'][role] = {
            'path': str(p),
            'sha256': file_sha256(p) if p.exists() else None,
        }
    return rec
