"""``sim_clock``: publishes ``/clock`` (rosgraph_msgs/Clock), faster than real time.

Sim time advances in ticks of ``period`` seconds from ``start_time``; the ticks that are due
at ``rate`` x wall time are published from a wall-clock timer (a slow host publishes the
same ticks, later), so the set of stamps is deterministic.  With ``end_time`` > 0 the clock
stops after the tick at ``end_time``.  Parameters (config/params/sim_clock.yaml):

* ``rate`` (float, 10.0): sim seconds per wall second; a change applies at once (sim time
  goes on from where it is at the new rate).
* ``period`` (float, 0.01 s): sim time between ticks.
* ``start_time`` (float, 0.0 s), ``end_time`` (float, 0.0 s = run forever).
* ``autostart`` (bool, true): start at once (``lsmetro simulate`` starts it after discovery).
* ``wall_timer_hz`` (float, 100.0 Hz): how often the wall timer publishes the due ticks.
"""
from __future__ import annotations

import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from lsmetro_ros.nodes import _common as C
from lsmetro_ros.nodes._common import Param

_NS = 1_000_000_000

PARAMS = {
    'rate': Param(10.0, 'sim seconds per wall second (a change applies at once)', '(0, 1e6]'),
    'period': Param(0.01, 'sim time between ticks (s)', '[1e-6, 3600]', read_only=True),
    'start_time': Param(0.0, 'sim time of the first tick (s)', '[0, 1e9]', read_only=True),
    'end_time': Param(0.0, 'sim time of the last tick (s); 0 = run forever', '[0, 1e9]',
                      read_only=True),
    'autostart': Param(True, 'start at once (lsmetro simulate starts the clock after '
                       'discovery)', read_only=True),
    'wall_timer_hz': Param(100.0, 'how often the wall timer publishes the due ticks (Hz)',
                           '[0.1, 1000]', read_only=True),
}


class SimClockNode(Node):
    """Publishes deterministic ``/clock`` ticks at ``rate`` times real time."""

    def __init__(self, **kwargs):
        super().__init__('sim_clock', **kwargs)
        from rosgraph_msgs.msg import Clock as ClockMsg

        self._ClockMsg = ClockMsg
        p = C.declare_params(self, PARAMS, apply=self._apply_params)
        self.rate = float(p['rate'])
        self.period_ns = int(round(p['period'] * _NS))
        self.start_ns = int(round(p['start_time'] * _NS))
        self.end_ns = int(round(p['end_time'] * _NS)) if p['end_time'] > 0 else None
        self.next_tick = 0
        self.ticks_published = 0
        self.done = False
        self._wall0: float | None = None
        self._sim0_ns = self.start_ns       # sim time at _wall0 (moves on a rate change)
        self._pub = self.create_publisher(ClockMsg, '/clock', C.qos_clock(1000))
        self.diag = C.Diagnostics(self, 'sim clock')
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(1.0 / p['wall_timer_hz'], self._on_timer, clock=steady)
        self._diag_timer = self.create_timer(1.0, self._publish_diag, clock=steady)
        if p['autostart']:
            self.start()

    @property
    def n_ticks(self) -> int | None:
        """How many ticks the clock publishes in all (None when it runs forever)."""
        if self.end_ns is None:
            return None
        return (self.end_ns - self.start_ns) // self.period_ns + 1

    def tick_ns(self, k: int) -> int:
        """Sim time (ns) of tick ``k``."""
        return self.start_ns + k * self.period_ns

    def start(self) -> None:
        """Start sim time now (idempotent)."""
        if self._wall0 is None:
            self._wall0 = time.monotonic()
            self.diag.set(C.Diagnostics.OK, f'running at {self.rate:g}x real time')

    def _due_ns(self, now: float) -> int:
        """Sim time due at monotonic wall time ``now`` (the clock must have started)."""
        return self._sim0_ns + int((now - self._wall0) * self.rate * _NS)

    def _on_timer(self) -> None:
        if self._wall0 is None or self.done:
            return
        self.publish_due(self._due_ns(time.monotonic()))

    def _apply_params(self, changes: dict) -> None:
        if 'rate' in changes:       # sim time goes on from where it is, at the new rate
            if self._wall0 is not None:
                now = time.monotonic()
                self._sim0_ns, self._wall0 = self._due_ns(now), now
            self.rate = float(changes['rate'])
            if self._wall0 is not None and not self.done:
                self.diag.set(C.Diagnostics.OK, f'running at {self.rate:g}x real time')

    def publish_due(self, due_ns: int, *, max_ticks: int | None = None) -> int:
        """Publish the ticks up to sim time ``due_ns`` (at most ``max_ticks``); returns how
        many were published.  The wall timer calls it; a driver (``lsmetro simulate``, which
        paces the clock by what the recorder has received) may call it instead."""
        if self.done:
            return 0
        if self.end_ns is not None:
            due_ns = min(due_ns, self.end_ns)
        n = 0
        while self.tick_ns(self.next_tick) <= due_ns and (max_ticks is None or n < max_ticks):
            self._pub.publish(self._ClockMsg(clock=_stamp(self.tick_ns(self.next_tick))))
            self.next_tick += 1
            self.ticks_published += 1
            n += 1
            if self.end_ns is not None and self.tick_ns(self.next_tick) > self.end_ns:
                self.done = True
                self.diag.set(C.Diagnostics.OK, 'end_time reached, clock stopped')
                self.get_logger().info(f'end_time reached after {self.ticks_published} ticks')
                break
        return n

    def _publish_diag(self) -> None:
        self.diag.values.update({
            'sim_time_s': f'{self.tick_ns(max(self.next_tick - 1, 0)) / _NS:.3f}',
            'rate': self.rate, 'ticks': self.ticks_published})
        self.diag.publish(stamp_ns=self.tick_ns(max(self.next_tick - 1, 0)))


def _stamp(t_ns: int):
    from lsmetro_ros.io.messages import ns_to_stamp

    return ns_to_stamp(t_ns)


def main(args=None) -> int:
    return C.run_node(SimClockNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
