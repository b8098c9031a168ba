"""``lsmetro security check``: can this install's DDS authenticate and encrypt?

DDS-Security (the builtin PKI-DH authentication, Access-Permissions access control and
AES-GCM-GMAC crypto plugins) exists only in a Fast DDS built with ``-DSECURITY=ON``.  The
check reads the evidence: the ``libfastdds`` the RMW loads (the plugins' names are in it or
not), ``HAVE_SECURITY`` in its ``fastdds/config.hpp`` where the headers are installed, and
with ``--probe`` the RMW itself: a participant asked for security with a dummy keystore
(rmw_fastrtps refuses with "This Fast DDS version doesn't have the security libraries"
when the plugins are missing).  docs/security.md has what to do either way (SROS2).

Example::

    lsmetro security check            # one line per piece of evidence
    lsmetro security check --probe --json
"""
from __future__ import annotations

import argparse

PLUGINS = ('builtin.PKI-DH', 'builtin.Access-Permissions', 'builtin.AES-GCM-GMAC')

# a participant asked for security with an empty dummy keystore (Enforce); prints the error
_PROBE = """
import rclpy
rclpy.init(args=['--ros-args', '--enclave', '/probe'])
try:
    rclpy.create_node('lsmetro_security_probe')
    print('created')
except Exception as e:
    print('refused:', str(e).splitlines()[0][:300])
"""


def register(sub) -> None:
    p = sub.add_parser('security', help='DDS-Security: does this install have the plugins',
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ssub = p.add_subparsers(dest='security_command', metavar='ACTION', required=True)
    c = ssub.add_parser('check', help='report whether the Fast DDS security plugins exist')
    c.add_argument('--probe', action='store_true',
                   help='also ask the RMW for a secure participant (a dummy keystore)')
    c.add_argument('--json', action='store_true', help='print one JSON object')
    c.set_defaults(func=_check)


def evidence(probe: bool = False) -> dict:
    """The pieces of evidence (see the module) as a dict; ``available`` sums them up."""
    import re
    import sys
    from pathlib import Path

    from lsmetro_ros.nodes import _dds

    lib = _dds.fastdds_library()
    out: dict = {'library': str(lib) if lib else None, 'version': None,
                 'wheel': _wheel_version()}
    if lib is not None:
        names = sorted(p.name for p in lib.parent.glob(lib.name.split('.so')[0] + '.so.*.*.*'))
        m = re.search(r'\.so\.(\d+\.\d+\.\d+)$', names[-1]) if names else None
        out['version'] = m.group(1) if m else None
    if lib is not None:
        data = lib.read_bytes()
        out['plugin_names_in_library'] = {p: data.count(p.encode()) for p in PLUGINS}
        out['library_says_security_disabled'] = b'but security is disabled' in data
    header = Path(sys.prefix) / 'include' / 'fastdds' / 'config.hpp'
    if header.is_file():
        m = re.search(r'#define HAVE_SECURITY (\d)', header.read_text())
        out['config_hpp'] = str(header)
        out['HAVE_SECURITY'] = int(m.group(1)) if m else None
    if probe:
        out['rmw_probe'] = _probe()
    out['available'] = bool(lib is not None and all(out['plugin_names_in_library'].values()))
    return out


def _wheel_version() -> str | None:
    from importlib import metadata

    try:
        return f"ros-fastdds {metadata.version('ros-fastdds')}"
    except metadata.PackageNotFoundError:
        return None


def _probe() -> str:
    import os
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory(prefix='lsmetro_keystore_probe_') as d:
        enclave = Path(d) / 'enclaves' / 'probe'
        enclave.mkdir(parents=True)
        for name in ('identity_ca.cert.pem', 'cert.pem', 'key.pem', 'permissions_ca.cert.pem',
                     'governance.p7s', 'permissions.p7s'):
            (enclave / name).write_text('')
        env = {**os.environ, 'ROS_SECURITY_KEYSTORE': d, 'ROS_SECURITY_ENABLE': 'true',
               'ROS_SECURITY_STRATEGY': 'Enforce'}
        env.pop('LSMETRO_SECURITY', None)
        r = subprocess.run([sys.executable, '-c', _PROBE], env=env, capture_output=True,
                           text=True, timeout=60, check=False)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith(('created', 'refused'))]
    return lines[-1] if lines else f'no answer (exit {r.returncode}): {r.stderr[-300:]}'


def _check(args) -> int:
    import json

    ev = evidence(probe=args.probe)
    if args.json:
        print(json.dumps(ev))
        return 0
    print(f"Fast DDS library: {ev['library']} (version {ev['version']}"
          + (f", wheel {ev['wheel']})" if ev['wheel'] else ')'))
    for p, n in (ev.get('plugin_names_in_library') or {}).items():
        print(f'  {p}: {"present" if n else "absent"}')
    if 'HAVE_SECURITY' in ev:
        print(f"  HAVE_SECURITY = {ev['HAVE_SECURITY']} ({ev['config_hpp']})")
    if 'rmw_probe' in ev:
        print(f"  RMW asked for a secure participant: {ev['rmw_probe']}")
    print('security check: DDS-Security plugins ' +
          ('available: LSMETRO_SECURITY=KEYSTORE turns them on (docs/security.md)'
           if ev['available'] else 'NOT available in this install: see docs/security.md '
           '(SROS2 on a full ROS 2 install)'))
    return 0
