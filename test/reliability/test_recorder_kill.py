"""The recorder as a real process: SIGKILL loses at most flush_period_s, gaps are reported,
the publishers' QoS is recorded and replayed, a refusal is one error line."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

rclpy = pytest.importorskip('rclpy')

from lsmetro_ros.io import bag as B  # noqa: E402

pytestmark = pytest.mark.ros
TOPIC = '/rel/pose'


def _recorder(out, *params, flush='1.0'):
    cmd = [sys.executable, '-m', 'lsmetro_ros.cli.run', 'recorder', '--ros-args',
           '-p', f'output:={out}', '-p', 'use_sim_time:=false', '-p', f'flush_period_s:={flush}',
           '-p', 'discovery_period:=0.1', *params]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, env=os.environ.copy())


class _Pub:
    """A publisher node in this process: stamped poses, optionally announced counts."""

    def __init__(self, name, topics, *, transient=()):
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from rclpy.context import Context
        from rclpy.node import Node

        from lsmetro_ros.nodes import _common as C

        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = Node(name, context=self.ctx)
        self.Msg = PoseWithCovarianceStamped
        self.pubs = {t: self.node.create_publisher(
            PoseWithCovarianceStamped, t,
            C.qos_measurements() if t in transient else C.qos_subscriber(1000))
            for t in topics}
        self.diag = C.Diagnostics(self.node, 'test publisher')
        self.sent: dict[str, list[int]] = {t: [] for t in topics}

    def wait_for_recorder(self, timeout=20.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if all(p.get_subscription_count() >= 1 for p in self.pubs.values()):
                return
            time.sleep(0.05)
        raise AssertionError('the recorder did not subscribe')

    def publish(self, topic, k):
        m = self.Msg()
        t = time.time_ns()
        m.header.stamp.sec, m.header.stamp.nanosec = t // 10**9, t % 10**9
        m.header.frame_id = 'tracker_1'
        m.pose.pose.position.x = float(k)
        self.pubs[topic].publish(m)
        self.diag.published(topic)
        self.sent[topic].append(t)

    def close(self):
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _stamps(bag_dir, topic):
    return sorted(t for _tp, _ty, t, _d in B.read_raw(bag_dir, [topic]))


def test_sigkill_loses_at_most_flush_period(tmp_path, capsys):
    out = tmp_path / 'rec'
    proc = _recorder(out, '-p', f'topics:=[{TOPIC}]')
    pub = _Pub('rel_kill_pub', [TOPIC])
    try:
        pub.wait_for_recorder()
        time.sleep(0.3)
        t_end = time.monotonic() + 3.0
        k = 0
        while time.monotonic() < t_end:
            pub.publish(TOPIC, k)
            k += 1
            time.sleep(0.01)
        t_kill = time.time_ns()
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        pub.close()
    assert not (out / 'metadata.yaml').exists()          # it really died unclosed
    assert next(out.glob('*.mcap')).stat().st_size > 0
    got = set(_stamps(out, TOPIC))
    old = [t for t in pub.sent[TOPIC] if t < t_kill - 1_000_000_000]
    assert len(old) > 100
    missing = [t for t in old if t not in got]
    assert not missing, f'{len(missing)} of {len(old)} messages older than 1 s lost'
    assert 'recovered' in capsys.readouterr().err
    # and bag recover makes it a complete bag
    res = B.recover_bag(out, tmp_path / 'fixed')
    assert res['messages'] == len(got) and B.bag_info(tmp_path / 'fixed')['recovery'] is None


def test_gap_against_announced_counts_is_reported_and_qos_recorded(tmp_path):
    out = tmp_path / 'rec'
    latched, live = '/rel/latched', '/rel/live'
    # drain_timeout_s bounds the wait for the 5 that never come
    proc = _recorder(out, '-p', f'topics:=[{latched},{live},/rel/tl,/diagnostics]',
                     '-p', 'drain_timeout_s:=1.0')
    pub = _Pub('rel_gap_pub', [latched, live, '/rel/tl'], transient=['/rel/tl'])
    try:
        pub.wait_for_recorder()
        pub.publish('/rel/tl', 0)
        time.sleep(0.3)
        for k in range(20):
            pub.publish(live, k)
            pub.publish(latched, k)
            time.sleep(0.01)
        # 5 of /rel/live's messages "lost on the way": announced, never delivered
        pub.diag.published(live, 5)
        time.sleep(0.2)
        pub.diag.publish()
        time.sleep(0.5)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        pub.close()
    assert proc.returncode == 0, err
    gaps = [ln for ln in err.splitlines() if ln.startswith('warning: recorder:')]
    assert gaps == [f'warning: recorder: {live}: received 20 of the 25 messages its '
                    'publishers announced on /diagnostics (5 missing)'], err
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    acc = json.loads(meta['custom_data']['lsmetro.recorder_accounting'])
    assert acc[live] == {'received': 20, 'announced': 25, 'lost_reported': 0}
    assert acc[latched] == {'received': 20, 'announced': 20, 'lost_reported': 0}
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in meta['topics_with_message_count']}
    assert qos[live][0]['durability'] == 'volatile'
    assert qos[live][0]['reliability'] == 'reliable'
    assert qos['/rel/tl'][0]['durability'] == 'transient_local'   # DDS gives no depth


def test_player_replays_the_recorded_durability(tmp_path):
    """A transient-local topic recorded from its publisher is replayed transient-local."""
    from rclpy.context import Context
    from rclpy.qos import DurabilityPolicy

    from lsmetro_ros.io import messages as M
    from lsmetro_ros.nodes.player import PlayerNode

    ts = B.typestore()
    with B.BagWriter(tmp_path / 'b') as w:
        w.add_topic('/rel/tl', M.BOOL, offered_qos=[B.qos_profile_dict(
            history='keep_last', depth=1000, reliability='reliable',
            durability='transient_local')])
        w.add_topic('/rel/vol', M.BOOL)
        for topic in ('/rel/tl', '/rel/vol'):
            w.write_raw(topic, 1, bytes(ts.serialize_cdr(ts.types[M.BOOL](data=True), M.BOOL)))
    from rclpy.parameter import Parameter

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = PlayerNode(context=ctx, parameter_overrides=[
            Parameter('bag', value=str(tmp_path / 'b')),
            Parameter('start_delay', value=0.0)])
        assert node.topic_qos('/rel/tl', 10).durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert node.topic_qos('/rel/vol', 10).durability == DurabilityPolicy.VOLATILE
        node.done.wait(10)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_recorder_output_exists_is_one_error_line(tmp_path):
    (tmp_path / 'rec').mkdir()
    proc = _recorder(tmp_path / 'rec')
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith('error: recorder: '), err
    assert str(tmp_path / 'rec') in lines[0] and 'exists' in lines[0]


def test_sim_instrument_announces_its_counts_when_its_plan_is_done():
    """The last announcement comes with the last event, not a diagnostics period later."""
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from lsmetro_ros.io import messages as M
    from lsmetro_ros.nodes import _common as C

    class Cell:
        def events(self, instrument):
            return [(1_000, '/robot/moving', {'data': True}),
                    (2_000, '/robot/moving', {'data': False})]

    class Fake(C.SimInstrumentNode):
        instrument, cell_instruments = 'fake', ('fake',)

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = Fake('rel_fake_instrument', cell=Cell(), context=ctx, parameter_overrides=[
            Parameter('diagnostics_period', value=100.0)])
        sent = []
        node.diag.publish = lambda stamp_ns=None: sent.append(dict(node.diag.counters))
        for t in (1_500, 2_500, 3_500):
            node._on_clock(Clock(clock=M.ns_to_stamp(t)))
        assert sent == [{'published': 1, 'published /robot/moving': 1},
                        {'published': 2, 'published /robot/moving': 2}]
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
