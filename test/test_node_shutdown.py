"""A node stops cleanly on SIGINT/SIGTERM at any moment of its life, and a DDS teardown that
hangs cannot hang the process (``nodes._common.run_node``)."""
import signal
import subprocess
import sys
import time

import pytest
from _dds import env as _env
from _dds import start_globalizer as _start
from _dds import write_files as _write_files

pytestmark = [pytest.mark.ros, pytest.mark.integration]


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_signal_while_starting_or_running_stops_cleanly(tmp_path, sig):
    pytest.importorskip('rclpy')
    calib, field = _write_files(tmp_path)
    # from before rclpy.init (the default action) through construction to spinning
    for delay in (0.3, 0.8, 1.2, 1.6, 2.5, 4.0):
        proc = _start(calib, field)
        time.sleep(delay)
        proc.send_signal(sig)
        try:
            _, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f'globalizer still running 30 s after {sig.name} at {delay} s')
        assert proc.returncode in (0, -sig), (delay, proc.returncode, err[-2000:])
        # SIGTERM (what launchers and tests send): no traceback at any moment.  Ctrl-C may
        # leave Python's own KeyboardInterrupt report when it lands before rclpy's handler
        # is installed (imports) or inside a ctypes callback of numba's loader
        if sig == signal.SIGTERM:
            assert 'Traceback' not in err, (delay, err[-2000:])


HANGING = r'''
import os
import signal
import time
from lsmetro_ros.nodes import _common as C
from rclpy.node import Node

C.TEARDOWN_TIMEOUT_S = 1.0


class Hangs(Node):
    def __init__(self):
        super().__init__('hangs')
        self.create_timer(0.2, lambda: os.kill(os.getpid(), signal.SIGTERM))

    def close(self):
        print('closed', flush=True)

    def destroy_node(self):
        time.sleep(600)


raise SystemExit(C.run_node(Hangs))
'''


def test_hanging_teardown_exits_after_its_timeout_with_close_done():
    pytest.importorskip('rclpy')
    t = time.monotonic()
    r = subprocess.run([sys.executable, '-c', HANGING], capture_output=True, text=True,
                       timeout=60, env=_env())
    assert time.monotonic() - t < 30
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == 'closed'
    assert 'DDS teardown took over 1 s' in r.stderr
