"""``recorder``: records topics to a rosbag2 directory with MCAP storage (real CDR bytes).

Subscribes raw (the serialised CDR of each message is written as received) to every topic
it discovers, or to the listed ones.  On Ctrl-C or SIGTERM it first takes what DDS still
holds for it, then closes the bag (MCAP summary, metadata.yaml), so nothing received is
lost.  The subscription's durability follows the
publishers' (transient-local publishers give a late recorder their backlog).

Parameters (config/params/recorder.yaml):

* ``output`` (str, ``'bag'``): bag directory to create (must not exist).
* ``topics`` (str[], all): topics to record; empty records every topic discovered.
* ``exclude`` (str[], ``['/rosout', '/parameter_events']``): topics never recorded.
* ``timestamp`` (str, ``'header'``): bag timestamp of a message: ``'header'`` uses its
  ``header.stamp`` (``/clock``: its clock value), falling back to the receive time for
  headerless types (``/robot/moving``, ``/scanner/info``); ``'receive'`` always uses the
  receive time (node clock, sim time).  The receive time lags the publication by whatever
  the executor has queued; ``lsmetro simulate``, which knows every publication time from
  the event plan, gives them to the recorder (:meth:`RecorderNode.plan_stamps`), so its
  bags hold the publication time for headerless topics too.
* ``compression`` (str, ``'zstd'``): MCAP chunk compression, ``'zstd'`` or ``'none'``.
* ``depth`` (int, 1000): subscription queue depth.
* ``discovery_period`` (float, 0.5 s wall): how often new topics are looked for.

``/diagnostics``: the count per topic and, when the middleware reports lost messages
(a subscriber that fell more than ``depth`` behind), ``lost <topic>`` counters and level WARN.
"""
from __future__ import annotations

import struct
from collections import deque

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy

from lsmetro_ros.errors import LsmetroError
from lsmetro_ros.io.messages import message_class
from lsmetro_ros.nodes import _common as C

_NS = 1_000_000_000


PARAMS = {
    'output': C.Param('bag', 'bag directory to create (must not exist)', read_only=True),
    'topics': C.Param(Parameter.Type.STRING_ARRAY, 'topics to record; empty = every topic '
                      'discovered', read_only=True),
    'exclude': C.Param(['/rosout', '/parameter_events'], 'topics never recorded',
                       read_only=True),
    'timestamp': C.Param('header', "bag time of a message: 'header' = its header.stamp "
                         "(receive time for headerless types), 'receive' = the receive time",
                         read_only=True, choices=('header', 'receive')),
    'depth': C.Param(1000, 'subscription queue depth', '[1, 1000000]', read_only=True),
    'discovery_period': C.Param(0.5, 'how often new topics are looked for (wall s)',
                                '[0.01, 3600]', read_only=True),
    'compression': C.Param('zstd', 'MCAP chunk compression', read_only=True,
                           choices=('zstd', 'none')),
}


