"""``lsmetro simulate``'s graph: the scenario's instrument nodes, ``sim_clock`` and the
``recorder`` composed in one process (one executor), talking over DDS; what the command
does is in its help (cli/simulate.py).  The bag is staged beside BAG_DIR and renamed into
place when complete (io/outputs.py): an interrupted or failed run leaves no bag.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from lsmetro_ros.errors import InputError
from lsmetro_ros.io.outputs import staged_dir
from lsmetro_ros.pipeline.simulate import COMMAND, SimulationError, write_truth_files


def simulate(scenario: str, out, *, seed: int = 0, rate: float = 50.0,
             end_time: float | None = None, max_points: int | None = None, decimate: int = 1,
             grid_spacing: float | None = None, clock_period: float | None = None,
             diagnostics_period: float | None = None, force: bool = False,
             timeout_s: float = 120.0, progress: bool = True, cell=None) -> dict[str, Any]:
    """Run the composed graph and write the bag and its truth files; returns a summary dict
    (``bag``, ``messages``, ``counts``, ``sim_duration_s``, ``wall_s``, ``speedup``)."""
    from lsmetro_ros.nodes import _common as C

    if rate <= 0:
        raise InputError('--rate', 'a rate > 0', rate)
    with staged_dir(out, command=COMMAND, force=force, make=False, reuse=False) as stage:
        t_build = time.monotonic()
        if cell is None:
            cell = C.sim_cell(scenario, seed, max_points=max_points or None,
                              grid_spacing_m=grid_spacing or None)
        log = _Progress(progress)
        log(f'simulate: scenario {scenario}, seed {seed}, cell built in '
            f'{time.monotonic() - t_build:.1f} s')
        import signal
        import threading

        def on_term(signum, frame):
            raise KeyboardInterrupt

        # SIGTERM like Ctrl-C: the recorder closes and the partial bag is removed (installed
        # before rclpy.init, whose handlers chain to it)
        old_term = signal.signal(signal.SIGTERM, on_term) \
            if threading.current_thread() is threading.main_thread() else None
        try:
            summary = _run_graph(cell, stage, scenario=scenario, seed=seed, rate=rate,
                                 end_time=end_time, max_points=max_points,
                                 grid_spacing=grid_spacing, decimate=decimate,
                                 clock_period=clock_period,
                                 diagnostics_period=diagnostics_period,
                                 timeout_s=timeout_s, log=log)
        except KeyboardInterrupt:
            print(f'simulate: interrupted: nothing written to {out}', file=sys.stderr,
                  flush=True)
            raise
        finally:
            if old_term is not None:
                signal.signal(signal.SIGTERM, old_term)
        write_truth_files(cell, stage, scenario=scenario, seed=seed)
    summary['bag'] = str(out)
    return summary


def _run_graph(cell, out: Path, *, scenario, seed, rate, end_time, max_points, grid_spacing,
               decimate, clock_period, diagnostics_period, timeout_s,
               log) -> dict[str, Any]:
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from lsmetro_ros.nodes._common import MEASUREMENT_DEPTH as C_DEPTH
    from lsmetro_ros.nodes.agv_robot import AgvRobotNode
    from lsmetro_ros.nodes.igps import IgpsNode
    from lsmetro_ros.nodes.laser_tracker import LaserTrackerNode
    from lsmetro_ros.nodes.recorder import RecorderNode
    from lsmetro_ros.nodes.scanner import ScannerNode
    from lsmetro_ros.nodes.sim_clock import SimClockNode

    def P(**kw):
        return [Parameter(k, value=v) for k, v in kw.items()]

    from lsmetro_ros.nodes import _dds

    _dds.apply()    # the package's DDS set-up (loopback profile, security) before init
    context = Context()
    rclpy.init(args=[], context=context)
    nodes = []
    try:
        common = dict(scenario=str(scenario), seed=int(seed), use_sim_time=True,
                      end_time=float(end_time or 0.0),
                      diagnostics_period=float(diagnostics_period or 1.0))
        instruments = []
        for cls in (LaserTrackerNode, IgpsNode, ScannerNode, AgvRobotNode):
            extra = {}
            if cls is ScannerNode:
                extra = dict(decimate=int(decimate), max_points=int(max_points or 0),
                             grid_spacing=float(grid_spacing or 0.0))
            node = cls(cell=cell, context=context, parameter_overrides=P(**common, **extra))
            nodes.append(node)
            instruments.append(node)
        expected: dict[str, int] = {}
        for node in instruments:
            for topic, n in node.expected_counts().items():
                expected[topic] = expected.get(topic, 0) + n
        last_ns = max([n.last_event_ns for n in instruments] + [0])
        plan_ns = int(getattr(cell, 'duration_ns', 0) or 0)
        if end_time:
            plan_ns = min(plan_ns, int(end_time * 1e9)) if plan_ns else int(end_time * 1e9)
        period = float(clock_period or 0.1)
        period_ns = int(round(period * 1e9))
        # one tick must not publish more than a queue holds on any topic
        per_tick: dict[tuple[str, int], int] = {}
        for node in instruments:
            for t_ns, topic, _ in node.events:
                key = (topic, -(-t_ns // period_ns))
                per_tick[key] = per_tick.get(key, 0) + 1
        worst = max(per_tick.items(), key=lambda kv: kv[1], default=(('', 0), 0))
        if worst[1] > C_DEPTH // 2:
            raise InputError('--clock-period', f'ticks short enough that one tick publishes at '
                             f'most {C_DEPTH // 2} messages per topic',
                             f'{period} s ({worst[1]} on {worst[0][0]})')
        stop_ns = max(last_ns, plan_ns)
        stop_ns = -(-stop_ns // period_ns) * period_ns
        clock = SimClockNode(context=context, parameter_overrides=P(
            rate=float(rate), period=period, end_time=stop_ns / 1e9 if stop_ns else period,
            autostart=False))
        nodes.append(clock)
        expected['/clock'] = clock.n_ticks
        recorder = RecorderNode(context=context, parameter_overrides=P(
            output=str(out), topics=sorted(set(expected) | {'/diagnostics'}),
            use_sim_time=True, timestamp='header'))
        nodes.append(recorder)
        # headerless topics get their publication time in the bag, not the receive time
        # (which lags by the executor's backlog: a /robot/moving change recorded a second
        # late at 50x would shift the settled intervals the calibration and SSE rely on)
        from lsmetro_ros.io.bag import typestore
        from lsmetro_ros.nodes.recorder import _starts_with_stamp

        ts = typestore()
        for node in instruments:
            plans: dict[str, list[int]] = {}
            for t_ns, topic, _ in node.events:
                plans.setdefault(topic, []).append(int(t_ns))
            for topic, stamps in plans.items():
                if not _starts_with_stamp(ts, node.msgtypes[topic]):
                    recorder.plan_stamps(topic, stamps)
        executor = _executor(context)
        for n in nodes:
            executor.add_node(n)
        total = sum(expected.values())
        log(f'simulate: {total} messages expected on {len(expected)} topics, '
            f'{stop_ns / 1e9:.2f} s of sim time at {rate:g}x')

        # discovery: the recorder subscribed to every expected topic and its readers matched
        # a writer; every writer matched every reader the graph knows of (/clock also has
        # the nodes' time-source readers, so 'at least one' would not be enough)
        pubs = [(topic, pub) for n in instruments for topic, pub in n.pubs.items()]
        pubs.append(('/clock', clock._pub))
        t0 = time.monotonic()
        while True:
            executor.spin_once(timeout_sec=0.05)
            recorder.discover()
            missing = [t for t in expected if recorder._subs.get(t) is None
                       or recorder._subs[t].get_publisher_count() < 1]
            missing += [t for t, p in pubs
                        if p.get_subscription_count() < max(1, clock.count_subscribers(t))]
            if not missing:
                break
            if time.monotonic() - t0 > timeout_s:
                raise SimulationError(f'DDS discovery: the recorder did not match '
                                      f'{", ".join(sorted(set(missing)))} within {timeout_s} s')
        log(f'simulate: discovery done in {time.monotonic() - t0:.1f} s')

        # run: the clock follows rate x wall time, but never gets more than `window`
        # messages ahead of the recorder (one thread: a burst would overflow the DDS queues)
        t_start = time.monotonic()
        window = 100
        last_progress, last_count, last_change = 0.0, -1, time.monotonic()
        while True:
            counts = recorder.counts
            got = sum(min(counts.get(t, 0), n) for t, n in expected.items())
            now = time.monotonic()
            if got >= total:
                break
            sent = clock.ticks_published + sum(n.diag.counters.get('published', 0)
                                               for n in instruments)
            if sent - got < window and not clock.done:
                due_ns = int((now - t_start) * rate * 1e9)
                if clock.publish_due(due_ns, max_ticks=1) == 0:
                    executor.spin_once(timeout_sec=0.002)
            else:
                executor.spin_once(timeout_sec=0.01)
            # drain what is ready without blocking
            for _ in range(50):
                before = sum(recorder.counts.values())
                executor.spin_once(timeout_sec=0)
                if sum(recorder.counts.values()) == before:
                    break
            if got != last_count:
                last_count, last_change = got, now
            if now - last_change > timeout_s:
                short = {t: f'{counts.get(t, 0)}/{n}' for t, n in expected.items()
                         if counts.get(t, 0) < n}
                lost = f'; lost by the middleware: {recorder.lost}' if recorder.lost else ''
                raise SimulationError(f'no message for {timeout_s} s; still missing: {short}'
                                      f'{lost}')
            if now - last_progress > 1.0:
                last_progress = now
                sim_s = clock.tick_ns(max(clock.next_tick - 1, 0)) / 1e9
                log(f'simulate: sim {sim_s:7.2f}/{stop_ns / 1e9:.2f} s, {got}/{total} '
                    f'messages, {sim_s / max(now - t_start, 1e-9):.1f}x real time')
        wall_s = time.monotonic() - t_start
        # let the last diagnostics arrive, then close
        t_end = time.monotonic()
        while time.monotonic() - t_end < 0.2:
            executor.spin_once(timeout_sec=0.02)
        recorder.close()
        counts = recorder.counts
        extra = {t: counts.get(t, 0) - n for t, n in expected.items() if counts.get(t, 0) > n}
        if extra:
            raise SimulationError(f'more messages than expected (duplicates?): {extra}')
        if recorder.lost:
            log(f'simulate: the middleware reported lost messages (recovered?): '
                f'{recorder.lost}')
        log(f'simulate: {sum(counts.values())} messages recorded in {wall_s:.1f} s')
        sim_s = stop_ns / 1e9
        return {'bag': str(out), 'scenario': str(scenario), 'seed': int(seed),
                'messages': int(sum(counts.values())), 'counts': counts, 'expected': expected,
                'sim_duration_s': sim_s, 'wall_s': wall_s,
                'speedup': sim_s / wall_s if wall_s > 0 else float('inf'), 'rate': rate}
    finally:
        for n in reversed(nodes):
            if isinstance(n, RecorderNode):
                n.close()
            n.destroy_node()
        rclpy.try_shutdown(context=context)


def _executor(context):
    """rclpy's C++ EventsExecutor (much less overhead per callback) where it works, else the
    SingleThreadedExecutor; LSMETRO_EXECUTOR=single forces the latter."""
    import os

    from rclpy.executors import SingleThreadedExecutor

    if os.environ.get('LSMETRO_EXECUTOR', 'events') == 'events':
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor(context=context)
        except (ImportError, AttributeError, RuntimeError):
            pass
    return SingleThreadedExecutor(context=context)


class _Progress:
    def __init__(self, on: bool):
        self.on = on

    def __call__(self, text: str) -> None:
        if self.on:
            print(text, file=sys.stderr, flush=True)
