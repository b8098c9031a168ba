"""``lsmetro demo [--out demo_out]``: the main job, a whole simulated inspection end to end.

With no hardware and nothing to configure, on the built-in RLSHS cell (RLSHS, Sensors 2025,
25, 7518: a Leica AT960-MR tracker network over 14 x 6 x 3 m, a Gocator 3 scanner with ICS
nests, carried by a robot on an AGV):

1. **field**: simulate the survey of 5 MDCC bars from 4 tracker stations (``rlshs-field``),
   record it through DDS, build the measurement field by network adjustment;
2. **calibration**: simulate the MNCT calibration run (``rlshs-mnct``), calibrate
   ``T_ics_scanner``;
3. **inspection, live**: the simulated instruments and the AGV-robot publish
   (``rlshs-inspection``), the ``globalizer`` (separate process, with the field and
   calibration just made) publishes global clouds, the ``feature_node`` (separate process)
   fits sphere and hole centres, a ``recorder`` (separate process) records them;
4. **verification**: sphere spacing error (VDI/VDE 2634-3 as RLSHS §5.4, ``rlshs-sse``) and
   the station transfer error (RLSHS Table 6), the key features against truth, and the
   report in ``OUT/report/report.md`` (+ ``report.html``, ``results.json``, figures).

``--scenario igps``: the iGPS cell (Han et al., Sensors 2024, 24, 6114: 4 transmitters
over ~10 x 10 x 5 m, a Gocator 3210 with two i5IS sensors, monuments for the tracker
alignment; scenarios ``igps-field``, ``igps-cal``, ``igps-inspection``, ``igps-sse``):

1. **field**: the tracker measures the 4 monuments while the iGPS measures their receivers
   (``igps-field``); ``lsmetro field align-igps`` makes the field file with ``T_world_igps``
   and its covariance (the paper's Experiment I alignment, Table 1);
2. **calibration**: ``lsmetro calibrate lsmetro`` on the ``igps-cal`` run;
3. **inspection, live**: as above, with the globalizer on the pose stream
   ``/igps/sensor_pose`` (frame ``igps``) and no tracker (``igps-inspection``);
4. **verification**: sphere spacing through the iGPS chain (metric tool at 4 placements
   across the volume, ``igps-sse``, criterion in ``config/verify/igps-cell.yaml``), the
   alignment and calibration numbers, the key features against truth, the report.

The iGPS calibration run is simulated at 10x real time at most (``--rate`` is capped for
it): ``/robot/moving`` carries no stamp, so a bag holds its receive time, and at 50x the
recorder received it seconds of sim time late (dwells merged by the calibration's settled
intervals, a calibration 100 mm off).  The SSE does not read ``/robot/moving``.
``--quick`` simulates each iGPS step's plan only up to a cut-off (fewer scans; the test's
reduced form).

``OUT`` keeps everything the job made: ``field.yaml``, ``calibration.yaml`` and their
reports, ``bags/`` (survey, calibration run, raw and globalized inspection, SSE run),
``logs/`` of the node processes, ``summary.json``.

Every step prints progress; the run can be repeated over its old output (each step's
files are replaced atomically, its bags rewritten; ``summary.json`` is written last, when
the whole job is done).  A non-empty ``OUT`` that the demo did not make is refused unless
``--force``, and even then only the demo's own files in it are replaced.  Example::

    lsmetro demo --out demo_out
    lsmetro demo --out demo_out --seed 3
    lsmetro demo --scenario igps --out demo_igps
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from lsmetro_ros.errors import InputError, LsmetroError

#: The built-in cells: the scenario of each step.
CELLS = {
    'rlshs': {'field': 'rlshs-field', 'calibration': 'rlshs-mnct',
              'inspection': 'rlshs-inspection', 'sse': 'rlshs-sse',
              'sphere_radius_m': 0.0127, 'calibration_method': 'lsmetro'},
    # the iGPS as pose reference: 10 Hz i5IS sensor poses (gap 0.1 s; 0.3 s tolerates two
    # lost epochs), the calibration run's sim rate capped (see the module docstring),
    # --quick cut-offs (sim s)
    'igps': {'kind': 'igps', 'field': 'igps-field', 'calibration': 'igps-cal',
             'inspection': 'igps-inspection', 'sse': 'igps-sse',
             'sphere_radius_m': 0.0127, 'calibration_method': 'lsmetro',
             'pose_topic': '/igps/sensor_pose', 'station': 'igps', 'max_pose_gap_s': 0.3,
             'max_rate': {'calibration': 10.0}, 'verify_config': 'igps-cell',
             # --quick: sphere 1 from 8 postures (no board views), the first LMA and two
             # balls, the first two tool placements
             'quick_end_s': {'calibration': 145.0, 'inspection': 103.0, 'sse': 123.0}},
}

#: The step-and-scan cell: the tracker measures the four ICS nests one after the other
#: (one ICS pose every ~2 s while the robot is settled); the stability gate, not the gap,
#: decides whether a pose may be interpolated.
MAX_POSE_GAP_S = 2.5


class DemoError(LsmetroError):
    """A step of the demo failed (names the step)."""


def register(sub) -> None:
    p = sub.add_parser('demo', help='the main job: survey, calibration, live inspection, '
                       'verification, report', description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--out', default='demo_out', metavar='DIR',
                   help='output directory (default demo_out; re-runs replace its content)')
    p.add_argument('--scenario', default='rlshs', choices=sorted(CELLS),
                   help='built-in cell (default rlshs)')
    p.add_argument('--seed', type=int, default=0, help='simulation seed (default 0)')
    p.add_argument('--rate', type=float, default=50.0,
                   help='sim seconds per wall second of the live steps (default 50; the igps '
                        'cell caps its calibration run at 10)')
    p.add_argument('--force', action='store_true',
                   help="write into a non-empty DIR the demo did not make (only the demo's "
                        'files in it are replaced)')
    p.add_argument('--quick', action='store_true',
                   help='igps cell only: each step\'s plan simulated up to a cut-off (fewer '
                        'scans)')
    p.set_defaults(func=run)


class _Log:
    def __init__(self):
        self.t0 = time.monotonic()

    def __call__(self, msg: str) -> None:
        print(f'[demo {time.monotonic() - self.t0:6.1f} s] {msg}', file=sys.stderr, flush=True)


def _cli(argv: list[str], step: str) -> None:
    """Run an ``lsmetro`` subcommand in this process; a failure names the step."""
    from lsmetro_ros.cli import main

    rc = main(argv)
    if rc != 0:
        raise DemoError(f'step {step}: `lsmetro {" ".join(argv)}` exited with {rc}')


#: what the demo writes into OUT (its manifest, io/outputs.py); summary.json first: it is
#: removed at the start of a run and written only when the job is done
ENTRIES = ('summary.json', 'field.yaml', 'field_report.json', 'calibration.yaml',
           'calibration_report.json', 'bags', 'logs', 'report')


def _claim(out, force: bool) -> Path:
    """``OUT`` made (or reused) for the demo; its ``bags/`` and ``logs/`` folders."""
    from lsmetro_ros.io.outputs import claim_dir
    from lsmetro_ros.verify.common import DEMO_COMMAND

    out = claim_dir(out, command=DEMO_COMMAND, entries=ENTRIES, force=force)
    (out / 'bags').mkdir(exist_ok=True)
    (out / 'logs').mkdir(exist_ok=True)
    return out


def run(args) -> int:
    summary = run_demo(args.out, cell=args.scenario, seed=args.seed, rate=args.rate,
                       quick=args.quick, force=args.force)
    print(format_summary(summary))
    return 0 if summary.get('passed', False) else 1


def run_demo(out, *, cell: str = 'rlshs', seed: int = 0, rate: float = 50.0,
             quick: bool = False, force: bool = False) -> dict[str, Any]:
    """Run the four steps into ``out``; returns the summary (also ``out/summary.json``)."""
    from lsmetro_ros.io.fileio import write_json_atomic

    if cell not in CELLS:
        raise InputError('--scenario', f'one of {sorted(CELLS)}', cell)
    spec = CELLS[cell]
    if spec.get('kind') == 'igps':
        return run_igps_demo(out, spec, cell=cell, seed=seed, rate=rate, quick=quick,
                             force=force)
    if quick:
        raise InputError('--quick', 'the igps cell (the rlshs cell has no reduced form)', cell)
    out = _claim(out, force)
    bags = out / 'bags'
    log = _Log()
    timings: dict[str, float] = {}
    s = str(seed)

    # 1. field ---------------------------------------------------------------------------
    t = time.monotonic()
    log(f'1/4 field: simulating the survey ({spec["field"]}) through DDS')
    _cli(['simulate', spec['field'], '--out', str(bags / 'field'), '--seed', s,
          '--rate', str(rate), '--force', '--quiet'], 'field (simulate)')
    log('1/4 field: network adjustment (lsmetro, datum station 1)')
    _cli(['field', 'build', str(bags / 'field'), '--out', str(out / 'field.yaml'),
          '--report', str(out / 'field_report.json'), '--method', 'lsmetro'], 'field (build)')
    timings['field_s'] = time.monotonic() - t

    # 2. calibration ---------------------------------------------------------------------
    t = time.monotonic()
    log(f'2/4 calibration: simulating the MNCT run ({spec["calibration"]})')
    _cli(['simulate', spec['calibration'], '--out', str(bags / 'calibration'),
          '--seed', s, '--rate', str(rate), '--force', '--quiet'], 'calibration (simulate)')
    log(f'2/4 calibration: T_ics_scanner by method {spec["calibration_method"]}')
    _cli(['calibrate', spec['calibration_method'], str(bags / 'calibration'),
          '--out', str(out / 'calibration.yaml'), '--report',
          str(out / 'calibration_report.json')], 'calibration')
    timings['calibration_s'] = time.monotonic() - t

    # 3. live inspection -----------------------------------------------------------------
    t = time.monotonic()
    log(f'3/4 inspection: {spec["inspection"]} live, globalizer + feature_node + recorder '
        'as separate processes')
    live = run_live_inspection(out, spec, seed=seed, rate=rate, log=log)
    timings['inspection_s'] = time.monotonic() - t

    # 4. verification and report -----------------------------------------------------------
    t = time.monotonic()
    log(f'4/4 verification: sphere spacing ({spec["sse"]}), transfer, key features')
    _cli(['simulate', spec['sse'], '--out', str(bags / 'sse'), '--seed', s,
          '--rate', str(rate), '--force', '--quiet'], 'verification (simulate SSE)')
    verification = verify_and_report(out, spec, live, seed=seed, log=log, force=force)
    timings['verification_s'] = time.monotonic() - t

    summary = {'cell': cell, 'seed': seed, 'out': str(out), 'timings_s': timings,
               'total_s': time.monotonic() - log.t0, 'inspection': live, **verification}
    write_json_atomic(out / 'summary.json', summary)
    return summary


def run_igps_demo(out, spec: dict, *, cell: str, seed: int, rate: float,
                  quick: bool = False, force: bool = False) -> dict[str, Any]:
    """The four steps on the iGPS cell (see the module docstring)."""
    from lsmetro_ros.io.fileio import write_json_atomic

    out = _claim(out, force)
    bags = out / 'bags'
    log = _Log()
    timings: dict[str, float] = {}
    s = str(seed)
    rates = {step: min(float(rate), float(cap)) for step, cap in spec['max_rate'].items()}
    cut = spec['quick_end_s'] if quick else {}
    capped = ', '.join(f'{k} {v:g}x' for k, v in rates.items())
    log(f'iGPS cell at {rate:g}x real time ({capped})'
        f'{"; quick: plans cut short" if quick else ""}')

    def sim(step, scenario, bag):
        argv = ['simulate', scenario, '--out', str(bag), '--seed', s, '--rate',
                str(rates.get(step, rate)), '--force', '--quiet']
        if cut.get(step):
            argv += ['--end-time', str(cut[step])]
        _cli(argv, f'{step} (simulate)')

    # 1. field: the iGPS frame in world from the monuments -------------------------------
    t = time.monotonic()
    log(f'1/4 field: tracker on the monuments, iGPS on their receivers ({spec["field"]})')
    sim('field', spec['field'], bags / 'field')
    log('1/4 field: T_world_igps (weighted registration of the fused monuments)')
    _cli(['field', 'align-igps', str(bags / 'field'), '--out', str(out / 'field.yaml'),
          '--report', str(out / 'field_report.json'), '--quiet'], 'field (align-igps)')
    timings['field_s'] = time.monotonic() - t

    # 2. calibration ---------------------------------------------------------------------
    t = time.monotonic()
    log(f'2/4 calibration: simulating the calibration run ({spec["calibration"]})')
    sim('calibration', spec['calibration'], bags / 'calibration')
    log(f'2/4 calibration: T_ics_scanner by method {spec["calibration_method"]}')
    _cli(['calibrate', spec['calibration_method'], str(bags / 'calibration'),
          '--out', str(out / 'calibration.yaml'), '--report',
          str(out / 'calibration_report.json'), '--quiet'], 'calibration')
    timings['calibration_s'] = time.monotonic() - t

    # 3. live inspection -----------------------------------------------------------------
    t = time.monotonic()
    log(f'3/4 inspection: {spec["inspection"]} live (pose stream {spec["pose_topic"]}), '
        'globalizer + feature_node + recorder as separate processes')
    live = run_live_inspection(out, spec, seed=seed, rate=rate, log=log,
                               end_time=cut.get('inspection'))
    timings['inspection_s'] = time.monotonic() - t

    # 4. verification and report -----------------------------------------------------------
    t = time.monotonic()
    log(f'4/4 verification: sphere spacing through the iGPS chain ({spec["sse"]})')
    sim('sse', spec['sse'], bags / 'sse')
    verification = verify_igps(out, spec, live, log=log, force=force)
    timings['verification_s'] = time.monotonic() - t

    summary = {'cell': cell, 'seed': seed, 'out': str(out), 'rate': rate,
               'rates': rates, 'quick': quick,
               'timings_s': timings, 'total_s': time.monotonic() - log.t0, 'inspection': live,
               **verification}
    write_json_atomic(out / 'summary.json', summary)
    return summary


# --- step 3 -----------------------------------------------------------------------------

def _node_process(name: str, params: dict[str, Any], log_path: Path) -> subprocess.Popen:
    """``lsmetro run NAME --ros-args -p k:=v ...`` as a child process (own process group)."""
    cmd = [sys.executable, '-m', 'lsmetro_ros.cli.run', name, '--ros-args']
    for k, v in params.items():
        if isinstance(v, bool):
            v = 'true' if v else 'false'
        cmd += ['-p', f'{k}:={v}']
    f = open(log_path, 'w')  # closed with the process
    p = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, start_new_session=True,
                         env=os.environ.copy())
    p._log_file = f  # type: ignore[attr-defined]
    return p


def _stop(procs: list[subprocess.Popen], grace_s: float = 15.0) -> None:
    for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGKILL, 3.0)):
        live = [p for p in procs if p.poll() is None]
        for p in live:
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline and any(p.poll() is None for p in live):
            time.sleep(0.05)
    for p in procs:
        p._log_file.close()  # type: ignore[attr-defined]


def run_live_inspection(out: Path, spec: dict, *, seed: int, rate: float, log,
                        end_time: float | None = None) -> dict:
    """Step 3: instruments (composed, with the raw recorder) + globalizer, feature_node and
    a second recorder as separate processes; returns counts and the feature list."""
    from lsmetro_ros.io.outputs import staged_dir
    from lsmetro_ros.nodes._simgraph import simulate
    from lsmetro_ros.verify.common import DEMO_COMMAND

    bags = out / 'bags'
    raw_bag, global_bag = bags / 'inspection', bags / 'inspection_global'
    logs = out / 'logs'
    logs.mkdir(exist_ok=True)
    # the recorder process writes a staged bag, renamed into place once the step is done
    with staged_dir(global_bag, command=DEMO_COMMAND, force=True, make=False,
                    reuse=False) as global_stage:
        common = {'use_sim_time': True}
        calib_file, field_file = str(out / 'calibration.yaml'), str(out / 'field.yaml')
        procs = [
            _node_process('globalizer', {**common, 'calibration_file': calib_file,
                                         'field_file': field_file,
                                         'max_pose_gap_s': spec.get('max_pose_gap_s',
                                                                    MAX_POSE_GAP_S),
                                         'max_wait_s': 10.0, 'uncertainty': 'sigma',
                                         **({'pose_topic': spec['pose_topic']}
                                            if 'pose_topic' in spec else {})},
                          logs / 'globalizer.log'),
            _node_process('feature_node', {**common, 'sphere_radius_m': spec['sphere_radius_m'],
                                           'calibration_file': str(out / 'calibration.yaml'),
                                           'field_file': str(out / 'field.yaml'),
                                           **({'station': spec['station']}
                                              if 'station' in spec else {})},
                          logs / 'feature_node.log'),
            _node_process('recorder', {**common, 'output': str(global_stage),
                                       'topics': "['/global/points','/global/scanner_pose',"
                                                 "'/features/spheres','/features/holes',"
                                                 "'/features/markers']"},
                          logs / 'recorder.log'),
        ]
        try:
            # the three processes are up and subscribed before the cell starts (a fixed sleep
            # lost the first clouds when a node started slowly on a loaded machine)
            _wait_until_subscribed(procs, {'/scanner/points': 1,
                                           spec.get('pose_topic', '/tracker/ics_pose'): 1,
                                           '/global/points': 2}, timeout_s=90.0, logs=logs)
            res = simulate(spec['inspection'], raw_bag, seed=seed, rate=rate, force=True,
                           progress=False, **({'end_time': end_time} if end_time else {}))
            log(f'3/4 inspection: instruments done ({res["messages"]} messages recorded); '
                'waiting for the globalizer and the feature node')
            n_clouds = int(res['counts'].get('/scanner/points', 0))
            status = _wait_for_pipeline(n_clouds, start_ns=int(res['sim_duration_s'] * 1e9),
                                        timeout_s=120.0, log=log)
        finally:
            _stop(procs)
        if not global_stage.is_dir():
            raise DemoError(f'step inspection: the recorder wrote no bag (see {logs})')
    from lsmetro_ros.io.bag import bag_info

    info = bag_info(global_bag)
    counts = {t: v['count'] for t, v in info['topics'].items()}
    return {'raw_bag': str(raw_bag), 'global_bag': str(global_bag), 'clouds_in': n_clouds,
            'global_clouds': counts.get('/global/points', 0), 'recorded': counts, **status}


def _wait_until_subscribed(procs, wanted: dict[str, int], *, timeout_s: float,
                           logs: Path) -> None:
    """Until every topic of ``wanted`` has at least that many subscribers (DDS discovery of
    the node processes); DemoError if a process dies or ``timeout_s`` passes."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from lsmetro_ros.nodes import _dds

    _dds.apply()    # the package's DDS set-up (loopback profile, security) before init
    ctx = Context()
    rclpy.init(args=[], context=ctx)
    try:
        node = Node('demo_start_monitor', context=ctx)
        end = time.monotonic() + timeout_s
        while True:
            if any(p.poll() is not None for p in procs):
                raise DemoError(f'step inspection: a node process died at start (see {logs})')
            missing = {t: n for t, n in wanted.items() if node.count_subscribers(t) < n}
            if not missing:
                return
            if time.monotonic() > end:
                raise DemoError(f'step inspection: the nodes did not subscribe within '
                                f'{timeout_s:.0f} s ({", ".join(missing)}; see {logs})')
            time.sleep(0.1)
    finally:
        rclpy.try_shutdown(context=ctx)


