"""``player``: replays a rosbag2 (MCAP) directory onto its topics with the recorded timing.

Every message is published as the serialised bytes the bag holds, on its own topic and
type, when ``(bag time - start) / rate`` of wall time has passed; ``/clock`` carries the bag
time (sim time), so that nodes with ``use_sim_time`` run from the bag exactly as from the
instruments.  A recorded ``/clock`` is not replayed (the player publishes its own).
Each topic is offered with the durability and reliability its publishers offered when it
was recorded (metadata.yaml's ``offered_qos_profiles``: a transient-local topic stays
transient-local, so late subscribers still get the backlog).  A damaged bag (cut, not
closed) is played up to the damage, with one warning saying what was recovered; a chunk
whose CRC fails stops the player with an error naming it.

Parameters:

* ``bag`` (str, required): the bag directory.
* ``rate`` (float, 1.0): playback speed factor (2.0: twice as fast as recorded).
* ``start_offset`` (float, 0.0 s): skip the first seconds of the bag (bag time).
* ``loop`` (bool, false): start over at the end (``/clock`` then runs on: each lap's
  ``header.stamp`` and ``/scanner/info`` ``stamp_ns`` are shifted by the bag's duration, so
  that time never goes backwards).
* ``topics`` (str[], all): replay only these topics.
* ``publish_clock`` (bool, true), ``clock_period`` (float, 0.01 s wall): ``/clock`` ticks
  between messages.
* ``start_delay`` (float, 1.0 s wall): wait for discovery before the first message.
* ``wait_for_subscribers`` (str[], none): topics that must have a subscriber first (up to
  ``wait_timeout``, 30 s).
* ``depth`` (int, 100): reliable queue depth (clouds: at most 10).
* ``exit_on_end`` (bool, true): shut down after the last message (unless ``loop``).

Example::

    player --ros-args -p bag:=out/insp_bag -p rate:=2.0
"""
from __future__ import annotations

import threading
import time

import rclpy
import rclpy.executors
from rclpy.node import Node
from rclpy.parameter import Parameter

from lsmetro_ros.nodes import _common as C
from lsmetro_ros.nodes._serialized import publish_serialized

_NS = 1_000_000_000


PARAMS = {
    'bag': C.Param('', 'the bag directory (required)', read_only=True),
    'rate': C.Param(1.0, 'playback speed factor (2.0: twice as fast as recorded)',
                    '(0, 1000]', read_only=True),
    'start_offset': C.Param(0.0, 'skip the first seconds of the bag (bag time, s)',
                            '[0, 1e9]', read_only=True),
    'loop': C.Param(False, 'start over at the end (each lap shifted by the bag duration)'),
    'topics': C.Param(Parameter.Type.STRING_ARRAY, 'replay only these topics; empty = all',
                      read_only=True, check=C.TOPICS),
    'publish_clock': C.Param(True, 'publish /clock (the bag time)', read_only=True),
    'clock_period': C.Param(0.01, '/clock ticks between messages (wall s); 0 = none',
                            '[0, 60]', read_only=True),
    'start_delay': C.Param(1.0, 'wait for discovery before the first message (wall s)',
                           '[0, 3600]', read_only=True),
    'wait_for_subscribers': C.Param(Parameter.Type.STRING_ARRAY, 'topics that must have a '
                                    'subscriber before the first message (up to '
                                    'wait_timeout)', read_only=True, check=C.TOPICS),
    'wait_timeout': C.Param(30.0, 'longest wait for wait_for_subscribers (wall s)',
                            '[0, 3600]', read_only=True),
    'depth': C.Param(100, 'reliable queue depth (clouds: at most 10)', '[1, 100000]',
                     read_only=True),
    'exit_on_end': C.Param(True, 'shut down after the last message (unless loop)'),
}


