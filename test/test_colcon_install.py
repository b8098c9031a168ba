"""The package builds with ``colcon build`` as an ament_python package, and its installed
executables run the way ``ros2 run lsmetro_ros <node>`` runs them: from
``install/lsmetro_ros/lib/lsmetro_ros/``, with the workspace sourced, from any directory,
reading the installed ``share/lsmetro_ros/config``."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.integration, pytest.mark.timeout(900)]

ROOT = Path(__file__).resolve().parents[1]
NODES = ('laser_tracker', 'igps', 'scanner', 'agv_robot', 'sim_clock', 'recorder',
         'globalizer', 'player', 'relay', 'field_builder', 'feature_node')


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    colcon = Path(sys.executable).with_name('colcon')
    if not colcon.exists():
        pytest.skip('colcon is not installed (pip install colcon-common-extensions)')
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'lsmetro_ros'
    # the package as a user checks it out: the tracked files only
    files = subprocess.run(['git', 'ls-files', '-z'], cwd=ROOT, capture_output=True,
                           check=True).stdout.split(b'\0')
    for f in filter(None, files):
        rel = f.decode()
        if not (ROOT / rel).is_file():
            continue
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, src / rel)
    r = subprocess.run([str(colcon), 'build', '--event-handlers', 'console_direct-'],
                       cwd=ws, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return ws


def _sourced(ws, command, cwd):
    """Run ``command`` in bash after ``source install/setup.bash`` (as a ROS user would)."""
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONPATH'}
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    script = f'source {ws}/install/setup.bash && {command}'
    return subprocess.run(['bash', '-c', script], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=180)


def test_colcon_layout(workspace):
    inst = workspace / 'install' / 'lsmetro_ros'
    assert (inst / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'lsmetro_ros').is_file()
    share = inst / 'share' / 'lsmetro_ros'
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'scenarios' / 'rlshs-field.yaml').is_file()
    assert (share / 'config' / 'params' / 'globalizer.yaml').is_file()
    assert list((share / 'launch').glob('*.launch.py'))
    for name in NODES + ('lsmetro',):
        exe = inst / 'lib' / 'lsmetro_ros' / name
        assert exe.is_file() and os.access(exe, os.X_OK), name


@pytest.mark.ros   # the installed simulator runs its nodes through DDS
def test_installed_nodes_run_like_ros2_run(workspace, tmp_path):
    pytest.importorskip('rclpy')
    lib = workspace / 'install' / 'lsmetro_ros' / 'lib' / 'lsmetro_ros'
    # the installed code and the installed config are used, not the source tree
    r = _sourced(workspace, f'$(head -1 {lib}/globalizer | cut -c3-) -c "import lsmetro_ros, '
                 'lsmetro_ros.sim.scenario as s; print(lsmetro_ros.__file__); '
                 'print(s.config_dir())"', tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    code_path, config = r.stdout.split()[-2:]
    assert code_path.startswith(str(workspace / 'install')), code_path
    assert config == str(workspace / 'install' / 'lsmetro_ros' / 'share' / 'lsmetro_ros' /
                         'config')
    # a node refuses to start without its files, naming the parameter
    r = _sourced(workspace, f'{lib}/globalizer', tmp_path)
    assert r.returncode == 1 and 'calibration_file' in r.stderr, r.stderr[-2000:]
    # the installed simulator records a built-in scenario found through the ament index
    out = tmp_path / 'bag'
    r = _sourced(workspace, f'{lib}/lsmetro simulate igps-cal --out {out} --quiet '
                 '--rate 200 --end-time 20', tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert (out / 'metadata.yaml').is_file() and (out / 'truth.yaml').is_file()
