"""``lsmetro simulate SCENARIO --out BAG_DIR``: simulate a cell through real DDS, record a bag.

The scenario's instrument nodes (laser_tracker, igps, scanner, agv_robot), ``sim_clock``
and ``recorder`` run composed in one process (one executor) and talk over DDS; the clock
runs ``--rate`` times faster than real time and stops after the last event.  The command
waits until the recorder holds every expected message (the counts follow from the events),
then closes the bag (every topic, ``/clock`` included; bag timestamps = header stamps) and
writes beside ``metadata.yaml``, inside BAG_DIR:

* ``truth.yaml``: the ground truth of the run (read only by sim/ and the tests);
* ``calibration_true.yaml``, ``field_true.yaml``: the true extrinsics in the calibration
  and field file formats (io/extrinsics.py).

The same seed gives the same measured values.  Example::

    lsmetro simulate rlshs-field --out out/field_bag --seed 1 --rate 50
    lsmetro simulate rlshs-mnct --out bags/rlshs-mnct --seed 0 --golden --force
    lsmetro bag info out/field_bag
"""
from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from lsmetro_ros.core.plain import to_plain as _plain
from lsmetro_ros.errors import InputError, LsmetroError

INSTRUMENTS = ('laser_tracker', 'igps', 'scanner', 'agv_robot')

#: ``--golden``: a short plan and thin clouds, so that a bag stays well under 2 MB.
GOLDEN = {'end_time': None, 'max_points': 400, 'clock_period': 1.0, 'grid_spacing': 0.5e-3,
          'diagnostics_period': 30.0}


class SimulationError(LsmetroError):
    """The simulated graph did not deliver what was expected (names what is missing)."""


