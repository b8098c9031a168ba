"""``lsmetro bench soak``: the JSON's fields and sane values on a 12 s run, and its arithmetic.

The smoke run gives the sustainable rate (``--sustainable-hz``) to skip the probe run and
stay short; the slow test runs the ramp probe as the real soak does.
"""
import itertools
import json
import math
import os
import subprocess
import sys

import pytest

from lsmetro_ros.bench.soak import NS, read_rss, rss_growth

FIELDS = ('minutes', 'points', 'duration_s', 'sustainable_rate_hz', 'target_rate_hz',
          'offered_rate_hz',
          'sent', 'globalized', 'counted_drops', 'drop_reasons', 'unaccounted',
          'unaccounted_ratio', 'received', 'rss_growth_pct', 'rss_mb_first_window',
          'rss_mb_last_window', 'rss_anon_growth_pct', 'rss_samples', 'warmup_s', 'window_s',
          'memcpy_GBps', 'targets', 'pass')


def _soak(*extra):
    env = {**os.environ}
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    r = subprocess.run([sys.executable, '-m', 'lsmetro_ros', 'bench', 'soak', '--json',
                        '--minutes', '0.2', '--points', '20000', *extra],
                       env=env, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def _check(out, sustainable=None):
    missing = [k for k in FIELDS if k not in out]
    assert not missing, missing
    if sustainable is not None:
        assert out['sustainable_rate_hz'] == sustainable
    assert out['target_rate_hz'] == pytest.approx(2 * out['sustainable_rate_hz'])
    assert out['sent'] >= 0.5 * out['target_rate_hz'] * 12
    assert out['globalized'] > 0 and out['received'] <= out['globalized']
    assert out['globalized'] + out['counted_drops'] + out['unaccounted'] == out['sent']
    assert out['counted_drops'] == sum(out['drop_reasons'].values())
    assert 0 <= out['unaccounted_ratio'] <= 1
    assert out['rss_samples'] >= 8 and 10 < out['rss_mb_first_window'] < 8000
    assert math.isfinite(out['rss_growth_pct']) and abs(out['rss_growth_pct']) < 100
    # the first seconds can be lost to start-up (counted 'lost'): the delivered span is less
    assert 3 <= out['duration_s'] < 30
    assert out['warmup_s'] == pytest.approx(0.2 * out['duration_s'])
    assert out['memcpy_GBps'] is None or out['memcpy_GBps'] > 0.05
    assert isinstance(out['pass'], bool)


@pytest.mark.ros
def test_soak_smoke():
    out = _soak('--sustainable-hz', '10', '--no-memcpy')
    if out['duration_s'] < 3:
        # the node's start-up (loading its compiled loop) took most of the 12 s on a loaded
        # machine: those clouds are counted lost, but no RSS windows are left; once more
        out = _soak('--sustainable-hz', '10', '--no-memcpy')
    _check(out, sustainable=10.0)
    assert out['memcpy_GBps'] is None


@pytest.mark.ros
@pytest.mark.slow
def test_soak_smoke_with_probe():
    out = _soak('--probe-clouds', '20')
    _check(out)
    steps = out['probe']['steps']
    assert steps[0]['kept_up'] and out['memcpy_GBps'] > 0.05
    # the ramp doubles while the node keeps up and takes the last rate it kept up with
    assert out['sustainable_rate_hz'] == max(s['rate_hz'] for s in steps if s['kept_up'])
    assert all(b['rate_hz'] == 2 * a['rate_hz'] for a, b in itertools.pairwise(steps))


def test_rss_growth_windows():
    t0 = 1000 * NS
    flat = [(t0 + k * NS // 2, 100 * 2**20, 50 * 2**20) for k in range(200)]   # 100 s
    g = rss_growth(flat, t0, t0 + 100 * NS)
    assert g['warmup_s'] == 20 and g['window_s'] == 20
    assert g['rss_growth_pct'] == 0 and g['rss_mb_first_window'] == 100
    # +1 MB/s after a 10 s start-up spike: first window median 125 MB (t 20..40 s),
    # last 180+ MB (t 80..100 s)
    grow = [(t, (300 if t < t0 + 10 * NS else 100 + (t - t0) / NS) * 2**20, 1)
            for t, _, _ in flat]
    g = rss_growth(grow, t0, t0 + 100 * NS)
    assert g['rss_mb_first_window'] == pytest.approx(130, abs=1)
    assert g['rss_mb_last_window'] == pytest.approx(190, abs=1)
    assert g['rss_growth_pct'] == pytest.approx(100 * 60 / 130, abs=1)
    assert g['rss_mb_max'] == 300
    assert rss_growth([], t0, t0)['rss_growth_pct'] is None


def test_read_rss():
    rss, anon = read_rss(os.getpid())
    assert rss > anon > 0
    assert read_rss(2**22 + 12345) is None
