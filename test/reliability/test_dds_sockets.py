"""DDS stays on loopback: no socket of a node is bound outside 127.0.0.0/8 (``ss``).

A node is started as the package starts it (``python -m lsmetro_ros run NODE``, the suite's
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and domain), a plain rclpy process without the
package's profile talks to it (discovery and data have then opened every socket they
need), and ``ss -uatpn`` lists the node's UDP and TCP sockets by pid: each must be bound to
a loopback address (0.0.0.0 counts as outside).  The control run without the profile
(``LSMETRO_DDS_PROFILE=none``) shows the sockets on 0.0.0.0 that the profile removes.
"""
import ipaddress
import os
import shutil
import subprocess
import sys
import time

import pytest

pytest.importorskip('rclpy')
pytestmark = [pytest.mark.ros,
              pytest.mark.skipif(shutil.which('ss') is None, reason='needs ss (iproute2)')]

# a plain rclpy listener (no package set-up): exits 0 on the first /clock message
_LISTENER = """
import sys, time
import rclpy
from rosgraph_msgs.msg import Clock
rclpy.init()
node = rclpy.create_node('socket_test_listener')
got = []
node.create_subscription(Clock, '/clock', got.append, 10)
end = time.monotonic() + float(sys.argv[1])
while not got and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
sys.exit(0 if got else 3)
"""


def sockets(pid: int) -> list[tuple[str, str]]:
    """(netid, local address) of every UDP/TCP socket of process ``pid`` (``ss -uatpnH``)."""
    out = subprocess.run(['ss', '-uatpnH'], capture_output=True, text=True, check=True).stdout
    found = []
    for line in out.splitlines():
        if f'pid={pid},' not in line:
            continue
        cols = line.split()
        found.append((cols[0], cols[4]))       # netid state recv-q send-q local peer ...
    return found


def host_of(local: str) -> str:
    host = local.rsplit(':', 1)[0].strip('[]')
    return host.split('%', 1)[0]               # 'fe80::1%eth0' -> 'fe80::1'


def is_loopback(local: str) -> bool:
    host = host_of(local)
    if host == '*':
        return False
    return ipaddress.ip_address(host).is_loopback


def _run_node_and_listen(env, node='sim_clock', listen_s=20.0):
    proc = subprocess.Popen([sys.executable, '-m', 'lsmetro_ros', 'run', node],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    try:
        plain = {k: v for k, v in env.items()
                 if k not in ('FASTDDS_DEFAULT_PROFILES_FILE', 'LSMETRO_DDS_PROFILE')}
        r = subprocess.run([sys.executable, '-c', _LISTENER, str(listen_s)], env=plain,
                           capture_output=True, text=True, timeout=listen_s + 30)
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        time.sleep(0.5)
        return r.returncode, sockets(proc.pid), proc
    finally:
        if proc.poll() is None:
            proc.send_signal(2)
        try:
            err = proc.communicate(timeout=15)[1]
        except subprocess.TimeoutExpired:
            proc.kill()
            err = proc.communicate()[1]
        proc.stderr_text = err


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if k != 'FASTDDS_DEFAULT_PROFILES_FILE'}
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.update(extra)
    return env


def test_node_sockets_are_loopback_only():
    code, socks, proc = _run_node_and_listen(_env())
    assert code == 0, 'a plain rclpy process did not receive /clock from the node'
    assert socks, 'ss listed no socket of the node'
    outside = [s for s in socks if not is_loopback(s[1])]
    assert not outside, f'sockets bound outside 127.0.0.0/8: {outside}'
    assert 'XMLPARSER' not in proc.stderr_text, proc.stderr_text[-2000:]


def test_control_without_profile_binds_any_address():
    """The same node without the package's profile: sockets on 0.0.0.0 (what the issue saw);
    this keeps the check above honest."""
    code, socks, _ = _run_node_and_listen(_env(LSMETRO_DDS_PROFILE='none'))
    assert code == 0
    assert any(not is_loopback(s[1]) for s in socks), socks


def test_is_loopback():
    assert is_loopback('127.0.0.1:7400') and is_loopback('127.8.0.1:1') and \
        is_loopback('[::1]:7400')
    assert not is_loopback('0.0.0.0:7400') and not is_loopback('*:7400')
    assert not is_loopback('192.0.2.2:7400') and not is_loopback('[::]:7400')
    assert not is_loopback('239.255.0.1:7400') and not is_loopback('[fe80::1%eth0]:5')
