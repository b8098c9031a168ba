"""Globalizer speed: the transform core and publisher -> globalizer -> subscriber over DDS.

``lsmetro bench globalizer --points 1000000 --json`` prints one JSON object:

* ``core_points_per_s``: the node's transform path on one cloud, from the serialised input
  message to the serialised output message (parse, header, affine, pass-through fields);
  ``numpy_baseline_points_per_s``: a plain ``xyz.astype(float64) @ R.T + t`` on the same
  data; ``memcpy_points_per_s``: a plain copy of the same input and output bytes (the
  memory-bandwidth bound); all medians of ``--repeat`` runs in this process, same run.
* ``end_to_end_points_per_s``, ``latency_ms_p50/p99``: three processes (publisher ->
  ``globalizer`` node -> subscriber) through DDS, ``--clouds`` clouds at ``--rate`` Hz,
  latency from the cloud's stamp (wall clock at publication) to its receipt;
  ``relay_*``: the same with the ``relay`` node (republishes the bytes unchanged).
  Throughput is (received - 1) * points / (last receipt - first receipt).
* ``dropped``: clouds published and not received, globalizer run; ``relay_dropped``.
* ``--overload F``: one more globalizer run at ``F`` times the rate the node sustains (its
  median per-cloud transform + publish time in the first run's diagnostics, the node's
  ``cloud_ms_median``; the receive is not in it, so the real overload is higher),
  ``--overload-clouds`` clouds. ``overload`` in the
  JSON: ``sent`` (published by the publisher), ``globalized`` (the node's ``published``),
  ``counted_drops`` (its ``dropped_<reason>`` of clouds, ``lost`` included), ``dds_lost``
  (the QoS message-lost events, diagnostic), ``unaccounted = sent - globalized -
  counted_drops`` and ``unaccounted_ratio`` (target <= 0.01).

The DDS processes use the transport profile in force: ``--transport`` (``default``:
config/dds/lsmetro_fastdds.xml as the nodes use it; ``builtin``: Fast DDS's own defaults;
``shm``, ``large_data``: ``FASTDDS_BUILTIN_TRANSPORTS``; or a path to an XML profile).
``--skip-dds`` measures the core only.
"""
from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

NS = 1_000_000_000


def add_arguments(parser) -> None:
    parser.add_argument('--points', type=int, default=1_000_000, help='points per cloud')
    parser.add_argument('--rate', type=float, default=5.0, help='clouds per second (Hz)')
    parser.add_argument('--clouds', type=int, default=25, help='clouds per DDS run')
    parser.add_argument('--repeat', type=int, default=15, help='repeats of the core timings')
    parser.add_argument('--uncertainty', default='none', choices=['none', 'sigma', 'covariance'])
    parser.add_argument('--transport', default='default',
                        help="default | builtin | shm | large_data | PATH.xml")
    parser.add_argument('--compute-threads', type=int, default=None,
                        help="the globalizer's compute_threads (default: the node's default)")
    parser.add_argument('--precision', default='float64', choices=['float64', 'float32'],
                        help="the globalizer's output_precision in the DDS run (float32: an "
                             "output as big as the input, to separate the transform's cost "
                             "from the bigger message's)")
    parser.add_argument('--skip-dds', action='store_true', help='core timings only')
    parser.add_argument('--no-malloc-tuning', action='store_true',
                        help='run the DDS processes with LSMETRO_MALLOC_TUNING=0')
    parser.add_argument('--timeout', type=float, default=120.0, help='per DDS run (s)')
    parser.add_argument('--overload', type=float, default=0.0, metavar='F',
                        help='add a run at F x the sustainable rate and report the drop '
                             'accounting (0: off)')
    parser.add_argument('--overload-clouds', type=int, default=100,
                        help='clouds of the overload run')


# --- test data ----------------------------------------------------------------------------

