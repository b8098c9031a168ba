"""A node that cannot start says why in one line and exits 1 (as `ros2 run` users expect)."""
import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('node, params, match', [
    ('laser_tracker', ['-p', 'scenario:=no-such-cell'], "no scenario 'no-such-cell'"),
    ('globalizer', ['-p', 'calibration_file:=/no/such/calib.yaml', '-p',
                    'field_file:=/no/such/field.yaml'], '/no/such/calib.yaml: no such file'),
])
def test_refusal_is_one_error_line_and_exit_1(node, params, match):
    r = subprocess.run([sys.executable, '-m', 'lsmetro_ros.cli.run', node, '--ros-args',
                        *params], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert lines[-1].startswith(f'error: {node}: ') and match in lines[-1], r.stderr
    assert 'Traceback' not in r.stderr
