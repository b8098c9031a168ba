"""The DDS set-up every process of the package makes before ``rclpy.init``.

:func:`apply` (or :func:`prepare` in a node's ``main``) does three things:

* **the transport profile**: ``FASTDDS_DEFAULT_PROFILES_FILE`` = ``config/dds/
  lsmetro_fastdds.xml`` (shared memory for the big clouds, UDP on 127.0.0.1 only, no
  multicast), unless the user chose a file (``FASTDDS_DEFAULT_PROFILES_FILE`` set), opted out
  (``LSMETRO_DDS_PROFILE=none``) or picked another (``LSMETRO_DDS_PROFILE=PATH``), or the RMW
  is not Fast DDS.  With the package's profile, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
  is handed to the profile's loopback locators (the process runs with ``SYSTEM_DEFAULT``):
  rmw_fastrtps' own LOCALHOST set-up adds an any-address discovery locator for which Fast DDS
  3.2 opens sending sockets on 0.0.0.0 and on every interface (docs/security.md);
* **DDS-Security**: ``LSMETRO_SECURITY=DIR`` (a ROS 2 keystore) sets ``ROS_SECURITY_KEYSTORE``,
  ``ROS_SECURITY_ENABLE=true`` and ``ROS_SECURITY_STRATEGY=Enforce``; where the Fast DDS
  library has no security plugins (the PyPI wheels) it is refused by name, as is
  ``ROS_SECURITY_ENABLE=true``, instead of the RMW's traceback;
* **glibc's allocator** (:func:`tune_malloc`, unless ``LSMETRO_MALLOC_TUNING=0``).

Example (a node's ``main``)::

    from lsmetro_ros.nodes import _dds

    _dds.prepare('relay')       # before rclpy.init
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from lsmetro_ros.errors import LsmetroError

PROFILE = 'lsmetro_fastdds.xml'
RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
_PROFILE_VAR = 'FASTDDS_DEFAULT_PROFILES_FILE'
#: a string that Fast DDS's security plugin factory holds only when built with SECURITY=ON
_PLUGIN_MARK = b'builtin.PKI-DH'


class SecurityUnavailable(LsmetroError):
    """DDS-Security asked for, on a Fast DDS built without its plugins."""


def profile_path() -> Path | None:
    """The package's Fast DDS profile (config/dds/), installed or in the source tree."""
    from lsmetro_ros.paths import config_dir

    path = config_dir() / 'dds' / PROFILE
    return path if path.is_file() else None


def _is_package_profile(path: str | Path) -> bool:
    own = profile_path()
    try:
        return own is not None and Path(path).resolve() == own.resolve()
    except OSError:
        return False


def profile_env(environ=None) -> dict[str, str]:
    """The variables that :func:`apply` sets for the transport profile (see the module)."""
    environ = os.environ if environ is None else environ
    if environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return {}
    choice = environ.get('LSMETRO_DDS_PROFILE', '')
    env: dict[str, str] = {}
    if _PROFILE_VAR in environ:
        path = environ[_PROFILE_VAR]
    elif choice == 'none':
        return {}
    else:
        path = Path(choice) if choice else profile_path()
        if path is None:
            return {}
        env[_PROFILE_VAR] = str(path)
    if environ.get(RANGE, '').upper() == 'LOCALHOST' and _is_package_profile(path):
        env[RANGE] = 'SYSTEM_DEFAULT'
    return env


def fastdds_library() -> Path | None:
    """The ``libfastdds`` shared object the RMW will load (the first on the library path:
    ``LD_LIBRARY_PATH``, ``sys.prefix/lib`` of the wheels, the ament prefixes)."""
    dirs = [d for d in os.environ.get('LD_LIBRARY_PATH', '').split(os.pathsep) if d]
    dirs.append(os.path.join(sys.prefix, 'lib'))
    dirs += [os.path.join(p, 'lib') for p in
             os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for d in dirs:
        for name in ('libfastdds.so', 'libfastrtps.so'):
            cand = Path(d) / name
            if cand.exists():
                return cand.resolve()
    return None


def security_plugins(library: Path | None = None) -> bool | None:
    """Whether ``library`` (default :func:`fastdds_library`) was built with the builtin
    DDS-Security plugins (PKI-DH, Access-Permissions, AES-GCM-GMAC); None if not found."""
    import mmap

    library = library or fastdds_library()
    if library is None:
        return None
    with open(library, 'rb') as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
        return m.find(_PLUGIN_MARK) >= 0


def security_env(environ=None) -> dict[str, str]:
    """The ``ROS_SECURITY_*`` variables for ``LSMETRO_SECURITY=DIR``; raises
    :class:`SecurityUnavailable` where the library lacks the plugins and security is asked
    for (``LSMETRO_SECURITY`` or ``ROS_SECURITY_ENABLE=true``), and
    :class:`~lsmetro_ros.errors.FileFormatError` for a DIR that is no keystore."""
    from lsmetro_ros.errors import FileFormatError

    environ = os.environ if environ is None else environ
    keystore = environ.get('LSMETRO_SECURITY', '')
    asked = 'LSMETRO_SECURITY' if keystore else (
        'ROS_SECURITY_ENABLE' if environ.get('ROS_SECURITY_ENABLE', '') == 'true' else '')
    if not asked:
        return {}
    if environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') == 'rmw_fastrtps_cpp' \
            and security_plugins() is False:
        raise SecurityUnavailable(
            f'{asked}: the Fast DDS library of this install ({fastdds_library()}) is built '
            f'without the DDS-Security plugins (builtin.PKI-DH, Access-Permissions, '
            f'AES-GCM-GMAC), so the nodes cannot authenticate or encrypt; use a ROS 2 '
            f'install with SROS2 (docs/security.md) or unset {asked}')
    if not keystore:
        return {}
    if not (Path(keystore) / 'enclaves').is_dir():
        raise FileFormatError(keystore, 'not a ROS 2 keystore (no enclaves/ folder): make one '
                              'with ros2 security create_keystore', 'LSMETRO_SECURITY')
    return {'ROS_SECURITY_KEYSTORE': str(Path(keystore).resolve()),
            'ROS_SECURITY_ENABLE': 'true', 'ROS_SECURITY_STRATEGY': 'Enforce'}


def tune_malloc() -> bool:
    """Keep big buffers on glibc's heap (no ``mmap`` per allocation, no trimming): every
    30 MB message that rclpy and the RMW allocate per cloud (the received bytes, the
    ``std::string`` of a serialised publish) then reuses warm pages instead of page-faulting
    fresh ones. Returns False where glibc's ``mallopt`` is not available."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6')
        m_trim_threshold, m_mmap_max = -1, -4
        ok = libc.mallopt(m_mmap_max, 0) == 1
        ok = libc.mallopt(m_trim_threshold, 1 << 30) == 1 and ok
        return ok
    except (OSError, AttributeError):
        return False


def apply() -> None:
    """The whole set-up (module docstring) in this process' environment, before
    ``rclpy.init``; raises :class:`SecurityUnavailable` or FileFormatError on a refused
    security request.  Safe to call twice."""
    os.environ.update(security_env())
    os.environ.update(profile_env())
    if os.environ.get('LSMETRO_MALLOC_TUNING', '1') != '0':
        tune_malloc()


def prepare(name: str) -> None:
    """:func:`apply` for a node's ``main``: a refusal is one ``error: NAME: ...`` line and
    exit code 1."""
    try:
        apply()
    except LsmetroError as e:
        print(f'error: {name}: {e}', file=sys.stderr)
        raise SystemExit(1) from None