def _wait_for_pipeline(n_clouds: int, *, start_ns: int, timeout_s: float, log) -> dict:
    """Watch /diagnostics until the globalizer has decided every cloud and the feature node
    has processed every global cloud (or nothing moves for ``timeout_s``).

    The plan is over, but the cell's clock keeps running (from ``start_ns``, real time), as
    it would on the shop floor: the nodes' sim-time timers (pending-cloud expiry,
    diagnostics) go on."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    from lsmetro_ros.nodes import _common as C
    from lsmetro_ros.nodes import _dds

    _dds.apply()    # the package's DDS set-up (loopback profile, security) before init
    ctx = Context()
    rclpy.init(args=[], context=ctx)
    seen: dict[str, dict[str, str]] = {}
    try:
        node = Node('demo_monitor', context=ctx)
        node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: [seen.__setitem__(s.name.split(':')[0],
                                        {kv.key: kv.value for kv in s.values}) for s in m.status],
            C.qos_diagnostics())
        clock_pub = node.create_publisher(Clock, '/clock', C.qos_clock())
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        last, last_change, t_log = None, time.monotonic(), 0.0
        t_wall0 = time.monotonic()
        while True:
            ex.spin_once(timeout_sec=0.1)
            tick = Clock()
            t_ns = start_ns + int((time.monotonic() - t_wall0) * 1e9)
            tick.clock.sec, tick.clock.nanosec = divmod(t_ns, 1_000_000_000)
            clock_pub.publish(tick)
            g = seen.get('globalizer', {})
            f = seen.get('feature_node', {})
            published = int(g.get('published', 0))
            # clouds only: the poses' drops (dropped_pose_*) are not clouds
            dropped = sum(int(v) for k, v in g.items()
                          if k.startswith('dropped_') and not k.startswith('dropped_pose_'))
            processed = int(f.get('clouds', 0))
            state = (published, dropped, processed)
            now = time.monotonic()
            if state != last:
                last, last_change = state, now
            if published + dropped >= n_clouds and processed >= published:
                break
            if now - last_change > timeout_s:
                raise DemoError(f'step inspection: no progress for {timeout_s:.0f} s '
                                f'(globalizer {published} published, {dropped} dropped of '
                                f'{n_clouds}; feature node {processed})')
            if now - t_log > 5.0:
                t_log = now
                log(f'3/4 inspection: globalizer {published}/{n_clouds} published, '
                    f'{dropped} dropped; feature node {processed} clouds')
        time.sleep(1.0)  # the recorder receives the last latched feature lists
        return {'globalized': published, 'dropped': dropped, 'feature_clouds': processed,
                'globalizer_counters': g, 'feature_counters': f}
    finally:
        rclpy.try_shutdown(context=ctx)


# --- step 4 -----------------------------------------------------------------------------

def verify_and_report(out: Path, spec: dict, live: dict, *, seed: int, log,
                      force: bool = False) -> dict:
    """Step 4: SSE and transfer (lsmetro_ros.verify), key features against truth, report."""
    from lsmetro_ros.verify.inspection import verify_and_report as verify

    res = verify(out / 'report', field_file=out / 'field.yaml',
                 calib_file=out / 'calibration.yaml', inspection_bag=live['global_bag'],
                 truth=Path(live['raw_bag']) / 'truth.yaml',
                 field_report=out / 'field_report.json', sse_bag=out / 'bags' / 'sse',
                 sse_seed=seed, force=force,
                 progress=lambda m: log(f'4/4 {m}'))
    sse = res.get('sse') or {}
    transfer = res.get('transfer') or {}
    passed = bool(sse.get('passed', False)) and bool(transfer.get('passed', True))
    return {'passed': passed, 'report': str(out / 'report' / 'report.md'), 'sse': sse,
            'transfer': transfer, 'features': res.get('features')}


def verify_igps(out: Path, spec: dict, live: dict, *, log, force: bool = False) -> dict:
    """Step 4 of the iGPS cell (lsmetro_ros.verify.igps_cell)."""
    from lsmetro_ros.verify.igps_cell import verify_and_report as verify

    res = verify(out / 'report', field_file=out / 'field.yaml',
                 calib_file=out / 'calibration.yaml', field_report=out / 'field_report.json',
                 calib_report=out / 'calibration_report.json',
                 inspection_bag=live['global_bag'], truth=Path(live['raw_bag']) / 'truth.yaml',
                 sse_bag=out / 'bags' / 'sse', live=live, config=spec['verify_config'],
                 force=force, progress=lambda m: log(f'4/4 {m}'))
    sse = res.get('sse') or {}
    return {'passed': bool(sse.get('passed', False)), 'report': str(out / 'report' / 'report.md'),
            'sse': sse, 'alignment': res.get('alignment'), 'calibration': res.get('calibration'),
            'features': res.get('features')}


def _format_igps(summary: dict) -> list[str]:
    nan = float('nan')
    lines = []
    sse = summary.get('sse') or {}
    if sse:
        lines.append(f'  sphere spacing through the iGPS chain: MPE {sse.get("mpe_mm", nan):.3f} '
                     f'mm, ME {sse.get("me_mm", nan):.3f} mm (limit {sse.get("limit_mm", nan):.1f}'
                     f' mm)')
    al = summary.get('alignment') or {}
    if al:
        lines.append(f'  iGPS alignment (Table 1 measure): mean {al.get("mean_mm", nan):.4f} mm, '
                     f'max {al.get("max_mm", nan):.4f} mm (paper 0.0465 / 0.0688 mm)')
    ca = summary.get('calibration') or {}
    if ca.get('translation_error_mm') is not None:
        lines.append(f'  calibration ({ca.get("method")}): {ca["translation_error_mm"]:.4f} mm, '
                     f'{ca.get("rotation_error_deg", nan):.5f} deg from truth')
    return lines


def format_summary(summary: dict) -> str:
    """The headline numbers, for the terminal."""
    lines = [f'lsmetro demo ({summary["cell"]}, seed {summary["seed"]}): '
             f'{"PASS" if summary.get("passed") else "FAIL"} in {summary["total_s"]:.0f} s']
    sse = summary.get('sse') or {}
    if CELLS.get(summary.get('cell'), {}).get('kind') == 'igps':
        lines += _format_igps(summary)
        sse = {}
    if sse:
        lines.append(f'  sphere spacing error: MPE {sse.get("mpe_mm", float("nan")):.3f} mm, '
                     f'ME {sse.get("me_mm", float("nan")):.3f} mm '
                     f'(RLSHS Table 7: 0.117 / 0.112 mm; limit 0.2 mm)')
    tr = summary.get('transfer') or {}
    if tr:
        lines.append(f'  station transfer error: MPE {tr.get("mpe_mm", float("nan")):.3f} mm, '
                     f'ME {tr.get("me_mm", float("nan")):.3f} mm (RLSHS Table 6 ME 0.033 mm)')
    insp = summary.get('inspection') or {}
    lines.append(f'  inspection: {insp.get("globalized", 0)}/{insp.get("clouds_in", 0)} clouds '
                 f'globalized live, {insp.get("dropped", 0)} dropped')
    feats = summary.get('features') or {}
    if isinstance(feats, dict) and feats.get('n'):
        what = 'key features (RLSHS Table 8)' if summary.get('cell') == 'rlshs' else \
            'key features'
        lines.append(f'  {what}: {feats.get("matched", 0)} of '
                     f'{feats["n"]} matched to truth, centre error RMS '
                     f'{feats.get("rms_error_mm", float("nan")):.3f} mm, max '
                     f'{feats.get("max_error_mm", float("nan")):.3f} mm, '
                     f'{feats.get("chi2_test", "normalised-error")} chi-square p = '
                     f'{feats.get("chi2_p", float("nan")):.3g}'
                     + (f' (independent sum, for comparison: p = '
                        f'{feats["chi2_independent_p"]:.3g})'
                        if feats.get('chi2_test') == 'joint' else ''))
    lines.append(f'  report: {summary.get("report")}')
    return '\n'.join(lines)