def make_cloud(n: int, seed: int = 0) -> np.ndarray:
    """(n,) x y z intensity float32: a 0.5 m patch as a scanner gives it (m)."""
    rng = np.random.default_rng(seed)
    a = np.empty(n, dtype=[('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('intensity', '<f4')])
    a['x'] = rng.uniform(-0.25, 0.25, n)
    a['y'] = rng.uniform(-0.25, 0.25, n)
    a['z'] = 0.4 + rng.normal(0, 1e-3, n)
    a['intensity'] = rng.uniform(0, 1, n)
    return a


def cloud_cdr(points: np.ndarray, *, stamp_ns: int, frame_id: str = 'scanner') -> bytearray:
    """Serialised PointCloud2 (bytearray) of a structured array."""
    from lsmetro_ros.core.globalize import FieldInfo, build_pointcloud2_cdr
    from lsmetro_ros.io.pointcloud2 import fields_from_dtype

    fields = [FieldInfo(f.name, f.offset, f.datatype, f.count)
              for f in fields_from_dtype(points.dtype)]
    msg, data = build_pointcloud2_cdr(stamp_ns=stamp_ns, frame_id=frame_id, fields=fields,
                                      n_points=points.shape[0],
                                      point_step=points.dtype.itemsize)
    data[:] = np.frombuffer(np.ascontiguousarray(points).tobytes(), dtype=np.uint8)
    return msg


def _T_world_scanner():
    from scipy.spatial.transform import Rotation

    from lsmetro_ros.core.se3 import make_transform

    return make_transform(Rotation.from_rotvec([0.3, -0.2, 1.1]).as_matrix(), [7.0, 2.5, 1.2])


def _interleaved_medians(fns: dict, repeat: int) -> dict:
    """Median seconds of each function, timed round-robin (a shared machine's load then
    falls on all of them alike)."""
    for fn in fns.values():
        fn()
    ts = {k: [] for k in fns}
    for _ in range(repeat):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            ts[k].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in ts.items()}


def core_timings(n: int, *, repeat: int = 9, uncertainty: str = 'none',
                 threads: int | None = None) -> dict:
    """The three in-process timings (points per second) on one cloud of ``n`` points, the
    core on ``threads`` threads (default: the globalizer's ``compute_threads`` default)."""
    from lsmetro_ros.core import _affine_jit
    from lsmetro_ros.core import globalize as G

    _affine_jit.set_threads(_affine_jit.DEFAULT_THREADS if threads is None else threads)
    _affine_jit.warm_up()
    pts = make_cloud(n)
    raw = bytes(cloud_cdr(pts, stamp_ns=123 * NS))
    T = _T_world_scanner()
    cov = np.diag([1e-10] * 3 + [1e-11] * 3)
    R, t = T[:3, :3], T[:3, 3]
    bufs = G.OutputBuffers()
    trs = {}

    def core():   # what GlobalizerNode._globalize does with the bytes
        h = G.parse_pointcloud2_cdr(raw)
        G.check_cloud(h, frame_id='scanner')
        key = (tuple((f.name, f.offset, f.datatype, f.count) for f in h.fields), h.point_step)
        tr = trs.get(key) or trs.setdefault(key, G.CloudTransformer(
            h.fields, h.point_step, uncertainty=uncertainty))
        size = G.pointcloud2_cdr_size('world', tr.out_fields, h.n_points, tr.out_step)
        msg, data = G.build_pointcloud2_cdr(stamp_ns=h.stamp_ns, frame_id='world',
                                            fields=tr.out_fields, n_points=h.n_points,
                                            point_step=tr.out_step, out=bufs.get(size))
        src = memoryview(raw)[h.data_offset:h.data_offset + h.data_nbytes]
        assert tr.transform(src, data, h.n_points, T, cov_world_scanner=cov)
        return msg

    xyz = np.frombuffer(pts.tobytes(), dtype='<f4').reshape(n, 4)[:, :3]

    def baseline():
        return xyz.astype(np.float64) @ R.T + t

    out_len = len(core())
    src = np.frombuffer(raw, dtype=np.uint8)
    dst = np.empty(out_len, dtype=np.uint8)

    def memcpy():   # read the input bytes, write the output bytes
        k = 0
        while k < out_len:
            m = min(src.size, out_len - k)
            dst[k:k + m] = src[:m]
            k += m

    # check the core against the baseline before timing it
    h = G.parse_pointcloud2_cdr(bytes(core()))
    out = np.frombuffer(bytes(core()), dtype=np.uint8)[h.data_offset:h.data_offset + h.data_nbytes]
    o = np.ndarray((n, 3), dtype='<f8', buffer=out, strides=(h.point_step, 8))
    err = float(np.abs(o - baseline()).max())
    med = _interleaved_medians({'core': core, 'base': baseline, 'copy': memcpy}, repeat)
    t_core, t_base, t_copy = med['core'], med['base'], med['copy']
    return {'core_points_per_s': n / t_core, 'numpy_baseline_points_per_s': n / t_base,
            'memcpy_points_per_s': n / t_copy, 'core_vs_numpy': t_base / t_core,
            'core_vs_memcpy': t_copy / t_core, 'core_ms': t_core * 1e3,
            'core_max_abs_diff_m': err, 'output_bytes_per_point': h.point_step,
            **_kernel_info(uncertainty)}


def _fast_publish_available() -> bool:
    """Whether the DDS processes publish through nodes/_serialized's direct rcl path."""
    import rclpy  # noqa: F401 - librcl loaded as in the nodes

    from lsmetro_ros.nodes._serialized import fast_path

    return fast_path()


def _kernel_info(uncertainty: str) -> dict:
    """Which point loop the core ran (core/_affine_jit.py: numba on all cores, or numpy)."""
    from lsmetro_ros.core import _affine_jit

    if uncertainty == 'none' and _affine_jit.ready():
        return {'core_kernel': _affine_jit.status(), 'core_threads': _affine_jit.threads()}
    return {'core_kernel': 'numpy' if uncertainty == 'none' else
            f'numpy (uncertainty {uncertainty})', 'core_threads': 1}


def _core_in_subprocess(n: int, repeat: int, uncertainty: str, threads: int | None) -> dict:
    """:func:`core_timings` in a fresh process with one BLAS thread (as the node runs), for
    the core and the numpy baseline alike."""
    env = {**os.environ, 'OPENBLAS_NUM_THREADS': '1'}
    r = subprocess.run([sys.executable, '-m', 'lsmetro_ros.bench.globalizer', '--role', 'core',
                        '--points', str(n), '--repeat', str(repeat), '--uncertainty',
                        uncertainty] + ([] if threads is None else ['--threads', str(threads)]),
                       env=env, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise RuntimeError(f'core timings failed: {r.stderr[-2000:]}')
    return json.loads(r.stdout.strip().splitlines()[-1])


# --- DDS runs -------------------------------------------------------------------------------

def transport_env(transport: str) -> dict[str, str]:
    """Environment variables selecting ``transport`` for the DDS processes."""
    from lsmetro_ros.nodes._dds import profile_env

    env = {}
    if transport == 'default':
        env.update(profile_env())
    elif transport == 'builtin':
        env['LSMETRO_DDS_PROFILE'] = 'none'
    elif transport in ('shm', 'large_data', 'udpv4'):
        env['FASTDDS_BUILTIN_TRANSPORTS'] = transport.upper()
        env['LSMETRO_DDS_PROFILE'] = 'none'
    else:
        env['FASTDDS_DEFAULT_PROFILES_FILE'] = str(Path(transport).resolve())
        env['LSMETRO_DDS_PROFILE'] = 'none'
    return env


def _write_extrinsics(tmp: Path) -> tuple[Path, Path]:
    from lsmetro_ros.core.se3 import make_transform
    from lsmetro_ros.io.extrinsics import (
        Calibration,
        Field,
        Station,
        write_calibration,
        write_field,
    )

    T = _T_world_scanner()
    calib = tmp / 'calibration.yaml'
    field = tmp / 'field.yaml'
    write_calibration(calib, Calibration(np.eye(4), np.eye(6) * 1e-12, method='bench'))
    write_field(field, Field({'tracker_1': Station('tracker_1', make_transform(np.eye(3),
                                                                          [0, 0, 0]),
                                                   np.eye(6) * 1e-12)}, method='bench'))
    return calib, field, T


def _dds_run(kind: str, args, tmp: Path, env: dict, watch=None, *, rate: float | None = None,
             clouds: int | None = None, linger: float = 1.5, idle: float = 5.0,
             node_params: dict | None = None) -> dict:
    """One publisher -> ``kind`` node -> subscriber run; ``watch(procs)`` (optional) is
    called with the three processes [node, subscriber, publisher] once they are started.
    ``node_params``: more ``-p`` parameters of the globalizer; ``linger``: how long the
    subscriber waits for the relay's end (the globalizer's: until it has settled every
    announced scan); ``idle``: how long after the last cloud it stops receiving."""
    rate = args.rate if rate is None else rate
    clouds = args.clouds if clouds is None else clouds
    calib, field, _ = _write_extrinsics(tmp)
    out_topic = '/global/points' if kind == 'globalizer' else '/relay/points'
    result = tmp / f'{kind}_result.json'
    py = sys.executable
    if kind == 'globalizer':
        mid = [py, '-m', 'lsmetro_ros.nodes.globalizer', '--ros-args',
               '-p', f'calibration_file:={calib}', '-p', f'field_file:={field}',
               '-p', 'use_sim_time:=false', '-p', f'uncertainty:={args.uncertainty}',
               '-p', 'reload_check_period_s:=0.0']
        if args.compute_threads is not None:
            mid += ['-p', f'compute_threads:={args.compute_threads}']
        if args.precision != 'float64':
            mid += ['-p', f'output_precision:={args.precision}']
        for k, v in (node_params or {}).items():
            mid += ['-p', f'{k}:={v}']
    else:
        mid = [py, '-m', 'lsmetro_ros.nodes.relay', '--ros-args',
               '-p', f'output_topic:={out_topic}']
    me = [py, '-m', 'lsmetro_ros.bench.globalizer']
    common = ['--points', str(args.points), '--rate', str(rate), '--clouds',
              str(clouds), '--topic', out_topic, '--timeout', str(args.timeout),
              '--linger', str(linger), '--idle', str(idle)]
    full_env = {**os.environ, **env}
    if env.get('LSMETRO_DDS_PROFILE') == 'none' and 'FASTDDS_DEFAULT_PROFILES_FILE' not in env:
        full_env.pop('FASTDDS_DEFAULT_PROFILES_FILE', None)
    Path(f'{result}.ready').unlink(missing_ok=True)     # a previous run's signal
    procs = []
    try:
        procs.append(subprocess.Popen(mid, env=full_env, stdout=subprocess.DEVNULL,
                                      stderr=None if os.environ.get('LSMETRO_GLOBALIZER_TIMING')
                                      else subprocess.DEVNULL))
        procs.append(subprocess.Popen(me + ['--role', 'sub', '--result', str(result)] + common,
                                      env=full_env, stderr=subprocess.PIPE))
        pub = subprocess.Popen(me + ['--role', 'pub', '--ready', f'{result}.ready'] + common,
                               env=full_env,
                               stderr=subprocess.PIPE)
        procs.append(pub)
        if watch is not None:
            watch(procs)
        try:
            procs[1].wait(timeout=args.timeout + linger + 90)   # receive, then settle
        except subprocess.TimeoutExpired:
            pass
        pub_err = ''
        try:
            pub_err = pub.communicate(timeout=10)[1].decode(errors='replace')
        except subprocess.TimeoutExpired:
            pass
        if not result.exists():
            err = procs[1].stderr.read().decode(errors='replace') if procs[1].poll() is not None \
                else ''
            raise RuntimeError(f'{kind} run produced no result: {err[-2000:]} {pub_err[-2000:]}')
        res = json.loads(result.read_text())
        pub_info = [ln for ln in pub_err.splitlines() if ln.startswith('published ')]
        res['published'] = int(pub_info[-1].split()[1]) if pub_info else None
        return res
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _stats(res: dict, n_points: int, warmup: int) -> dict:
    recv = np.asarray(res['receive_ns'], dtype=np.int64)
    lat = np.asarray(res['latency_ns'], dtype=np.float64)[warmup:] / 1e6
    rate = 0.0
    if recv.size - warmup >= 2:
        r = recv[warmup:]
        rate = (r.size - 1) * n_points / ((r[-1] - r[0]) / NS)
    return {
        'points_per_s': rate,
        'p50': float(np.percentile(lat, 50)) if lat.size else None,
        'p99': float(np.percentile(lat, 99)) if lat.size else None,
        'received': int(recv.size),
        'foreign': int(res.get('foreign', 0)),
        'dropped': (res['published'] - int(recv.size)) if res['published'] is not None
        else None,
        'drop_reasons': {k[len('dropped_'):]: int(v) for k, v in
                         res.get('diagnostics', {}).items() if k.startswith('dropped_')},
        'transform_ms': res.get('diagnostics', {}).get('transform_ms'),
        'publish_ms': res.get('diagnostics', {}).get('publish_ms'),
        'cloud_ms_median': res.get('diagnostics', {}).get('cloud_ms_median'),
    }


def accounting(sent: int, diagnostics: dict) -> dict:
    """The drop accounting of a run from the globalizer's last diagnostics: every cloud
    sent is globalized, counted dropped (any ``dropped_<reason>`` but the poses') or
    unaccounted."""
    num = {k: int(float(v)) for k, v in diagnostics.items()
           if k == 'published' or k == 'dds_lost' or k.startswith('dropped_')}
    drops = {k[len('dropped_'):]: v for k, v in num.items()
             if k.startswith('dropped_') and not k.startswith('dropped_pose_')}
    globalized, counted = num.get('published', 0), sum(drops.values())
    unaccounted = sent - globalized - counted
    return {'sent': sent, 'globalized': globalized, 'counted_drops': counted,
            'drop_reasons': drops, 'dds_lost': num.get('dds_lost', 0),
            'unaccounted': unaccounted,
            'unaccounted_ratio': unaccounted / sent if sent else None}


def _overload_run(args, env: dict, first: dict) -> dict:
    """The globalizer at ``args.overload`` times the rate it sustained in ``first``."""
    from lsmetro_ros.bench.soak import sustainable_rate

    capacity_hz = sustainable_rate(first) or args.rate
    rate = args.overload * capacity_hz
    print(f'bench globalizer: overload run, {args.overload_clouds} clouds at {rate:.1f} Hz '
          f'({args.overload} x {capacity_hz:.1f} Hz)', file=sys.stderr)
    with tempfile.TemporaryDirectory(prefix='lsmetro_bench_') as d:
        res = _dds_run('globalizer', args, Path(d), env, rate=rate,
                       clouds=args.overload_clouds, linger=2.0)
    acc = accounting(int(res['published'] or 0), res.get('diagnostics', {}))
    return {'factor': args.overload, 'capacity_hz_estimate': capacity_hz, 'rate_hz': rate,
            'received_by_subscriber': len(res['receive_ns']), **acc}


def run(args) -> dict:
    n = int(args.points)
    out = {'points': n}
    print(f'bench globalizer: core timings, {n} points', file=sys.stderr)
    core = _core_in_subprocess(n, args.repeat, args.uncertainty, args.compute_threads)
    out.update({k: core[k] for k in ('core_points_per_s', 'numpy_baseline_points_per_s',
                                     'memcpy_points_per_s')})
    if args.skip_dds:
        out.update({k: None for k in ('end_to_end_points_per_s', 'relay_points_per_s',
                                      'latency_ms_p50', 'latency_ms_p99', 'relay_latency_ms_p50',
                                      'relay_latency_ms_p99', 'dropped')})
    else:
        env = transport_env(args.transport)
        if args.no_malloc_tuning:
            env['LSMETRO_MALLOC_TUNING'] = '0'
        warmup = 2
        with tempfile.TemporaryDirectory(prefix='lsmetro_bench_') as d:
            stats = {}
            for kind in ('relay', 'globalizer'):
                print(f'bench globalizer: {kind} run, {args.clouds} clouds at {args.rate} Hz '
                      f'({args.transport} transport)', file=sys.stderr)
                stats[kind] = _stats(_dds_run(kind, args, Path(d), env), n, warmup)
        g, r = stats['globalizer'], stats['relay']
        out.update({
            'end_to_end_points_per_s': g['points_per_s'],
            'relay_points_per_s': r['points_per_s'],
            'latency_ms_p50': g['p50'], 'latency_ms_p99': g['p99'],
            'relay_latency_ms_p50': r['p50'], 'relay_latency_ms_p99': r['p99'],
            'dropped': g['dropped'],
            'relay_dropped': r['dropped'],
            'drop_reasons': g['drop_reasons'],
            'node_transform_ms_last': g['transform_ms'], 'node_publish_ms_last': g['publish_ms'],
            'foreign_messages': g['foreign'] + r['foreign'],
        })
        if out['foreign_messages']:
            print(f"bench globalizer: warning: {out['foreign_messages']} clouds from another "
                  f"process on ROS_DOMAIN_ID {os.environ.get('ROS_DOMAIN_ID', '0')} were "
                  f"ignored; it shares the machine too: use a domain of your own",
                  file=sys.stderr)
        if args.overload > 0:
            out['overload'] = _overload_run(args, env, g)
    out.update({'core_vs_numpy': core['core_vs_numpy'], 'core_vs_memcpy': core['core_vs_memcpy'],
                'core_ms': core['core_ms'], 'core_max_abs_diff_m': core['core_max_abs_diff_m'],
                'core_kernel': core.get('core_kernel'), 'core_threads': core.get('core_threads'),
                'publish_path': 'rcl (buffer handed to rcl_publish_serialized_message)'
                if _fast_publish_available() else 'rclpy publish_raw',
                'blas_threads': 1, 'load_average_1min': os.getloadavg()[0],
                'rate_hz': args.rate, 'clouds': args.clouds, 'transport': args.transport,
                'malloc_tuning': not args.no_malloc_tuning,
                'uncertainty': args.uncertainty, 'output_precision': args.precision})
    return out


# --- the publisher and subscriber processes -----------------------------------------------

def _pub_main(a) -> int:
    import rclpy
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from sensor_msgs.msg import PointCloud2

    from lsmetro_ros.io.messages import pose_to_msg
    from lsmetro_ros.nodes import _common as C
    from lsmetro_ros.nodes import _dds
    from lsmetro_ros.nodes.globalizer import publish_serialized

    _dds.apply()
    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    try:
        cloud_pub = node.create_publisher(PointCloud2, '/scanner/points', C.qos_subscriber(10))
        pose_pub = node.create_publisher(PoseWithCovarianceStamped, '/tracker/ics_pose',
                                         C.qos_subscriber(1000))
        from std_msgs.msg import String

        info_pub = node.create_publisher(String, '/scanner/info', C.qos_subscriber(100))
        msg = cloud_cdr(make_cloud(a.points), stamp_ns=0)
        t_end = time.monotonic() + a.timeout
        # wait for the whole chain: the middle node and the final subscriber, and (the
        # globalizer) its pose and info subscriptions: a pose or announcement published
        # before they match is gone (volatile), and the accounting would miss the scan
        side = (pose_pub, info_pub) if a.topic == '/global/points' else ()
        while time.monotonic() < t_end and not (
                cloud_pub.get_subscription_count() >= 1
                and all(p.get_subscription_count() >= 1 for p in side)
                and node.count_publishers(a.topic) >= 1 and node.count_subscribers(a.topic) >= 1):
            rclpy.spin_once(node, timeout_sec=0.05)
        # and for the final subscriber's own side of the match (its file): on a loaded
        # machine the loopback discovery can match the far end seconds later, and the first
        # clouds (volatile) were gone before it did (2-6 of 6 in the suite under -n 2)
        while a.ready and not Path(a.ready).exists() and time.monotonic() < t_end:
            time.sleep(0.05)
        time.sleep(1.0)
        T = np.eye(4)
        cov = np.eye(6) * 1e-12
        period = 1.0 / a.rate
        n_pub = 0
        t_next = time.monotonic()
        for _ in range(a.clouds):
            # poses at 200 Hz up to the cloud, then the pose and cloud of the same stamp
            while time.monotonic() < t_next - 0.005:
                pose_pub.publish(pose_to_msg(T, cov, frame_id='tracker_1',
                                             stamp_ns=time.time_ns()))
                time.sleep(0.005)
            while time.monotonic() < t_next:
                time.sleep(0.0005)
            stamp = time.time_ns()
            pose_pub.publish(pose_to_msg(T, cov, frame_id='tracker_1', stamp_ns=stamp))
            struct.pack_into('<iI', msg, 4, stamp // NS, stamp % NS)
            info_pub.publish(String(data=json.dumps({'scan_id': n_pub, 'stamp_ns': stamp,
                                                     'exposure_ns': 0})))
            publish_serialized(cloud_pub, msg)
            n_pub += 1
            t_next += period
        # keep the pose stream alive a little for the last cloud's gate
        for _ in range(40):
            pose_pub.publish(pose_to_msg(T, cov, frame_id='tracker_1', stamp_ns=time.time_ns()))
            time.sleep(0.005)
        print(f'published {n_pub}', file=sys.stderr)
        time.sleep(1.0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _sub_main(a) -> int:
    import rclpy
    from sensor_msgs.msg import PointCloud2

    from lsmetro_ros.nodes import _common as C
    from lsmetro_ros.nodes import _dds
    from lsmetro_ros.nodes._serialized import serialized_take_executor, take_in_place

    _dds.apply()
    rclpy.init()
    node = rclpy.create_node('bench_subscriber')
    ex = serialized_take_executor()
    ex.add_node(node)
    recv, lat, sizes = [], [], []
    foreign = [0]
    t_start = time.time_ns()

    def on_msg(raw):
        now = time.time_ns()
        sec, nsec = struct.unpack_from('<iI', raw, 4)
        if sec * NS + nsec < t_start:    # not from this run's publisher (another process on
            foreign[0] += 1              # the domain: a sim-time cloud, a stale one)
            return
        recv.append(now)
        lat.append(now - (sec * NS + nsec))
        sizes.append(len(raw))

    # the package's in-place raw take, as the relay and globalizer nodes use
    sub = node.create_subscription(PointCloud2, a.topic, on_msg, C.qos_subscriber(10),
                                   raw=True)
    take_in_place(sub)
    diag = {}
    ready = Path(a.result + '.ready') if a.result else None

    def on_diag(msg):
        for st in msg.status:
            if 'globalizer' in st.name:
                diag.clear()
                diag.update({kv.key: kv.value for kv in st.values})

    from diagnostic_msgs.msg import DiagnosticArray

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, C.qos_subscriber(10))
    deadline = time.monotonic() + a.timeout
    idle_end, last = deadline, 0
    try:
        while time.monotonic() < min(deadline, idle_end) and len(recv) < a.clouds:
            ex.spin_once(timeout_sec=0.1)
            if ready is not None and not ready.exists() and sub.get_publisher_count() >= 1:
                ready.write_text('matched')   # the publisher waits for this (--ready)
            if len(recv) != last:     # after the first cloud, stop 5 s after the last one
                last = len(recv)
                idle_end = time.monotonic() + a.idle + 2.0 / a.rate
    finally:
        # the globalizer's last diagnostics (1 s period): once it has taken every
        # announcement (/scanner/info) and settled each (no cloud waiting for its pose,
        # none announced and not yet counted), at most 60 s more; the relay: `linger` s
        def settled():
            n = {k: int(float(v)) for k, v in diag.items()
                 if k in ('announced', 'info_gaps', 'announced_waiting', 'pending')}
            return (n.get('announced', 0) + n.get('info_gaps', 0) >= a.clouds
                    and n.get('announced_waiting', 1) == 0 and n.get('pending', 1) == 0)
        t0 = time.monotonic()
        while time.monotonic() - t0 < a.linger + 60.0 and not (
                settled() or (not diag and time.monotonic() - t0 > a.linger)):
            ex.spin_once(timeout_sec=0.1)
        t1 = time.monotonic() + 1.2     # one more status, counted after the settling
        while time.monotonic() < t1:
            ex.spin_once(timeout_sec=0.1)
        Path(a.result).write_text(json.dumps({'receive_ns': recv, 'latency_ns': lat,
                                              'bytes': sizes, 'diagnostics': diag,
                                              'foreign': foreign[0]}))
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument('--role', choices=['pub', 'sub', 'core'], required=True)
    ap.add_argument('--points', type=int, required=True)
    ap.add_argument('--rate', type=float, default=5.0)
    ap.add_argument('--clouds', type=int, default=1)
    ap.add_argument('--topic', default='/global/points')
    ap.add_argument('--repeat', type=int, default=15)
    ap.add_argument('--uncertainty', default='none')
    ap.add_argument('--threads', type=int, default=None)
    ap.add_argument('--timeout', type=float, default=120.0)
    ap.add_argument('--result')
    ap.add_argument('--ready', help='pub: wait for this file (the subscriber matched)')
    ap.add_argument('--linger', type=float, default=1.5)
    ap.add_argument('--idle', type=float, default=5.0)
    ns = ap.parse_args()
    if ns.role == 'core':
        print(json.dumps(core_timings(ns.points, repeat=ns.repeat, uncertainty=ns.uncertainty,
                                      threads=ns.threads)))
        sys.exit(0)
    sys.exit(_pub_main(ns) if ns.role == 'pub' else _sub_main(ns))
