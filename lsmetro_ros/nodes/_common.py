"""Shared helpers of the lsmetro_ros nodes: QoS profiles, parameters, sim time, diagnostics.

Small and stable on purpose; every node imports it::

    from lsmetro_ros.nodes import _common as C

    class MyNode(Node):
        def __init__(self, **kw):
            super().__init__('my_node', **kw)
            C.use_sim_time_by_default(self)
            p = C.declare_params(self, {
                'rate_hz': C.Param(10.0, 'publication rate (Hz)', '(0, 1000]'),
                'frame_id': C.Param('world', 'frame of the output', read_only=True)})
            self.pub = self.create_publisher(PointCloud2, '/x', C.qos_measurements())
            self.diag = C.Diagnostics(self, 'my_node')

    def main(args=None) -> int:
        return C.run_node(MyNode, args)     # the exit code: 1 after one error: line

    if __name__ == '__main__':
        raise SystemExit(main())
"""
from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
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


@dataclass(frozen=True)
class Param:
    """What a parameter means: its default (which gives its ROS type), a description, and
    what values it takes.

    ``range``: the bounds of a number in interval notation, ``'[0, 3600]'`` or
    ``'(0, 600]'`` (a round bracket excludes its bound).  ``choices``: the allowed values
    of a string.  ``check``: ``(predicate, 'what it asks')`` for anything else.
    ``read_only``: the node reads it once, at start; a change while it runs is refused.
    """

    default: Any
    description: str = ''
    range: str = ''
    read_only: bool = False
    choices: tuple = ()
    check: tuple[Callable[[Any], bool], str] | None = None

    @property
    def bounds(self) -> tuple[float, float, bool, bool] | None:
        """``(low, high, low_open, high_open)`` of :attr:`range`, or None."""
        if not self.range:
            return None
        m = _INTERVAL.fullmatch(self.range.strip())
        if m is None:
            raise ValueError(f'range {self.range!r}: expected "[lo, hi]" or "(lo, hi]"')
        cast = int if isinstance(self.default, int) and not isinstance(self.default, bool) \
            else float
        return cast(m[2]), cast(m[3]), m[1] == '(', m[4] == ')'

    def constraints(self) -> str:
        """The constraints a range descriptor cannot express, as text (empty if none)."""
        out = []
        b = self.bounds
        if b is not None and isinstance(b[0], float) and (b[2] or b[3]):
            out.append(f'in {self.range}')
        if self.choices:
            out.append('one of ' + ', '.join(repr(c) for c in self.choices))
        if self.check is not None:
            out.append(self.check[1])
        return '; '.join(out)

    def descriptor(self) -> ParameterDescriptor:
        """The ROS ``ParameterDescriptor`` (range, read-only, description, constraints)."""
        d = ParameterDescriptor(description=self.description, read_only=self.read_only,
                                additional_constraints=self.constraints())
        b = self.bounds
        if b is not None:
            lo, hi, lo_open, hi_open = b
            if isinstance(lo, int):     # an open integer bound is the next integer
                d.integer_range = [IntegerRange(from_value=lo + lo_open,
                                                to_value=hi - hi_open, step=1)]
            else:
                d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi,
                                                             step=0.0)]
        return d

    def problem(self, value) -> str | None:
        """Why ``value`` is not valid (None when it is): what rclpy's range cannot say."""
        b = self.bounds
        if b is not None and isinstance(b[0], float):
            lo, hi, lo_open, hi_open = b
            if not (lo < value if lo_open else lo <= value) or \
                    not (value < hi if hi_open else value <= hi):
                return f'{_type_name(self.default)} in {self.range}'
        if self.choices and value not in self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.check is not None and not self.check[0](value):
            return self.check[1]
        return None


def _is_topic(name) -> bool:
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_topic_name import validate_topic_name

    try:
        return bool(validate_topic_name(name))
    except InvalidTopicNameException:
        return False


#: ``Param(check=...)`` of a topic name, and of a list of them (rclpy's name rules)
TOPIC = (_is_topic, 'a ROS topic name')
TOPICS = (lambda names: all(_is_topic(n) for n in names), 'ROS topic names')

_INTERVAL = re.compile(r'([\[(])\s*([-+0-9.eE]+)\s*,\s*([-+0-9.eE]+)\s*([\])])')


