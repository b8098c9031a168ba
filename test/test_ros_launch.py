"""``lsmetro launch`` / ``lsmetro run``: a node graph in separate processes, through real DDS."""
import os
import re
import signal
import subprocess
import sys
import textwrap

import pytest
from _dds import env as _env

pytestmark = pytest.mark.ros

pytest.importorskip('rclpy')

SUBSCRIBER = textwrap.dedent('''
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy
    from sensor_msgs.msg import PointCloud2
    from lsmetro_ros.io.messages import cloud_from_msg
    want, deadline = int(sys.argv[1]), time.monotonic() + float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node('test_subscriber')
    got = []
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(PointCloud2, '/tracker/measurements',
                             lambda m: got.append((m.header.frame_id, len(cloud_from_msg(m)))),
                             qos)
    while len(got) < want and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    print('received', len(got), got[0] if got else None, flush=True)
    node.destroy_node()
    rclpy.shutdown()
    sys.exit(0 if len(got) >= want else 1)
''')




def _write_graph(path, nodes_yaml):
    path.write_text('graph: test\nnodes:\n' + textwrap.dedent(nodes_yaml))
    return path


def _pids(stderr_text):
    return [int(p) for p in re.findall(r'started \S+ \(pid (\d+)\)', stderr_text)]


def _gone(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_launch_graph_publishes_to_a_subscriber_process_and_stops_on_sigint(tmp_path):
    graph = _write_graph(tmp_path / 'g.yaml', '''
        - name: sim_clock
          executable: sim_clock
          parameters: [sim_clock.yaml, {rate: 20.0, period: 0.1}]
        - name: laser_tracker
          executable: laser_tracker
          parameters: [laser_tracker.yaml, {scenario: rlshs-field, seed: 0}]
          required: true
    ''')
    launcher = subprocess.Popen([sys.executable, '-m', 'lsmetro_ros', 'launch', str(graph),
                                 '--grace', '15'], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=_env())
    try:
        sub = subprocess.run([sys.executable, '-c', SUBSCRIBER, '3', '90'], capture_output=True,
                             text=True, timeout=150, env=_env())
        assert sub.returncode == 0, sub.stdout + sub.stderr[-2000:]
        assert "received" in sub.stdout and "'tracker_1', 1)" in sub.stdout
        assert launcher.poll() is None, 'the graph should still run'
        launcher.send_signal(signal.SIGINT)
        out, err = launcher.communicate(timeout=60)
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.communicate()
    assert launcher.returncode == 0, err[-3000:]
    assert 'SIGINT: stopping 2 node(s)' in err
    pids = _pids(err)
    assert len(pids) == 2 and all(_gone(p) for p in pids)
    assert '[laser_tracker]' in out     # node output relayed with its name


def test_launch_reports_a_dying_node_and_stops_the_graph(tmp_path):
    graph = _write_graph(tmp_path / 'g.yaml', '''
        - name: good_clock
          executable: sim_clock
        - name: bad_clock
          executable: sim_clock
          parameters: [{rate: -1.0}]
          required: true
    ''')
    r = subprocess.run([sys.executable, '-m', 'lsmetro_ros', 'launch', str(graph)],
                       capture_output=True, text=True, timeout=120, env=_env())
    assert r.returncode == 1
    assert re.search(r'node bad_clock \(pid \d+\) died with exit code 1', r.stderr), r.stderr
    assert 'bad_clock is required: stopping the graph' in r.stderr
    assert all(_gone(p) for p in _pids(r.stderr))


def test_launch_bad_graph_and_run_unknown_node(tmp_path, capsys):
    from lsmetro_ros.cli import main

    graph = _write_graph(tmp_path / 'g.yaml', '''
        - name: x
          executable: no_such_node
    ''')
    assert main(['launch', str(graph)]) == 1
    err = capsys.readouterr().err
    assert err.startswith('error:') and 'nodes[0].executable' in err and 'sim_clock' in err
    assert main(['run', 'no_such_node']) == 1
    err = capsys.readouterr().err
    assert 'error: NODE: expected one of:' in err and 'recorder' in err


PUBLISHER = textwrap.dedent('''
    import sys, time
    import rclpy
    from std_msgs.msg import String
    from lsmetro_ros.nodes import _common as C
    n = int(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node('test_publisher')
    pub = node.create_publisher(String, '/test/data', C.qos_measurements())
    deadline = time.monotonic() + 60
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    for k in range(n):
        pub.publish(String(data=f'message {k}'))
    print('published', n, flush=True)
    time.sleep(20)   # keep the writer alive for reliable delivery; the test kills us
''')


def test_run_recorder_loses_nothing_on_sigint(tmp_path):
    """``lsmetro run recorder --ros-args ...`` gets SIGINT right after a burst: every message
    of the burst is in the closed bag."""
    bag = tmp_path / 'bag'
    rec = subprocess.Popen([sys.executable, '-m', 'lsmetro_ros', 'run', 'recorder',
                            '--ros-args', '-p', f'output:={bag}', '-p', 'use_sim_time:=false',
                            '-p', "topics:=['/test/data']"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    pub = subprocess.Popen([sys.executable, '-c', PUBLISHER, '500'], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, env=_env())
    try:
        line = pub.stdout.readline()
        assert line.startswith('published 500'), pub.stderr.read()[-2000:]
        rec.send_signal(signal.SIGINT)
        out, err = rec.communicate(timeout=60)
    finally:
        for p in (rec, pub):
            if p.poll() is None:
                p.kill()
                p.communicate()
    assert rec.returncode == 0, err[-2000:]
    assert 'recorder: wrote 500 messages' in out, out + err[-2000:]
    from lsmetro_ros.io.bag import bag_info, read_messages

    assert bag_info(bag)['topics']['/test/data']['count'] == 500
    texts = [m.data for _, _, m in read_messages(bag)]
    assert texts == [f'message {k}' for k in range(500)]


def test_cell_graph_and_launch_file_describe_the_same_nodes():
    from pathlib import Path

    from lsmetro_ros.cli.launch import load_graph, node_command

    root = Path(__file__).resolve().parents[1]
    graph = load_graph(root / 'config' / 'graphs' / 'cell.yaml', overrides={'seed': 4})
    names = [n['name'] for n in graph['nodes']]
    assert names == ['sim_clock', 'laser_tracker', 'igps', 'scanner', 'agv_robot']
    assert all(n['params']['seed'] == 4 for n in graph['nodes'])
    assert all(f.is_file() for n in graph['nodes'] for f in n['param_files'])
    cmd = node_command(graph['nodes'][1])
    assert cmd[cmd.index('--ros-args') + 2] == '__node:=laser_tracker'
    # the ros2 launch file imports without the launch packages and says what to do instead
    import importlib.util

    spec = importlib.util.spec_from_file_location('cell_launch',
                                                  root / 'launch_scripts' / 'cell.launch.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    if mod.LaunchDescription is None:
        with pytest.raises(RuntimeError, match='lsmetro launch'):
            mod.generate_launch_description()
