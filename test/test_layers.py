"""The layer rule of DESIGN.md: core and sim never import rclpy (nor message types)."""
import subprocess
import sys


def test_core_sim_io_do_not_import_rclpy():
    code = (
        'import sys, pkgutil, importlib\n'
        'import lsmetro_ros.core, lsmetro_ros.sim\n'
        'for pkg in (lsmetro_ros.core, lsmetro_ros.sim):\n'
        '    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):\n'
        '        importlib.import_module(m.name)\n'
        'bad = [m for m in sys.modules if m.split(".")[0] in '
        '("rclpy", "sensor_msgs", "geometry_msgs", "std_msgs", "nav_msgs")]\n'
        'print(",".join(bad))\n'
        'sys.exit(1 if bad else 0)\n'
    )
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert r.returncode == 0, f'core/sim pulled in: {r.stdout} {r.stderr[-2000:]}'