def declare_params(node: Node, specs: dict[str, Param | Any], *,
                   apply: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Declare every parameter of ``specs`` with its descriptor and return their values.

    The returned dict stays current: a change at run time is checked (type, range, choices,
    read-only), handed to ``apply(changes)`` (which may refuse it by raising
    :class:`~lsmetro_ros.errors.LsmetroError`: the set is then unsuccessful, with the error
    as its reason) and only then written into the dict; so a parameter the node reads from
    the dict when it uses it changes live, and one it reads once at start must be
    ``read_only``.  A value set at start (command line, params file) that is not valid
    raises :class:`~lsmetro_ros.errors.InputError` naming the parameter.

    A plain value instead of a :class:`Param` is declared without a description (the
    parameter test of the suite then fails).  An empty list needs a type:
    ``Param(Parameter.Type.STRING_ARRAY, ...)`` (ROS infers array types from an element).
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    from lsmetro_ros.errors import InputError

    specs = {k: v if isinstance(v, Param) else Param(v) for k, v in specs.items()}
    out = {}
    for name, spec in specs.items():
        try:
            node.declare_parameter(name, spec.default, spec.descriptor())
            value = node.get_parameter(name).value
        except ParameterUninitializedException:   # a typed default, not set: empty
            value = None
        except (InvalidParameterTypeException, InvalidParameterValueException):
            # only a value given at start can fail (the defaults are valid: a test checks)
            got = node._parameter_overrides[name].value
            expected = _type_name(spec.default) + (f' in {spec.range}' if spec.range else '')
            raise InputError(f'parameter {name}', expected, repr(got)) from None
        if value is not None and (why := spec.problem(value)) is not None:
            raise InputError(f'parameter {name}', why, repr(value))
        out[name] = [] if value is None and isinstance(spec.default, Parameter.Type) else value

    def on_set(params) -> SetParametersResult:
        from lsmetro_ros.errors import LsmetroError

        changes = {}
        for p in params:
            if p.name in specs:
                why = specs[p.name].problem(p.value)
                if why is not None:
                    return SetParametersResult(
                        successful=False,
                        reason=f'parameter {p.name}: expected {why}, got {p.value!r}')
                changes[p.name] = p.value
        if changes and apply is not None:
            try:
                apply(changes)
            except LsmetroError as e:
                return SetParametersResult(successful=False, reason=str(e))
        out.update(changes)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return out


def _type_name(default) -> str:
    t = default if isinstance(default, Parameter.Type) \
        else Parameter.Type.from_parameter_value(default)
    T = Parameter.Type
    return {T.BOOL: 'a bool', T.INTEGER: 'an integer', T.DOUBLE: 'a float',
            T.STRING: 'a string'}.get(t, 'a ' + t.name.lower().replace('_', ' '))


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

#: the parameters of every simulated instrument (:class:`SimInstrumentNode`)
SIM_INSTRUMENT_PARAMS = {
    'scenario': Param('rlshs-field', 'built-in scenario name (config/scenarios/) or path of a '
                      'scenario YAML', read_only=True),
    'seed': Param(0, 'simulation seed: the same seed gives the same measured values',
                  '[0, 4294967295]', read_only=True),
    'end_time': Param(0.0, 'publish only the events up to this sim time (s); 0 = the whole '
                      'plan', '[0, 1e9]', read_only=True),
    'depth': Param(MEASUREMENT_DEPTH, 'publisher queue depth (reliable, transient-local)',
                   '[1, 1000000]', read_only=True),
    'diagnostics_period': Param(1.0, 'period of the /diagnostics status (sim s); 0 = none',
                                '[0, 3600]', read_only=True),
}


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
    Parameters: :data:`SIM_INSTRUMENT_PARAMS`.  Subclasses set ``instrument`` (the node's
    name for diagnostics), ``cell_instruments`` (the ``cell.events(instrument=...)`` names it
    publishes) and may add parameters (``extra_params``), options of the Cell
    (:meth:`cell_options`) and override :meth:`transform` (e.g. decimation).
    """

    instrument = ''
    cell_instruments: tuple[str, ...] = ()
    extra_params: ClassVar[dict[str, Param]] = {}

    @classmethod
    def param_specs(cls) -> dict[str, Param]:
        """The parameters of this instrument node."""
        return {**SIM_INSTRUMENT_PARAMS, **cls.extra_params}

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
        self.params = declare_params(self, self.param_specs())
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

    module = node_cls.__module__
    if module == '__main__':       # python -m lsmetro_ros.nodes.<name>
        module = getattr(sys.modules['__main__'].__spec__, 'name', module)
    name = module.rsplit('.', 1)[-1]
    from lsmetro_ros.nodes import _dds

    _dds.prepare(name)      # transport profile, security, allocator: before rclpy.init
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
