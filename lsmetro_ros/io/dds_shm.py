"""Fast DDS shared-memory segments left behind by processes that died.

Fast DDS's shared-memory transport creates one segment per participant in ``/dev/shm``
(``fastdds_<16 hex>``; the package's transport profile, config/dds/, makes it 256 MB) and
holds an exclusive ``flock`` on its companion ``fastdds_<16 hex>_el`` while the participant
lives.  A process that is killed (SIGKILL, a crash, a watchdog exit) leaves both files, and
tmpfs keeps their memory until they are removed.  A segment whose ``_el`` lock can be taken
has no living owner: :func:`clean` removes those and nothing else, so it is safe while other
DDS programs run (it is what Fast DDS's own ``fastdds shm clean`` does for segments).
"""
from __future__ import annotations

import fcntl
import os
import re
from dataclasses import dataclass
from pathlib import Path

SHM_DIR = Path('/dev/shm')
_SEGMENT = re.compile(r'^fastdds_[0-9a-f]{16}$')


@dataclass
class Segment:
    """A Fast DDS shared-memory segment in /dev/shm: its file, size and whether its owner lives."""

    path: Path
    size: int
    alive: bool


def segments(shm_dir: Path = SHM_DIR) -> list[Segment]:
    """Every Fast DDS segment in ``shm_dir`` with its size and whether its owner lives."""
    out = []
    try:
        names = sorted(os.listdir(shm_dir))
    except OSError:
        return out
    for name in names:
        if not _SEGMENT.match(name):
            continue
        path = shm_dir / name
        try:
            size = path.stat().st_size
        except OSError:
            continue
        out.append(Segment(path, size, _owner_alive(shm_dir / f'{name}_el')))
    return out


def _mtime(path: Path) -> float:
    try:
        return max(path.stat().st_mtime, path.with_name(path.name + '_el').stat().st_mtime)
    except OSError:
        try:
            return path.stat().st_mtime
        except OSError:
            return float('inf')


def _owner_alive(lock: Path) -> bool:
    """True if another process holds the segment's lock (or it cannot be checked)."""
    try:
        fd = os.open(lock, os.O_RDONLY)
    except FileNotFoundError:
        return False            # no lock file: nobody can own the segment
    except OSError:
        return True             # not ours to judge (permissions)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def clean(shm_dir: Path = SHM_DIR, *, dry_run: bool = False, min_age_s: float = 30.0
          ) -> list[Segment]:
    """Remove the segments (and their lock files) whose owner is dead; returns them.

    Segments younger than ``min_age_s`` are left alone: a participant being created right
    now may not hold its lock yet."""
    import time

    removed = []
    now = time.time()
    for seg in segments(shm_dir):
        if seg.alive or now - _mtime(seg.path) < min_age_s:
            continue
        if not dry_run:
            for p in (seg.path, seg.path.with_name(seg.path.name + '_el')):
                try:
                    p.unlink()
                except FileNotFoundError:
                    pass
                except OSError:
                    break
        removed.append(seg)
    return removed
