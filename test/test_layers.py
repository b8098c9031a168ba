"""The layer map of docs/architecture.md, enforced by import-linter (``.importlinter``):
core <- io <- sim <- pipeline/verify/reproduce/report <- nodes <- bench <- cli, core and sim
never import rclpy or ROS message types, paths and errors import nothing of the package."""
import configparser
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _lint_imports(root: Path) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name('lint-imports')
    exe = str(exe) if exe.exists() else shutil.which('lint-imports')
    if exe is None:
        pytest.fail('lint-imports not installed: pip install -e .[dev] (import-linter)')
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(
        [str(root), *filter(None, [os.environ.get('PYTHONPATH')])])}
    return subprocess.run([exe, '--no-cache', str(root / '.importlinter')], cwd=root,
                          env=env, capture_output=True, text=True, timeout=120)


def test_contract_holds():
    r = _lint_imports(ROOT)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert 'Contracts: 3 kept, 0 broken.' in r.stdout, r.stdout[-2000:]


def test_contract_is_the_documented_map():
    """Nobody weakens the contract quietly: the layers, top to bottom, and the ROS ban."""
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / '.importlinter')
    layers = [ln.strip() for ln in cfg['importlinter:contract:layers']['layers'].splitlines()
              if ln.strip()]
    assert layers == ['lsmetro_ros.cli', 'lsmetro_ros.bench', 'lsmetro_ros.nodes',
                      'lsmetro_ros.pipeline : lsmetro_ros.verify : lsmetro_ros.reproduce : '
                      'lsmetro_ros.report', 'lsmetro_ros.sim', 'lsmetro_ros.io',
                      'lsmetro_ros.core']
    ros = cfg['importlinter:contract:no-ros-below-nodes']
    assert ros['type'] == 'forbidden'
    assert {'lsmetro_ros.core', 'lsmetro_ros.sim'} <= set(ros['source_modules'].split())
    assert {'rclpy', 'sensor_msgs', 'geometry_msgs', 'std_msgs'} <= set(
        ros['forbidden_modules'].split())


def test_contract_catches_a_leak(tmp_path):
    """The contract fails on a copy of the package where core imports rclpy and io imports
    cli (so that a green run above means something)."""
    copy = tmp_path / 'tree'
    shutil.copytree(ROOT / 'lsmetro_ros', copy / 'lsmetro_ros',
                    ignore=shutil.ignore_patterns('__pycache__', '*.so'))
    shutil.copy(ROOT / '.importlinter', copy / '.importlinter')
    (copy / 'lsmetro_ros' / 'core' / '_leak.py').write_text('import rclpy  # noqa\n')
    (copy / 'lsmetro_ros' / 'io' / '_leak.py').write_text(
        'from lsmetro_ros.cli import main  # noqa\n')
    r = _lint_imports(copy)
    assert r.returncode != 0
    assert 'lsmetro_ros.io._leak -> lsmetro_ros.cli' in r.stdout, r.stdout[-3000:]
    assert 'lsmetro_ros.core._leak -> rclpy' in r.stdout, r.stdout[-3000:]
