"""``recorder``: records topics to a rosbag2 directory with MCAP storage (real CDR bytes).

Subscribes raw (the serialised CDR of each message is written as received) to every topic
it discovers, or to the listed ones.  The bag survives a crash: chunks are closed and written
as they fill or age and fsynced at the same cadence, so that a SIGKILL, an OOM kill or a power
cut loses at most the last ``flush_period_s`` of messages (io/bag.py, docs/bags.md).  On
Ctrl-C or SIGTERM it first takes what DDS still holds for it (until every topic has what its
publishers announced, or nothing comes), then closes the bag (MCAP summary, metadata.yaml).
The subscription's durability and reliability follow the publishers' (transient-local
publishers give a late recorder their backlog); the publishers' offered QoS goes into
metadata.yaml (rosbag2's ``offered_qos_profiles``), so that a replay offers the same.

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
* ``depth`` (int, 10000): subscription queue depth, ten times the publishers' (a late
  transient-local publisher hands over its whole backlog at once, on top of live traffic).
* ``discovery_period`` (float, 0.5 s wall): how often new topics are looked for.
* ``flush_period_s`` (float, 1.0 s wall): at most this much of the recording is lost when
  the recorder dies without closing the bag.
* ``drain_timeout_s`` (float, 10.0 s wall): how long the drain after a signal waits for
  messages that the publishers announced and the recorder has not received.

Accounting: publishers that announce ``published <topic>`` counters on ``/diagnostics``
(:meth:`lsmetro_ros.nodes._common.Diagnostics.published`) are checked at close: per topic,
what the recorder received against what they announced; a shortfall, and any loss the
middleware reported, is one ``warning: recorder: ...`` line per topic and goes into
metadata.yaml (``custom_data`` ``lsmetro.recorder_accounting``, JSON).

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
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from lsmetro_ros.errors import LsmetroError
from lsmetro_ros.io.messages import message_class
from lsmetro_ros.nodes import _common as C

_NS = 1_000_000_000


PARAMS = {
    'output': C.Param('bag', 'bag directory to create (must not exist)', read_only=True),
    'topics': C.Param(Parameter.Type.STRING_ARRAY, 'topics to record; empty = every topic '
                      'discovered', read_only=True, check=C.TOPICS),
    'exclude': C.Param(['/rosout', '/parameter_events'], 'topics never recorded',
                       read_only=True, check=C.TOPICS),
    'timestamp': C.Param('header', "bag time of a message: 'header' = its header.stamp "
                         "(receive time for headerless types), 'receive' = the receive time",
                         read_only=True, choices=('header', 'receive')),
    'depth': C.Param(10 * C.MEASUREMENT_DEPTH, 'subscription queue depth (deeper than the '
                     "publishers' keep-last backlog, so a late flush fits)", '[1, 1000000]',
                     read_only=True),
    'discovery_period': C.Param(0.5, 'how often new topics are looked for (wall s)',
                                '[0.01, 3600]', read_only=True),
    'compression': C.Param('zstd', 'MCAP chunk compression', read_only=True,
                           choices=('zstd', 'none')),
    'flush_period_s': C.Param(1.0, 'at most this much of the recording (wall s) is lost when '
                              'the recorder is killed', '[0.01, 3600]', read_only=True),
    'drain_timeout_s': C.Param(10.0, 'how long the drain after a signal waits for the '
                               'publishers (wall s)', '[0, 3600]', read_only=True),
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
        self.drain_timeout_s = float(p['drain_timeout_s'])
        self.writer = BagWriter(p['output'], compression=p['compression'],
                                flush_period_s=float(p['flush_period_s'])).open()
        self.output = self.writer.path
        #: (publisher's diagnostics status name, topic) -> the highest count it announced
        self.announced: dict[tuple[str, str], int] = {}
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
        self.create_timer(self.writer.timer_period_s, lambda: self.writer.flush_due(),
                          clock=steady)
        from diagnostic_msgs.msg import DiagnosticArray

        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                 C.qos_subscriber(1000))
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
            qos = C.qos_subscriber(self.depth, transient_local=transient)
            if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in pubs):
                qos.reliability = ReliabilityPolicy.BEST_EFFORT   # else never matched
            self.writer.add_topic(topic, msgtype,
                                  offered_qos=[qos_profile_dict(i.qos_profile) for i in pubs])
            self._stamped[topic] = self.use_header and _starts_with_stamp(self._ts, msgtype)
            self._subs[topic] = self.create_subscription(
                message_class(msgtype), topic, self._callback(topic), qos, raw=True,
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

    def _on_diagnostics(self, msg) -> None:
        for st in msg.status:
            if st.name.startswith(f'{self.get_name()}:'):
                continue
            for kv in st.values:
                if kv.key.startswith('published /'):
                    try:
                        n = int(kv.value)
                    except ValueError:
                        continue
                    key = (st.name, kv.key[len('published '):])
                    self.announced[key] = max(n, self.announced.get(key, 0))

    def announced_counts(self) -> dict[str, int]:
        """Per topic, what its publishers announced on ``/diagnostics`` (summed over them)."""
        out: dict[str, int] = {}
        for (_name, topic), n in self.announced.items():
            out[topic] = out.get(topic, 0) + n
        return out

    def shortfall(self) -> dict[str, int]:
        """Per recorded topic, announced minus received, where that is > 0."""
        got = self.writer.counts
        return {t: n - got.get(t, 0) for t, n in self.announced_counts().items()
                if t in got and n > got.get(t, 0)}

    def accounting(self) -> dict[str, dict[str, int | None]]:
        """Per recorded topic: ``received``, ``announced`` (None: no publisher announces
        it) and ``lost_reported`` (by the middleware's message-lost events)."""
        ann, lost = self.announced_counts(), self.lost
        return {t: {'received': n, 'announced': ann.get(t), 'lost_reported': lost.get(t, 0)}
                for t, n in sorted(self.writer.counts.items())}

    def report_gaps(self) -> list[str]:
        """The warning lines of the topics with a gap (also logged); [] when none."""
        lines = []
        for t, a in self.accounting().items():
            miss = (a['announced'] or 0) - a['received']
            if miss > 0 or a['lost_reported']:
                parts = []
                if miss > 0:
                    parts.append(f'received {a["received"]} of the {a["announced"]} messages '
                                 f'its publishers announced on /diagnostics ({miss} missing)')
                if a['lost_reported']:
                    parts.append(f'{a["lost_reported"]} reported lost by the middleware')
                lines.append(f'recorder: {t}: ' + '; '.join(parts))
        return lines

    def _publish_diag(self) -> None:
        self.diag.values.update({f'count {t}': n for t, n in self.writer.counts.items()})
        if not self.lost:
            self.diag.set(C.Diagnostics.OK, f'{sum(self.writer.counts.values())} messages')
        self.diag.publish()

    def drain(self, *, quiet_s: float = 0.3, short_quiet_s: float = 2.0,
              max_s: float | None = None) -> int:
        """Take what is still queued: until nothing arrives for ``quiet_s`` and every topic
        has what its publishers announced, or nothing arrives for ``short_quiet_s`` although
        some topic is short, or ``max_s`` (``drain_timeout_s``) passed; returns how many
        messages that was."""
        import time

        max_s = self.drain_timeout_s if max_s is None else max_s
        before = sum(self.writer.counts.values())
        t0 = last = time.monotonic()
        n = before
        while time.monotonic() - t0 < max_s:
            quiet = time.monotonic() - last
            if quiet >= short_quiet_s or (quiet >= quiet_s and not self.shortfall()):
                break
            rclpy.spin_once(self, timeout_sec=0.05)
            m = sum(self.writer.counts.values())
            if m != n:
                n, last = m, time.monotonic()
        return n - before

    def close(self) -> list[str]:
        """Close the bag (summary + metadata.yaml, with the accounting); idempotent.  Returns
        the gap warnings (each also logged) the first time."""
        import json

        writer = getattr(self, 'writer', None)   # None: the constructor refused to start
        if writer is None or not writer._open:
            return []
        gaps = self.report_gaps()
        for line in gaps:
            self.get_logger().warning(line)
        self.writer.custom_data['lsmetro.recorder_accounting'] = json.dumps(
            self.accounting(), sort_keys=True)
        self.writer.close()
        return gaps

    def destroy_node(self):
        """Close the bag, then destroy the node."""
        self.close()
        return super().destroy_node()


def qos_profile_dict(profile) -> dict:
    """An rclpy QoSProfile in rosbag2's ``offered_qos_profiles`` form."""
    from lsmetro_ros.io.bag import qos_profile_dict as qd

    def ns(d):
        return int(getattr(d, 'nanoseconds', 0) or 0)

    return qd(history=profile.history.name.lower(), depth=int(profile.depth),
              reliability=profile.reliability.name.lower(),
              durability=profile.durability.name.lower(), deadline_ns=ns(profile.deadline),
              lifespan_ns=ns(profile.lifespan), liveliness=profile.liveliness.name.lower(),
              liveliness_lease_duration_ns=ns(profile.liveliness_lease_duration),
              avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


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
    once and the messages still queued for the recorder would be lost.  A recorder that
    cannot start (the output exists, a bad parameter) prints one ``error: recorder: ...``
    line and returns 1; the gaps found at close are ``warning: recorder: ...`` lines.
    """
    import signal
    import sys

    from rclpy.signals import SignalHandlerOptions

    from lsmetro_ros.nodes import _dds

    _dds.prepare('recorder')    # transport profile, security, allocator: before rclpy.init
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
            print(f'error: recorder: {e}', file=sys.stderr, flush=True)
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
            for line in node.close():
                print(f'warning: {line}', file=sys.stderr, flush=True)
            n = sum(node.counts.values())
            print(f'recorder: wrote {n} messages to {node.output}', flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
