"""The code is linted like the ecosystem (ruff, line length 99: ruff.toml)."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_clean():
    ruff = shutil.which('ruff') or str(Path(sys.executable).with_name('ruff'))
    if not Path(ruff).exists():
        pytest.skip('ruff is not installed (the dev extra)')
    r = subprocess.run([ruff, 'check', 'lsmetro_ros', 'test', 'launch_scripts', 'setup.py'],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-4000:]


def test_cli_help_stays_light():
    """``lsmetro --help`` must not import the numerical core (it is typed often)."""
    code = ('import sys; import lsmetro_ros.cli as c; c.build_parser(); '
            'heavy = [m for m in ("scipy.stats", "open3d", "rclpy", "lsmetro_ros.core.network")'
            ' if m in sys.modules]; print(heavy); sys.exit(1 if heavy else 0)')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr[-2000:]
    from lsmetro_ros.cli import field
    from lsmetro_ros.core import fieldbuild

    assert field.METHODS == fieldbuild.METHODS and field.DATUMS == fieldbuild.DATUMS
