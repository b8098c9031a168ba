"""Globalizer soak: twice its sustainable rate for N minutes, its memory and every lost cloud.

``lsmetro bench soak --minutes 10 --json`` prints one JSON object.  Two runs of the
globalizer benchmark's three processes (bench/globalizer.py: publisher -> ``globalizer``
node -> subscriber, the package's transport profile):

1. **probe** (:func:`ramp_probe`): ``--probe-clouds`` (30) clouds at ``--probe-hz`` (10),
   then at twice that rate, and so on while the node delivers every cloud with a bounded
   latency; ``sustainable_rate_hz`` is the last rate it kept up with, end to end on this
   machine now (within a factor 2 below the true one; ``--sustainable-hz`` skips it);
2. **soak**: ``--factor`` (2) times that rate for ``--minutes``.  The node's resident memory
   is sampled every ``--sample-s`` s (``/proc/PID/status``: VmRSS, and RssAnon without the
   mapped shared-memory segments).  ``rss_growth_pct`` = median of the last window over
   the median of the first window after warm-up (window and warm-up: 20 % of the run, at
   most 60 s each; the clock starts at the first delivered cloud).

Drops (bench globalizer's ``accounting``): ``sent`` (publisher) - ``globalized`` (the
node's ``published`` counter on ``/diagnostics``) - ``counted_drops`` (the sum of its
``dropped_<reason>`` counters of clouds) = ``unaccounted``; ``unaccounted_ratio`` =
unaccounted / sent (negative: clouds counted twice).  Targets (issue 10):
``rss_growth_pct`` < 5 over 10 minutes, ``|unaccounted_ratio|`` <= 0.01 (``pass``).
``offered_rate_hz`` is what the publisher achieved (it can fall short of the target on a
loaded machine: ``overload_achieved`` = offered / sustainable), estimated as sent over the
span of the delivered clouds' stamps: the clouds lost before the first delivered one (the
node's start-up: counted ``lost``) make it an overestimate on a short run.  ``memcpy_GBps``: the
memory-copy bound of the machine on the output message (bench/globalizer's probe).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from lsmetro_ros.errors import LsmetroError

NS = 1_000_000_000
TARGET_RSS_GROWTH_PCT = 5.0
TARGET_UNACCOUNTED = 0.01


class SoakError(LsmetroError):
    """A soak run that cannot give its numbers (the node stalled, no diagnostics)."""


def add_arguments(parser) -> None:
    parser.add_argument('--minutes', type=float, default=10.0, help='soak duration (min)')
    parser.add_argument('--points', type=int, default=100_000, help='points per cloud')
    parser.add_argument('--factor', type=float, default=2.0,
                        help='offered rate / sustainable rate (default 2)')
    parser.add_argument('--probe-clouds', type=int, default=30,
                        help='clouds of the sustainable-rate probe')
    parser.add_argument('--probe-hz', type=float, default=10.0,
                        help='their rate (Hz): well below the node\'s capacity')
    parser.add_argument('--sustainable-hz', type=float, default=None,
                        help='skip the probe and take this sustainable rate (Hz)')
    parser.add_argument('--sample-s', type=float, default=1.0, help='RSS sampling period (s)')
    parser.add_argument('--no-memcpy', action='store_true',
                        help="skip bench globalizer's memory-copy probe (memcpy_GBps null)")
    parser.add_argument('--transport', default='default',
                        help="default | builtin | shm | large_data | PATH.xml (as bench "
                             "globalizer)")


def read_rss(pid: int) -> tuple[int, int] | None:
    """(VmRSS, RssAnon) of ``pid`` in bytes, None once it is gone."""
    try:
        text = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return None
    kb = {}
    for line in text.splitlines():
        key, _, rest = line.partition(':')
        if key in ('VmRSS', 'RssAnon'):
            kb[key] = int(rest.split()[0]) * 1024
    return (kb['VmRSS'], kb.get('RssAnon', kb['VmRSS'])) if 'VmRSS' in kb else None


class RssSampler:
    """Samples a process' memory every ``period_s`` in a thread: (wall ns, rss, anon)."""

    def __init__(self, period_s: float):
        self.period_s = float(period_s)
        self.samples: list[tuple[int, int, int]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.pub_end_ns: int | None = None

    def watch(self, procs) -> None:
        """The ``watch`` hook of bench.globalizer._dds_run: [node, subscriber, publisher]."""
        node, pub = procs[0], procs[2]

        def loop():
            while not self._stop.is_set():
                r = read_rss(node.pid) if node.poll() is None else None
                if r is not None:
                    self.samples.append((time.time_ns(), *r))
                if self.pub_end_ns is None and pub.poll() is not None:
                    self.pub_end_ns = time.time_ns()
                self._stop.wait(self.period_s)

        self._thread = threading.Thread(target=loop, name='rss-sampler', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop sampling and wait for the sampler thread (5 s at most)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)


def rss_growth(samples, t0_ns: int, t1_ns: int) -> dict:
    """Growth of the median RSS from the first window after warm-up to the last window of
    [t0, t1] (module docstring); the windows' medians in MB and the growth in %."""
    dur = max(0.0, (t1_ns - t0_ns) / NS)
    span = min(60.0, 0.2 * dur)
    t = np.array([s[0] for s in samples], dtype=np.int64)
    out = {'warmup_s': span, 'window_s': span, 'rss_samples': int(t.size)}
    first = (t >= t0_ns + span * NS) & (t <= t0_ns + 2 * span * NS)
    last = (t >= t1_ns - span * NS) & (t <= t1_ns)
    for key, col in (('rss', 1), ('rss_anon', 2)):
        v = np.array([s[col] for s in samples], dtype=np.float64)
        if first.sum() == 0 or last.sum() == 0:
            out.update({f'{key}_mb_first_window': None, f'{key}_mb_last_window': None,
                        f'{key}_growth_pct': None})
            continue
        a, b = float(np.median(v[first])), float(np.median(v[last]))
        out.update({f'{key}_mb_first_window': a / 2**20, f'{key}_mb_last_window': b / 2**20,
                    f'{key}_growth_pct': 100.0 * (b - a) / a})
    out['rss_mb_max'] = max((s[1] for s in samples), default=0) / 2**20
    return out


def _run_args(points: int, rate: float, clouds: int, timeout: float):
    """bench.globalizer._dds_run's arguments."""
    return argparse.Namespace(points=points, rate=rate, clouds=clouds, timeout=timeout,
                              uncertainty='none', compute_threads=None, precision='float64')


def sustainable_rate(diagnostics: dict) -> float | None:
    """The node's own pace: 1000 / the median of its transform + publish time per cloud
    over the probe's clouds (``cloud_ms_median``, the node's last 64). The last cloud's
    ``transform_ms + publish_ms`` alone is the fallback (an older node): one quick cloud
    made it 207 Hz once, and the soak at twice that aborted."""
    per_cloud_ms = float(diagnostics.get('cloud_ms_median') or 0)
    if per_cloud_ms <= 0:
        per_cloud_ms = float(diagnostics.get('transform_ms') or 0) + \
            float(diagnostics.get('publish_ms') or 0)
    return 1000.0 / per_cloud_ms if per_cloud_ms > 0 else None


def ramp_probe(B, n: int, args, tmp: Path, env: dict) -> tuple[float, dict]:
    """The sustainable rate, measured end to end: short runs of ``--probe-clouds`` clouds at
    ``--probe-hz``, doubling the rate while every cloud is delivered and the median latency
    stays within 4x the first step's (or 100 ms, whichever is more); the last such rate.

    The node's own time per cloud (``cloud_ms_median``) leaves out the receive and the
    publisher's and subscriber's share of the cores: on 2 cores it gave 194 Hz where 53 Hz
    was delivered, and a soak at twice that stalled.  A flat-out probe does not work
    either (the node then globalizes nothing), hence the ramp."""
    steps: list[dict] = []
    rate, good = float(args.probe_hz), None
    base_ms = None
    for _ in range(8):
        print(f'bench soak: probe {args.probe_clouds} clouds of {n} points at {rate:.0f} Hz',
              file=sys.stderr)
        res = B._dds_run('globalizer', _run_args(n, rate, args.probe_clouds, 60.0),
                         tmp / f'probe_{len(steps)}', env)
        recv = np.asarray(res['receive_ns'], dtype=np.int64)
        lat_ms = float(np.median(np.asarray(res['latency_ns'], dtype=np.float64)) / 1e6) \
            if recv.size else None
        sent = res['published']
        ok = bool(sent and recv.size >= sent and lat_ms is not None)
        if ok and base_ms is None:
            base_ms = lat_ms
        if ok and base_ms is not None and lat_ms > max(4 * base_ms, 100.0):
            ok = False
        steps.append({'rate_hz': rate, 'sent': sent, 'delivered': int(recv.size),
                      'latency_ms_p50': lat_ms, 'kept_up': ok,
                      'node_cloud_ms_median': res['diagnostics'].get('cloud_ms_median')})
        if not ok:
            break
        good, rate = rate, rate * 2
    if good is None:
        raise SoakError(f'bench soak: the node did not keep up even at {args.probe_hz} Hz: '
                        f'{steps[-1]}; a lower --probe-hz or fewer --points')
    return good, {'steps': steps}


def run(args) -> dict:
    from lsmetro_ros.bench import globalizer as B

    n = int(args.points)
    duration_s = float(args.minutes) * 60.0
    env = B.transport_env(args.transport)
    out: dict = {'minutes': float(args.minutes), 'points': n, 'transport': args.transport,
                 'factor': float(args.factor)}
    out['memcpy_GBps'] = None
    if not args.no_memcpy:
        core = B._core_in_subprocess(n, 5, 'none', None)
        out['memcpy_GBps'] = core['memcpy_points_per_s'] * core['output_bytes_per_point'] / 1e9
    with tempfile.TemporaryDirectory(prefix='lsmetro_soak_') as d:
        if args.sustainable_hz:
            rate0, probe = float(args.sustainable_hz), {'given': True}
        else:
            rate0, probe = ramp_probe(B, n, args, Path(d), env)
        out['sustainable_rate_hz'] = rate0
        out['probe'] = probe
        target = float(args.factor) * rate0
        clouds = max(2, int(round(target * duration_s)))
        out['target_rate_hz'] = target
        print(f'bench soak: {clouds} clouds at {target:.1f} Hz for {duration_s:.0f} s',
              file=sys.stderr)
        sampler = RssSampler(args.sample_s)
        try:
            idle = max(5.0, duration_s)        # a stall shows as a gap, it ends nothing
            # linger past 2 max_wait_s, as bench globalizer's overload run: the node counts a
            # cloud announced on /scanner/info and never received as lost after that long
            res = B._dds_run('globalizer', _run_args(n, target, clouds, duration_s + 90.0),
                             Path(d), env, watch=sampler.watch, linger=6.0, idle=idle)
        finally:
            sampler.stop()
    recv = np.asarray(res['receive_ns'], dtype=np.int64)
    lat = np.asarray(res['latency_ns'], dtype=np.int64)
    if res['published'] is None:
        raise SoakError('bench soak: the publisher did not finish (the subscriber stopped '
                           f'{idle:.0f} s after the last delivered cloud, at '
                           f'{(recv[-1] - recv[0]) / NS if recv.size else 0:.0f} s): the '
                           'node stalled; fewer --points or a less loaded machine')
    if recv.size < 2:
        raise SoakError(f'bench soak: {recv.size} cloud(s) delivered of '
                           f'{res["published"]} sent; diagnostics {res["diagnostics"]}')
    if not res['diagnostics']:
        raise SoakError('bench soak: no /diagnostics from the globalizer reached the '
                           'subscriber: its counts are unknown')
    out.update(B.accounting(res['published'], res['diagnostics']))
    out['received'] = int(recv.size)
    stamps = recv - lat                          # publication times of the delivered clouds
    span = (stamps.max() - stamps.min()) / NS + 1.0 / target
    out['offered_rate_hz'] = res['published'] / span if res['published'] else None
    out['duration_s'] = float((recv[-1] - recv[0]) / NS)
    out['max_delivery_gap_s'] = float(np.diff(recv).max() / NS)
    out['delivered_rate_hz'] = (recv.size - 1) / out['duration_s'] if out['duration_s'] else None
    out['latency_ms_p50'] = float(np.percentile(lat, 50) / 1e6)
    out.update(rss_growth(sampler.samples, int(recv[0]), int(recv[-1])))
    out['overload_achieved'] = (out['offered_rate_hz'] / rate0) if out['offered_rate_hz'] \
        else None
    out['node_transform_ms_last'] = res['diagnostics'].get('transform_ms')
    out['node_publish_ms_last'] = res['diagnostics'].get('publish_ms')
    out['load_average_1min'] = os.getloadavg()[0]
    out['targets'] = {'rss_growth_pct': TARGET_RSS_GROWTH_PCT,
                      'unaccounted_ratio': TARGET_UNACCOUNTED}
    out['pass'] = bool(out['rss_growth_pct'] is not None
                       and out['rss_growth_pct'] < TARGET_RSS_GROWTH_PCT
                       and out['unaccounted_ratio'] is not None
                       and abs(out['unaccounted_ratio']) <= TARGET_UNACCOUNTED)
    return out
