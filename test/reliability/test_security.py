"""DDS-Security: what this install's Fast DDS can do, and refusals instead of false safety.

The PyPI wheels' Fast DDS is built without the security plugins (docs/security.md).  The
tests check that the package's detection agrees with the RMW itself (a participant asked
for security with a dummy keystore), and that asking for security where it cannot be had
(``LSMETRO_SECURITY=DIR`` or ``ROS_SECURITY_ENABLE=true``) stops a node with one
``error:`` line naming the variable, instead of running unprotected or with a traceback.
"""
import os
import subprocess
import sys

import pytest

from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.nodes import _dds

pytest.importorskip('rclpy')


@pytest.fixture(scope='module')
def evidence():
    from lsmetro_ros.cli.security import evidence

    return evidence(probe=True)


@pytest.mark.ros
def test_detection_agrees_with_the_rmw(evidence):
    assert evidence['library'], 'no libfastdds found on the library path'
    refused = evidence['rmw_probe'].startswith('refused')
    assert evidence['available'] == (not refused), evidence
    if not evidence['available']:
        assert 'security libraries' in evidence['rmw_probe']
        assert evidence.get('HAVE_SECURITY', 0) == 0
        assert _dds.security_plugins() is False


def _node_env(**extra):
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(('ROS_SECURITY', 'LSMETRO_SECURITY'))}
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.update(extra)
    return env


@pytest.mark.ros
@pytest.mark.parametrize('var', ['LSMETRO_SECURITY', 'ROS_SECURITY_ENABLE'])
def test_security_request_is_refused_without_plugins(tmp_path, var):
    if _dds.security_plugins() is not False:
        pytest.skip('this Fast DDS has the security plugins (a keystore test needs SROS2)')
    (tmp_path / 'enclaves').mkdir()
    value = str(tmp_path) if var == 'LSMETRO_SECURITY' else 'true'
    r = subprocess.run([sys.executable, '-m', 'lsmetro_ros', 'run', 'sim_clock'],
                       env=_node_env(**{var: value}), capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 1, r.stderr[-2000:]
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith('error: sim_clock: ' + var), r.stderr
    assert 'DDS-Security plugins' in lines[0] and 'Traceback' not in r.stderr


def test_security_env(tmp_path, monkeypatch):
    assert _dds.security_env({}) == {}
    monkeypatch.setattr(_dds, 'security_plugins', lambda library=None: True)
    with pytest.raises(FileFormatError, match='LSMETRO_SECURITY'):
        _dds.security_env({'LSMETRO_SECURITY': str(tmp_path)})
    (tmp_path / 'enclaves').mkdir()
    env = _dds.security_env({'LSMETRO_SECURITY': str(tmp_path)})
    assert env == {'ROS_SECURITY_KEYSTORE': str(tmp_path.resolve()),
                   'ROS_SECURITY_ENABLE': 'true', 'ROS_SECURITY_STRATEGY': 'Enforce'}
    monkeypatch.setattr(_dds, 'security_plugins', lambda library=None: False)
    with pytest.raises(_dds.SecurityUnavailable, match='LSMETRO_SECURITY'):
        _dds.security_env({'LSMETRO_SECURITY': str(tmp_path)})
    with pytest.raises(_dds.SecurityUnavailable, match='ROS_SECURITY_ENABLE'):
        _dds.security_env({'ROS_SECURITY_ENABLE': 'true'})
    assert _dds.security_env({'ROS_SECURITY_ENABLE': 'false'}) == {}


def test_profile_env():
    own = str(_dds.profile_path())
    assert _dds.profile_env({}) == {'FASTDDS_DEFAULT_PROFILES_FILE': own}
    # the package's profile carries out the localhost range with its own locators
    assert _dds.profile_env({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}) == {
        'FASTDDS_DEFAULT_PROFILES_FILE': own, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}
    assert _dds.profile_env({'FASTDDS_DEFAULT_PROFILES_FILE': own,
                             'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}) == {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}
    # a user's file or an opt-out is left alone, range included
    assert _dds.profile_env({'FASTDDS_DEFAULT_PROFILES_FILE': '/x.xml',
                             'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}) == {}
    assert _dds.profile_env({'LSMETRO_DDS_PROFILE': 'none'}) == {}
    assert _dds.profile_env({'LSMETRO_DDS_PROFILE': '/y.xml'}) == {
        'FASTDDS_DEFAULT_PROFILES_FILE': '/y.xml'}
    assert _dds.profile_env({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}) == {}
