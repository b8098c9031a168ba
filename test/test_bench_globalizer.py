"""``lsmetro bench globalizer``: one JSON object with every key the issue names, a core that
agrees with the numpy baseline, and a small DDS run (publisher -> globalizer -> subscriber,
and the relay) that delivers every cloud. A smoke test of the benchmark, not a timing."""
import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros

pytest.importorskip('rclpy')

KEYS = ('points', 'core_points_per_s', 'numpy_baseline_points_per_s', 'memcpy_points_per_s',
        'end_to_end_points_per_s', 'relay_points_per_s', 'latency_ms_p50', 'latency_ms_p99',
        'relay_latency_ms_p50', 'relay_latency_ms_p99', 'dropped')


def test_bench_globalizer_small_run():
    r = subprocess.run([sys.executable, '-m', 'lsmetro_ros', 'bench', 'globalizer',
                        '--points', '20000', '--clouds', '6', '--rate', '5', '--repeat', '3',
                        '--compute-threads', '2', '--json'],
                       capture_output=True, text=True, timeout=240, env=dict(os.environ))
    assert r.returncode == 0, r.stderr[-3000:]
    d = json.loads(r.stdout.strip().splitlines()[-1])
    assert all(k in d for k in KEYS), sorted(set(KEYS) - set(d))
    assert d['points'] == 20000 and d['core_max_abs_diff_m'] < 1e-9
    assert d['dropped'] == 0 and d['relay_dropped'] == 0 and d['foreign_messages'] == 0, d
    assert d['end_to_end_points_per_s'] > 0 and d['relay_points_per_s'] > 0
    assert d['latency_ms_p50'] <= d['latency_ms_p99']
    if d['core_kernel'].startswith('numba'):
        assert d['core_threads'] == 2
