"""Shared helpers of the lsmetro_ros nodes: QoS profiles, parameters, sim time, diagnostics.

Small and stable on purpose; every node imports it::

    from lsmetro_ros.nodes import _common as C

    class MyNode(Node):
        def __init__(self, **kw):
            super().__init__('my_node', **kw)
            C.use_sim_time_by_default(self)
            p = C.declare_params(self, {'rate_hz': 10.0, 'frame_id': 'world'})
            self.pub = self.create_publisher(PointCloud2, '/x', C.qos_measurements())
            self.diag = C.Diagnostics(self, 'my_node')

    def main(args=None):
        rclpy.init(args=args)
        node = None
        try:
            node = MyNode()
            C.spin_until_shutdown(node)
        finally:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
"""
from __future__ import annotations

from typing import Any

import rclpy
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Depth of the measurement topics' queues (reliable, kept for late joiners).
MEASUREMENT_DEPTH = 1000


def qos_measurements(depth: int = MEASUREMENT_DEPTH) -> QoSProfile:
    """Reliable, transient-local, keep-last ``depth``: no measurement is dropped by DDS while
    a subscriber keeps up within ``depth`` messages, and a late subscriber gets the backlog.

    A subscriber with this profile needs a transient-local publisher; subscribe with
    :func:`qos_subscriber` to accept any reliable publisher.
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def qos_subscriber(depth: int = MEASUREMENT_DEPTH, *, transient_local: bool = False
                   ) -> QoSProfile:
    """Reliable keep-last ``depth`` subscriber profile (volatile unless ``transient_local``)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                                  else DurabilityPolicy.VOLATILE))


