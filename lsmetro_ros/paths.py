"""The package's folders on disk: its ``config/``, its share folder and the golden bags.

In a source tree (an editable install, or ``PYTHONPATH`` on a checkout) they are the
checkout's folders; in an installed package the share folder is ``share/lsmetro_ros``,
found through the ament index (colcon) or under ``sys.prefix`` (pip's data files).
This module imports nothing of the package, so that every layer may use it.
"""
from __future__ import annotations

import sys
from pathlib import Path

PACKAGE = 'lsmetro_ros'

#: the checkout that holds this package (its parent folder), if this is a source tree
SOURCE_ROOT = Path(__file__).resolve().parents[1]


def share_dir() -> Path | None:
    """The installed ``share/lsmetro_ros`` folder (ament index first, then ``sys.prefix``),
    or None when the package is not installed with its data files."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(PACKAGE)))
    except Exception:  # noqa: BLE001 - no ament index, or the package is not in it
        pass
    candidates.append(Path(sys.prefix) / 'share' / PACKAGE)
    return next((c for c in candidates if (c / 'config').is_dir()), None)


def config_dir() -> Path:
    """The package's ``config/`` folder: the source tree's, else the installed share
    folder's (``share/lsmetro_ros/config``)."""
    src = SOURCE_ROOT / 'config'
    if src.is_dir():
        return src
    share = share_dir()
    return share / 'config' if share is not None else src


def bags_dir() -> Path:
    """The golden bags of the source tree (``bags/``; not installed)."""
    return SOURCE_ROOT / 'bags'
