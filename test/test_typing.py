"""mypy is clean on lsmetro_ros/core with the project's configuration (mypy.ini: core/se3.py
strict).  Skipped when mypy (the dev extra) is not installed."""
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# a cold run (no .mypy_cache yet) reads the numpy and scipy stubs: up to a few minutes on a
# loaded 2-core machine; warm runs take seconds
pytestmark = pytest.mark.timeout(900)


def test_mypy_core_clean():
    if importlib.util.find_spec('mypy') is None:
        pytest.skip('mypy is not installed (the dev extra)')
    r = subprocess.run([sys.executable, '-m', 'mypy', '--config-file', 'mypy.ini'],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert 'Success' in r.stdout