def qos_clock(depth: int = 100) -> QoSProfile:
    """``/clock``: reliable, volatile, keep-last ``depth`` (rclpy's own time source subscribes
    best-effort depth 1, which is compatible)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def qos_diagnostics() -> QoSProfile:
    """``/diagnostics``: reliable, volatile, depth 100."""
    return qos_clock(100)


def use_sim_time_by_default(node: Node) -> bool:
    """Turn ``use_sim_time`` on unless it was set on the command line or in a params file.

    Returns the value in force.
    """
    overrides = getattr(node, '_parameter_overrides', {})
    if 'use_sim_time' not in overrides:
        node.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])
    return bool(node.get_parameter('use_sim_time').value)


def declare_params(node: Node, defaults: dict[str, Any]) -> dict[str, Any]:
    """Declare every parameter with its default (type from the default) and return the values.

    A list default must be non-empty (ROS infers the array type from it); use
    :class:`rclpy.Parameter.Type` values for empty arrays:
    ``{'topics': Parameter.Type.STRING_ARRAY}``.
    """
    out = {}
    for name, default in defaults.items():
        node.declare_parameter(name, default)
        try:
            value = node.get_parameter(name).value
        except ParameterUninitializedException:   # a typed default, not set: empty
            value = None
        out[name] = [] if value is None and isinstance(default, Parameter.Type) else value
    return out


class Diagnostics:
    """Publishes one ``diagnostic_msgs/DiagnosticStatus`` of the node on ``/diagnostics``.

    ``counters`` (name -> int, e.g. ``published``, ``dropped_<reason>``) and ``values`` go
    into the status' key/values; :meth:`publish` sends it (call it from a timer or tick).
    """

    OK, WARN, ERROR, STALE = 0, 1, 2, 3

    def __init__(self, node: Node, name: str, *, hardware_id: str = ''):
        from diagnostic_msgs.msg import DiagnosticArray

        self.node, self.name, self.hardware_id = node, name, hardware_id
        self.counters: dict[str, int] = {}
        self.values: dict[str, Any] = {}
        self.level, self.message = self.OK, 'starting'
        self._pub = node.create_publisher(DiagnosticArray, '/diagnostics', qos_diagnostics())

    def count(self, key: str, n: int = 1) -> None:
        """Add ``n`` to counter ``key``."""
        self.counters[key] = self.counters.get(key, 0) + int(n)

    def published(self, topic: str, n: int = 1) -> None:
        """Count ``n`` messages published on ``topic`` (counters ``published`` and
        ``published <topic>``): the convention by which a recorder checks, per topic, that
        it received everything a publisher sent (nodes/recorder.py)."""
        self.count('published', n)
        self.count(f'published {topic}', n)

    def set(self, level: int, message: str) -> None:
        """Set the level (OK, WARN, ERROR, STALE) and message of the next status."""
        self.level, self.message = int(level), str(message)

    def publish(self, stamp_ns: int | None = None) -> None:
        """Publish the current status (stamped with the node clock unless ``stamp_ns``)."""
        from lsmetro_ros.io.messages import diagnostics_to_msg

        if stamp_ns is None:
            stamp_ns = self.node.get_clock().now().nanoseconds
        values = {**{k: v for k, v in sorted(self.values.items())},
                  **{k: v for k, v in sorted(self.counters.items())}}
        self._pub.publish(diagnostics_to_msg(
            [{'name': f'{self.node.get_name()}: {self.name}', 'level': self.level,
              'message': self.message, 'hardware_id': self.hardware_id, 'values': values}],
            stamp_ns=max(0, int(stamp_ns))))


def spin_until_shutdown(node: Node, executor=None) -> None:
    """Spin until Ctrl-C / SIGTERM / context shutdown; returns normally in all those cases."""
    try:
        if executor is None:
            rclpy.spin(node)
        else:
            executor.add_node(node)
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # rclpy may fail a take while the signal handler shuts the context down
        if node.context.ok():
            raise


# --- simulated instruments ----------------------------------------------------------------

_CELLS: dict = {}


def sim_cell(scenario: str, seed: int, **cell_options):
    """The seeded ``sim.cell.Cell`` of ``scenario`` (built once per process and options and
    shared, so that composed nodes see one cell).  ``cell_options`` with value None are not
    passed (the instrument files' defaults hold)."""
    opts = {k: v for k, v in cell_options.items() if v is not None}
    key = (str(scenario), int(seed), tuple(sorted(opts.items())))
    if key not in _CELLS:
        from lsmetro_ros.sim.cell import Cell
        from lsmetro_ros.sim.scenario import load_scenario

        _CELLS[key] = Cell(load_scenario(scenario), seed=int(seed), **opts)
    return _CELLS[key]


class SimInstrumentNode(Node):
    """Base of the simulated instrument nodes: publishes ``cell.events(instrument=...)``.

    Each event ``(t_ns, topic, payload)`` is published once ``/clock`` reaches ``t_ns``, with
    ``header.stamp = t_ns``; the same seed gives the same messages whatever DDS timing does.
    Common parameters: ``scenario`` (str), ``seed`` (int), ``end_time`` (float s, 0 = whole
    plan: later events are not published), ``depth`` (int, queue depth),
    ``diagnostics_period`` (float, sim s).  Subclasses set ``instrument`` (the node's name
    for diagnostics), ``cell_instruments`` (the ``cell.events(instrument=...)`` names it
    publishes) and may add parameters (``extra_params``), options of the Cell
    (:meth:`cell_options`) and override :meth:`transform` (e.g. decimation).
    """

    instrument = ''
    cell_instruments: tuple[str, ...] = ()
    extra_params: dict[str, Any] = {}

    def cell_options(self) -> dict[str, Any]:
        """Keyword options of ``Cell(...)`` taken from this node's parameters."""
        return {}

    def selected_instruments(self) -> tuple[str, ...]:
        """The ``cell.events`` instruments published (default ``cell_instruments``)."""
        return self.cell_instruments

    def __init__(self, node_name: str, *, cell=None, **kwargs):
        super().__init__(node_name, **kwargs)
        from rosgraph_msgs.msg import Clock as ClockMsg

        from lsmetro_ros.io import messages as M

        self._M = M
        use_sim_time_by_default(self)
        self.params = declare_params(self, {
            'scenario': 'rlshs-field', 'seed': 0, 'end_time': 0.0, 'depth': MEASUREMENT_DEPTH,
            'diagnostics_period': 1.0, **self.extra_params})
        self.cell = cell if cell is not None else sim_cell(
            self.params['scenario'], self.params['seed'], **self.cell_options())
        end_ns = int(round(self.params['end_time'] * 1e9)) if self.params['end_time'] > 0 \
            else None
        events = [e for name in self.selected_instruments()
                  for e in self.cell.events(instrument=name)]
        events.sort(key=lambda e: e[0])  # stable: each instrument's order is kept
        self.events = [(int(t), topic, payload) for t, topic, payload in events
                       if end_ns is None or t <= end_ns]
        self.msgtypes: dict[str, str] = {}
        for _, topic, payload in self.events:
            if topic not in self.msgtypes:
                self.msgtypes[topic] = M.infer_msgtype(topic, payload)
        self.pubs = {topic: self.create_publisher(M.message_class(t), topic,
                                                  qos_measurements(self.params['depth']))
                     for topic, t in self.msgtypes.items()}
        self.next_event = 0
        self.diag = Diagnostics(self, f'simulated {self.instrument}')
        self.diag.values.update({'scenario': self.params['scenario'],
                                 'seed': self.params['seed'], 'events': len(self.events)})
        self._diag_period_ns = int(self.params['diagnostics_period'] * 1e9)
        self._next_diag_ns = 0
        self.create_subscription(ClockMsg, '/clock', self._on_clock, qos_clock(1000))
        self.get_logger().info(f'{len(self.events)} events on {sorted(self.pubs)}')

    def expected_counts(self) -> dict[str, int]:
        """Messages per topic this node publishes in all."""
        out: dict[str, int] = {}
        for _, topic, _ in self.events:
            out[topic] = out.get(topic, 0) + 1
        return out

    @property
    def last_event_ns(self) -> int:
        """Stamp of the last event (0 without events)."""
        return self.events[-1][0] if self.events else 0

    def transform(self, topic: str, payload):
        """Hook: the payload actually published (default: unchanged)."""
        return payload

    def _on_clock(self, msg) -> None:
        now_ns = self._M.stamp_to_ns(msg.clock)
        while self.next_event < len(self.events) and self.events[self.next_event][0] <= now_ns:
            t_ns, topic, payload = self.events[self.next_event]
            out = self._M.payload_to_msg(self.msgtypes[topic], self.transform(topic, payload),
                                         stamp_ns=t_ns)
            self.pubs[topic].publish(out)
            self.diag.published(topic)
            self.next_event += 1
        # the plan's end is announced at once: a recorder checks its counts against it
        plan_done = self.next_event == len(self.events) and not getattr(
            self, '_plan_done_announced', False)
        if plan_done or (self._diag_period_ns > 0 and now_ns >= self._next_diag_ns):
            self._plan_done_announced = self.next_event == len(self.events)
            if self._diag_period_ns > 0:
                self._next_diag_ns = (now_ns // self._diag_period_ns + 1) * self._diag_period_ns
            left = len(self.events) - self.next_event
            self.diag.set(Diagnostics.OK, f'{left} events to come' if left else 'plan done')
            self.diag.publish(stamp_ns=now_ns)


#: seconds the DDS teardown of a stopping node may take before the process exits anyway
TEARDOWN_TIMEOUT_S = 5.0


def run_node(node_cls, args=None) -> int:
    """``main`` of a node: init, construct, spin until shutdown, destroy, shutdown.

    A node that refuses to start (an :class:`~lsmetro_ros.errors.LsmetroError` from its
    constructor: a bad parameter, a missing or invalid file) prints one ``error: ...`` line
    and gives exit code 1, as ``ros2 run`` users expect; returns the exit code.  A signal that
    arrives while the node is still being built stops it cleanly (exit 0, no traceback).
    A node's own closing work (``close()``: the recorder's bag) runs first and in full; the
    DDS teardown after it gets :data:`TEARDOWN_TIMEOUT_S`, after which the process exits
    with a warning rather than hang a launch or a test (rare Fast DDS teardown hangs).
    """
    import sys

    from lsmetro_ros.errors import LsmetroError

    name = node_cls.__module__.rsplit('.', 1)[-1]
    rclpy.init(args=args)
    node = executor = None
    code = 0
    try:
        # the executor first, in the instant after init: a signal that shut the context
        # down while rclpy.spin was building its executor left one without its SIGINT guard
        # condition, whose __del__ then printed a traceback
        from lsmetro_ros.nodes._serialized import serialized_take_executor

        executor = serialized_take_executor()     # rclpy's, plus in-place raw takes
        node = node_cls()
        spin_until_shutdown(node, executor)
    except LsmetroError as e:
        if node is not None:
            raise
        print(f'error: {name}: {e}', file=sys.stderr)
        code = 1
    except KeyboardInterrupt:   # Ctrl-C while the node was still being built
        pass
    except Exception:
        # SIGINT/SIGTERM shut the context down under a constructor still creating entities
        if node is not None or rclpy.ok():
            raise
    finally:
        _teardown(node, name, code, executor)
    return code


def _teardown(node, name: str, code: int, executor=None) -> None:
    import os
    import sys
    import threading

    if node is not None and callable(getattr(node, 'close', None)):
        node.close()

    def hard_exit():
        print(f'warning: {name}: DDS teardown took over {TEARDOWN_TIMEOUT_S:g} s; exiting',
              file=sys.stderr, flush=True)
        os._exit(code)

    watchdog = threading.Timer(TEARDOWN_TIMEOUT_S, hard_exit)
    watchdog.daemon = True
    watchdog.start()
    try:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    finally:
        watchdog.cancel()