def register(sub) -> None:
    p = sub.add_parser('simulate', help='simulate a scenario through DDS and record a bag',
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('scenario', metavar='SCENARIO', help='built-in scenario name or YAML path')
    p.add_argument('--out', required=True, metavar='BAG_DIR', help='bag directory to write')
    p.add_argument('--seed', type=int, default=0, help='simulation seed (default 0)')
    p.add_argument('--rate', type=float, default=50.0,
                   help='sim seconds per wall second (default 50)')
    p.add_argument('--end-time', type=float, default=None, metavar='S',
                   help='simulate only the plan up to S seconds of sim time')
    p.add_argument('--max-points', type=int, default=None, metavar='N',
                   help="at most N points per scanner cloud (the sim scanner's cap)")
    p.add_argument('--grid-spacing', type=float, default=None, metavar='M',
                   help="the sim scanner's XY grid spacing in m (coarser: smaller clouds)")
    p.add_argument('--decimate', type=int, default=1, metavar='K',
                   help='keep every K-th scanner point (default 1)')
    p.add_argument('--clock-period', type=float, default=None, metavar='S',
                   help='sim time between /clock ticks (default 0.1 s; events keep exact stamps)')
    p.add_argument('--golden', action='store_true',
                   help=f'small golden bag: --max-points {GOLDEN["max_points"]} '
                        f'--grid-spacing {GOLDEN["grid_spacing"]:g} --clock-period '
                        f'{GOLDEN["clock_period"]:g} --diagnostics-period '
                        f'{GOLDEN["diagnostics_period"]:g} (explicit options win; shorten '
                        'the plan with --end-time)')
    p.add_argument('--diagnostics-period', type=float, default=None, metavar='S',
                   help='sim seconds between /diagnostics of the instruments (default 1)')
    p.add_argument('--timeout', type=float, default=120.0,
                   help='wall seconds without progress before giving up (default 120)')
    p.add_argument('--force', action='store_true', help='overwrite a non-empty BAG_DIR')
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    p.set_defaults(func=run)


def run(args) -> int:
    opts = dict(end_time=args.end_time, max_points=args.max_points,
                clock_period=args.clock_period, grid_spacing=args.grid_spacing,
                diagnostics_period=args.diagnostics_period)
    if args.golden:
        opts = {k: (GOLDEN[k] if v is None else v) for k, v in opts.items()}
    result = simulate(args.scenario, args.out, seed=args.seed, rate=args.rate,
                      decimate=args.decimate, force=args.force, timeout_s=args.timeout,
                      progress=not args.quiet, **opts)
    print(f'wrote {result["bag"]}: {result["messages"]} messages, '
          f'{result["sim_duration_s"]:.1f} s of sim time in {result["wall_s"]:.1f} s '
          f'({result["speedup"]:.1f}x real time)')
    return 0


def prepare_out(out, *, force: bool) -> Path:
    """Check BAG_DIR: a non-empty directory is refused unless ``force`` (then removed)."""
    out = Path(out)
    if out.exists():
        if out.is_file():
            raise InputError('--out', 'a directory path', f'an existing file {out}')
        if any(out.iterdir()):
            if not force:
                raise InputError('--out', 'an empty or new directory (use --force to '
                                 'overwrite)', f'non-empty {out}')
            shutil.rmtree(out)
        else:
            out.rmdir()
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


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
    out = prepare_out(out, force=force)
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

    # SIGTERM like Ctrl-C: the partial bag gets closed (installed before rclpy.init, whose
    # handlers chain to it)
    old_term = signal.signal(signal.SIGTERM, on_term) \
        if threading.current_thread() is threading.main_thread() else None
    try:
        summary = _run_graph(cell, out, scenario=scenario, seed=seed, rate=rate,
                             end_time=end_time, max_points=max_points,
                             grid_spacing=grid_spacing, decimate=decimate,
                             clock_period=clock_period, diagnostics_period=diagnostics_period,
                             timeout_s=timeout_s, log=log)
    except KeyboardInterrupt:
        if (out / 'metadata.yaml').exists():
            print(f'simulate: interrupted: {out} holds a partial bag (closed, readable) and '
                  'no truth files', file=sys.stderr, flush=True)
        raise
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    write_truth_files(cell, out, scenario=scenario, seed=seed)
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


def write_truth_files(cell, out: Path, *, scenario: str, seed: int) -> None:
    """truth.yaml, calibration_true.yaml, field_true.yaml inside the bag directory."""
    from lsmetro_ros.io.extrinsics import Calibration, Field, write_calibration, write_field
    from lsmetro_ros.io.fileio import file_sha256, provenance, write_yaml_atomic

    prov = provenance('lsmetro simulate (ground truth)')
    prov.update({'scenario': str(scenario), 'seed': int(seed),
                 'bag_mcap_sha256': {p.name: file_sha256(p) for p in sorted(out.glob('*.mcap'))}})
    truth = cell.truth() if hasattr(cell, 'truth') else {}
    write_yaml_atomic(out / 'truth.yaml', _plain({'format': 'lsmetro-truth', 'version': 1,
                                                  'provenance': prov, **(truth or {})}))
    calib = _optional(cell, 'true_calibration')
    if isinstance(calib, Calibration):
        calib.provenance = {**prov, **(calib.provenance or {})}
        write_calibration(out / 'calibration_true.yaml', calib)
    fld = _optional(cell, 'true_field')
    if isinstance(fld, Field):
        fld.provenance = {**prov, **(fld.provenance or {})}
        write_field(out / 'field_true.yaml', fld)
    certs = _optional(cell, 'certificates')
    if certs:
        # what a user has on paper: the CMM certificates of the artifacts and of the rig
        # (bars, MNCT, metric tool, ICS nests); the field builder and the calibration read
        # them from here (not truth: nothing of the run's ground truth is in it)
        write_yaml_atomic(out / 'certificates.yaml', _plain({
            'format': 'lsmetro-certificates', 'version': 1,
            'provenance': provenance('CMM certificates of the simulated artifacts'),
            **certs}))


def _optional(cell, method: str):
    """``cell.<method>()``, or None where the cell lacks it or the scenario has none (e.g.
    no scanner rig: no calibration_true.yaml)."""
    if not hasattr(cell, method):
        return None
    try:
        return getattr(cell, method)()
    except LsmetroError:
        return None


class _Progress:
    def __init__(self, on: bool):
        self.on = on

    def __call__(self, text: str) -> None:
        if self.on:
            print(text, file=sys.stderr, flush=True)