class RecorderNode(Node):
    """Raw subscriptions -> :class:`lsmetro_ros.io.bag.BagWriter`."""

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        from lsmetro_ros.io.bag import BagWriter, typestore

        C.use_sim_time_by_default(self)
        p = C.declare_params(self, PARAMS)
        self.wanted = set(p['topics'] or [])
        self.exclude = set(p['exclude'] or [])
        self.use_header = p['timestamp'] == 'header'
        self.depth = int(p['depth'])
        self._ts = typestore()
        self.writer = BagWriter(p['output'], compression=p['compression']).open()
        self.output = self.writer.path
        self._subs: dict[str, object] = {}
        self._stamped: dict[str, bool] = {}
        #: per headerless topic, the stamps its messages were published for, in order
        #: (:meth:`plan_stamps`; ``lsmetro simulate`` knows them from the event plan)
        self._planned: dict[str, deque] = {}
        self.diag = C.Diagnostics(self, 'recorder')
        self.diag.values['output'] = str(self.output)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(float(p['discovery_period']), self.discover, clock=steady)
        self.create_timer(1.0, self._publish_diag, clock=steady)
        self.discover()
        self.get_logger().info(f'recording to {self.output}')

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return dict(self.writer.counts)

    def discover(self) -> None:
        """Subscribe to the topics that appeared since the last call."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self.exclude:
                continue
            if self.wanted and topic not in self.wanted:
                continue
            msgtype = types[0]
            if msgtype not in self._ts.fielddefs:
                self.diag.count('skipped_unknown_type')
                self.get_logger().warning(f'{topic}: type {msgtype} unknown, not recorded')
                self._subs[topic] = None
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            if not pubs:
                continue
            transient = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                            for i in pubs)
            self.writer.add_topic(topic, msgtype)
            self._stamped[topic] = self.use_header and _starts_with_stamp(self._ts, msgtype)
            self._subs[topic] = self.create_subscription(
                message_class(msgtype), topic, self._callback(topic),
                C.qos_subscriber(self.depth, transient_local=transient), raw=True,
                event_callbacks=SubscriptionEventCallbacks(message_lost=self._lost(topic)))
            self.get_logger().info(f'recording {topic} [{msgtype}]')

    def _lost(self, topic: str):
        def cb(info) -> None:
            n = int(info.total_count_change)
            self.diag.count(f'lost {topic}', n)
            self.diag.set(C.Diagnostics.WARN, f'messages lost on {topic}')
            self.get_logger().warning(f'{topic}: {n} message(s) lost by the middleware '
                                      f'({info.total_count} in all)')

        return cb

    def _callback(self, topic: str):
        stamped = self._stamped[topic]

        def cb(data: bytes) -> None:
            if stamped and len(data) >= 12:
                fmt = '<iI' if data[1] == 1 else '>iI'   # CDR_LE / CDR_BE encapsulation
                sec, nsec = struct.unpack_from(fmt, data, 4)
                t_ns = sec * _NS + nsec
            elif self._planned.get(topic):
                t_ns = self._planned[topic].popleft()
            else:
                t_ns = self.get_clock().now().nanoseconds
            self.writer.write_raw(topic, t_ns, data)

        return cb

    def plan_stamps(self, topic: str, stamps) -> None:
        """Give the bag time of each coming message of a headerless ``topic`` (its
        publication time, in order; reliable DDS keeps one writer's order): instead of the
        receive time, which lags the publication by the executor's backlog.  Messages past
        the plan fall back to the receive time."""
        self._planned[topic] = deque(int(t) for t in stamps)

    @property
    def lost(self) -> dict[str, int]:
        """Messages the middleware reported lost, per topic (message_lost events)."""
        return {k[5:]: v for k, v in self.diag.counters.items() if k.startswith('lost ')}

    def _publish_diag(self) -> None:
        self.diag.values.update({f'count {t}': n for t, n in self.writer.counts.items()})
        if not self.lost:
            self.diag.set(C.Diagnostics.OK, f'{sum(self.writer.counts.values())} messages')
        self.diag.publish()

    def drain(self, *, quiet_s: float = 0.3, max_s: float = 3.0) -> int:
        """Take what is still queued (until nothing arrives for ``quiet_s``); returns how
        many messages that was."""
        import time

        before = sum(self.writer.counts.values())
        t0 = last = time.monotonic()
        n = before
        while time.monotonic() - last < quiet_s and time.monotonic() - t0 < max_s:
            rclpy.spin_once(self, timeout_sec=0.05)
            m = sum(self.writer.counts.values())
            if m != n:
                n, last = m, time.monotonic()
        return n - before

    def close(self) -> None:
        """Close the bag (summary + metadata.yaml); idempotent."""
        self.writer.close()

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def _starts_with_stamp(ts, msgtype: str) -> bool:
    """True when the CDR of ``msgtype`` starts with a Header or a Time (sec, nanosec)."""
    fields = ts.fielddefs[msgtype][1]
    if not fields:
        return False
    node_kind, ref = fields[0][1]
    return int(node_kind) == 2 and ref in ('std_msgs/msg/Header', 'builtin_interfaces/msg/Time')


def main(args=None) -> int:
    """Spin until SIGINT/SIGTERM, then drain what DDS still holds for us and close the bag;
    returns the exit code (1, after one ``error:`` line, when the recorder cannot start).

    rclpy's own signal handlers are off here: on a signal the context would be shut down at
    once and the messages still queued for the recorder would be lost.
    """
    import signal
    import sys

    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = []

    def on_signal(signum, frame):
        stop.append(signum)

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        try:
            node = RecorderNode()
        except LsmetroError as e:
            print(f'error: recorder: {e}', file=sys.stderr)
            return 1
        while not stop and node.context.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
        drained = node.drain()
        if drained:
            node.get_logger().info(f'drained {drained} queued messages after the signal')
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        if node is not None:
            node.close()
            n = sum(node.counts.values())
            print(f'recorder: wrote {n} messages to {node.output}', flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
