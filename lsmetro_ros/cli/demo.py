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

``OUT`` keeps everything the job made: ``field.yaml``, ``calibration.yaml`` and their
reports, ``bags/`` (survey, calibration run, raw and globalized inspection, SSE run),
``logs/`` of the node processes, ``summary.json``.

Every step prints progress; the run can be repeated over its old output (each step's
files are replaced atomically, its bags rewritten).  Example::

    lsmetro demo --out demo_out
    lsmetro demo --out demo_out --seed 3
"""
from __future__ import annotations

import argparse
import os
import shutil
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
                   help='sim seconds per wall second of the live steps (default 50)')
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


def _fresh(path: Path) -> Path:
    """Remove an old output of this demo (a directory or file it made) before rewriting."""
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
    return path


def run(args) -> int:
    summary = run_demo(args.out, cell=args.scenario, seed=args.seed, rate=args.rate)
    print(format_summary(summary))
    return 0 if summary.get('passed', False) else 1


def run_demo(out, *, cell: str = 'rlshs', seed: int = 0, rate: float = 50.0) -> dict[str, Any]:
    """Run the four steps into ``out``; returns the summary (also ``out/summary.json``)."""
    from lsmetro_ros.io.fileio import write_json_atomic

    if cell not in CELLS:
        raise InputError('--scenario', f'one of {sorted(CELLS)}', cell)
    spec = CELLS[cell]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bags = out / 'bags'
    bags.mkdir(exist_ok=True)
    log = _Log()
    timings: dict[str, float] = {}
    s = str(seed)

    # 1. field ---------------------------------------------------------------------------
    t = time.monotonic()
    log(f'1/4 field: simulating the survey ({spec["field"]}) through DDS')
    _cli(['simulate', spec['field'], '--out', str(_fresh(bags / 'field')), '--seed', s,
          '--rate', str(rate), '--force', '--quiet'], 'field (simulate)')
    log('1/4 field: network adjustment (lsmetro, datum station 1)')
    _cli(['field', 'build', str(bags / 'field'), '--out', str(out / 'field.yaml'),
          '--report', str(out / 'field_report.json'), '--method', 'lsmetro'], 'field (build)')
    timings['field_s'] = time.monotonic() - t

    # 2. calibration ---------------------------------------------------------------------
    t = time.monotonic()
    log(f'2/4 calibration: simulating the MNCT run ({spec["calibration"]})')
    _cli(['simulate', spec['calibration'], '--out', str(_fresh(bags / 'calibration')),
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
    _cli(['simulate', spec['sse'], '--out', str(_fresh(bags / 'sse')), '--seed', s,
          '--rate', str(rate), '--force', '--quiet'], 'verification (simulate SSE)')
    verification = verify_and_report(out, spec, live, seed=seed, log=log)
    timings['verification_s'] = time.monotonic() - t

    summary = {'cell': cell, 'seed': seed, 'out': str(out), 'timings_s': timings,
               'total_s': time.monotonic() - log.t0, 'inspection': live, **verification}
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
    f = open(log_path, 'w')  # noqa: SIM115 - closed with the process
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


def run_live_inspection(out: Path, spec: dict, *, seed: int, rate: float, log) -> dict:
    """Step 3: instruments (composed, with the raw recorder) + globalizer, feature_node and
    a second recorder as separate processes; returns counts and the feature list."""
    from lsmetro_ros.cli.simulate import simulate

    bags = out / 'bags'
    raw_bag, global_bag = _fresh(bags / 'inspection'), _fresh(bags / 'inspection_global')
    logs = out / 'logs'
    logs.mkdir(exist_ok=True)
    common = {'use_sim_time': True}
    procs = [
        _node_process('globalizer', {**common, 'calibration_file': str(out / 'calibration.yaml'),
                                     'field_file': str(out / 'field.yaml'),
                                     'max_pose_gap_s': MAX_POSE_GAP_S, 'max_wait_s': 10.0,
                                     'uncertainty': 'sigma'}, logs / 'globalizer.log'),
        _node_process('feature_node', {**common, 'sphere_radius_m': spec['sphere_radius_m'],
                                       'calibration_file': str(out / 'calibration.yaml'),
                                       'field_file': str(out / 'field.yaml')},
                      logs / 'feature_node.log'),
        _node_process('recorder', {**common, 'output': str(global_bag),
                                   'topics': "['/global/points','/global/scanner_pose',"
                                             "'/features/spheres','/features/holes',"
                                             "'/features/markers']"},
                      logs / 'recorder.log'),
    ]
    try:
        time.sleep(3.0)  # the three processes come up and subscribe
        dead = [p for p in procs if p.poll() is not None]
        if dead:
            raise DemoError(f'step inspection: a node process died at start (see {logs})')
        res = simulate(spec['inspection'], raw_bag, seed=seed, rate=rate, force=True,
                       progress=False)
        log(f'3/4 inspection: instruments done ({res["messages"]} messages recorded); '
            'waiting for the globalizer and the feature node')
        n_clouds = int(res['counts'].get('/scanner/points', 0))
        status = _wait_for_pipeline(n_clouds, start_ns=int(res['sim_duration_s'] * 1e9),
                                    timeout_s=120.0, log=log)
    finally:
        _stop(procs)
    from lsmetro_ros.io.bag import bag_info

    info = bag_info(global_bag)
    counts = {t: v['count'] for t, v in info['topics'].items()}
    return {'raw_bag': str(raw_bag), 'global_bag': str(global_bag), 'clouds_in': n_clouds,
            'global_clouds': counts.get('/global/points', 0), 'recorded': counts, **status}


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
            dropped = sum(int(v) for k, v in g.items() if k.startswith('dropped_'))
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

def verify_and_report(out: Path, spec: dict, live: dict, *, seed: int, log) -> dict:
    """Step 4: SSE and transfer (lsmetro_ros.verify), key features against truth, report."""
    from lsmetro_ros.verify.inspection import verify_and_report as verify

    res = verify(out / 'report', field_file=out / 'field.yaml',
                 calib_file=out / 'calibration.yaml', inspection_bag=live['global_bag'],
                 truth=Path(live['raw_bag']) / 'truth.yaml',
                 field_report=out / 'field_report.json', sse_bag=out / 'bags' / 'sse',
                 sse_seed=seed,
                 progress=lambda m: log(f'4/4 {m}'))
    sse = res.get('sse') or {}
    transfer = res.get('transfer') or {}
    passed = bool(sse.get('passed', False)) and bool(transfer.get('passed', True))
    return {'passed': passed, 'report': str(out / 'report' / 'report.md'), 'sse': sse,
            'transfer': transfer, 'features': res.get('features')}


def format_summary(summary: dict) -> str:
    """The headline numbers, for the terminal."""
    lines = [f'lsmetro demo ({summary["cell"]}, seed {summary["seed"]}): '
             f'{"PASS" if summary.get("passed") else "FAIL"} in {summary["total_s"]:.0f} s']
    sse = summary.get('sse') or {}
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
        lines.append(f'  key features (RLSHS Table 8): {feats.get("matched", 0)} of '
                     f'{feats["n"]} matched to truth, centre error RMS '
                     f'{feats.get("rms_error_mm", float("nan")):.3f} mm, max '
                     f'{feats.get("max_error_mm", float("nan")):.3f} mm, normalised-error '
                     f'chi-square p = {feats.get("chi2_p", float("nan")):.3g}')
    lines.append(f'  report: {summary.get("report")}')
    return '\n'.join(lines)