class PlayerNode(Node):
    """Publishes a bag's raw messages in recorded time, and ``/clock``."""

    def __init__(self, **kwargs):
        super().__init__('player', **kwargs)
        from lsmetro_ros.errors import FileFormatError
        from lsmetro_ros.io.bag import Bag

        p = self.p = C.declare_params(self, PARAMS)
        if not p['bag']:
            raise FileFormatError('<bag>', 'parameter bag is not set')
        # raises FileFormatError naming the bag; a damaged one warns once, here
        self.bag = Bag(p['bag'], on_warning=lambda line: self.get_logger().warning(line))
        self.info = {'topics': self.bag.topics, 'message_count': self.bag.message_count}
        self.wanted = set(p['topics'] or [])
        self.pubs = {}
        self.published = 0
        self.laps = 0
        self.done = threading.Event()
        self._clock_publisher = None
        if p['publish_clock']:
            from rosgraph_msgs.msg import Clock

            self._ClockMsg = Clock
            self._clock_publisher = self.create_publisher(Clock, '/clock', C.qos_clock(100))
        self._thread = threading.Thread(target=self._run, name='player', daemon=True)
        self._thread.start()

    def _publisher(self, topic: str, msgtype: str):
        from lsmetro_ros.io.messages import POINTCLOUD2, message_class

        pub = self.pubs.get(topic)
        if pub is None:
            depth = int(self.p['depth'])
            if msgtype == POINTCLOUD2:
                depth = min(depth, 10)
            pub = self.pubs[topic] = self.create_publisher(message_class(msgtype), topic,
                                                           self.topic_qos(topic, depth))
        return pub

    def topic_qos(self, topic: str, depth: int):
        """Reliable keep-last ``depth``, with the recorded publishers' durability
        (transient-local when they all were) and reliability (best effort when one was)."""
        from rclpy.qos import ReliabilityPolicy

        offered = self.bag.offered_qos(topic)
        qos = C.qos_subscriber(depth, transient_local=bool(offered) and all(
            q.get('durability') == 'transient_local' for q in offered))
        if any(q.get('reliability') == 'best_effort' for q in offered):
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        return qos

    def _publish_clock(self, t_ns: int) -> None:
        if self._clock_publisher is not None:
            from lsmetro_ros.io.messages import ns_to_stamp

            self._clock_publisher.publish(self._ClockMsg(clock=ns_to_stamp(max(0, t_ns))))

    def _messages(self):
        from lsmetro_ros.io.bag import read_raw

        topics = None if not self.wanted else sorted(self.wanted)
        for topic, msgtype, t_ns, data in read_raw(self.p['bag'], topics,
                                                   on_warning=lambda line: None):
            if topic == '/clock' and self._clock_publisher is not None:
                continue
            yield topic, msgtype, t_ns, data

    def _wait_for_discovery(self) -> None:
        # every publisher first, so that subscribers match before the first message
        for topic, t in self.info['topics'].items():
            if (not self.wanted or topic in self.wanted) and not (
                    topic == '/clock' and self._clock_publisher is not None):
                self._publisher(topic, t['type'])
        end = time.monotonic() + float(self.p['wait_timeout'])
        for topic in self.p['wait_for_subscribers'] or []:
            while rclpy.ok() and time.monotonic() < end and self.count_subscribers(topic) == 0:
                time.sleep(0.05)
        time.sleep(float(self.p['start_delay']))

    def _run(self) -> None:
        from lsmetro_ros.errors import LsmetroError

        try:
            self._wait_for_discovery()
            rate = float(self.p['rate'])
            offset_ns = int(float(self.p['start_offset']) * _NS)
            period = float(self.p['clock_period'])
            shift = 0
            while rclpy.ok():
                t_first = None
                wall0 = time.monotonic()
                last_clock = -1.0
                t_last = 0
                for topic, msgtype, t_ns, data in self._messages():
                    if t_first is None:
                        t_first = t_ns
                        bag_t0 = t_first + offset_ns
                    if t_ns < bag_t0:
                        continue
                    due = wall0 + (t_ns - bag_t0) / _NS / rate
                    while rclpy.ok():
                        now = time.monotonic()
                        if now >= due:
                            break
                        if period > 0 and now - last_clock >= period:
                            self._publish_clock(shift + bag_t0 + int((now - wall0) * rate * _NS))
                            last_clock = now
                        time.sleep(min(due - now, period if period > 0 else 0.01))
                    if not rclpy.ok():
                        return
                    self._publish_clock(shift + t_ns)
                    pub = self._publisher(topic, msgtype)
                    publish_serialized(pub, data if shift == 0 else _restamp(msgtype, data, shift))
                    self.published += 1
                    t_last = t_ns
                self.laps += 1
                if not self.p['loop'] or t_first is None:
                    break
                shift += t_last - (t_first + offset_ns) + int(period * _NS * rate) + 1
        except LsmetroError as e:
            self.get_logger().error(f'player: {e}')
        finally:
            self.get_logger().info(f'player: {self.published} messages published, '
                                   f'{self.laps} lap(s)')
            self.done.set()


def _restamp(msgtype: str, data: bytes, shift_ns: int) -> bytes:
    """The CDR bytes of a message with its time shifted: ``header.stamp`` (the first field
    of a stamped type), or the ``stamp_ns`` of a JSON ``std_msgs/String`` (``/scanner/info``)."""
    import json
    import struct

    from lsmetro_ros.io.bag import typestore

    ts = typestore()
    if msgtype == 'std_msgs/msg/String':
        msg = ts.deserialize_cdr(data, msgtype)
        try:
            d = json.loads(msg.data)
        except ValueError:
            return data
        if not isinstance(d, dict) or 'stamp_ns' not in d:
            return data
        d['stamp_ns'] = int(d['stamp_ns']) + shift_ns
        return bytes(ts.serialize_cdr(ts.types[msgtype](data=json.dumps(d, sort_keys=True)),
                                      msgtype))
    fields = ts.fielddefs.get(msgtype)
    if not fields or fields[1][0][0] != 'header':
        return data
    sec, nsec = struct.unpack_from('<iI', data, 4)
    t = sec * _NS + nsec + shift_ns
    out = bytearray(data)
    struct.pack_into('<iI', out, 4, t // _NS, t % _NS)
    return bytes(out)


def main(args=None) -> int:
    import sys

    from lsmetro_ros.errors import LsmetroError
    from lsmetro_ros.nodes import _dds

    _dds.prepare('player')
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = PlayerNode()
        except LsmetroError as e:
            print(f'error: player: {e}', file=sys.stderr)
            return 1
        exe = rclpy.executors.SingleThreadedExecutor()
        exe.add_node(node)
        try:
            while rclpy.ok() and not (node.done.is_set() and node.p['exit_on_end']):
                exe.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
            pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
