"""Drop accounting of the globalizer's core (issue 10: "Count clouds lost ... <= 1 %
unaccounted"): every cloud announced on ``/scanner/info`` is counted exactly once, as
``published`` or under one ``dropped_<reason>``, whatever the order and timing of the
announcements, the clouds (on time, late, never, before their announcement, out of order,
malformed) and the poses (queue overflows, expiry).

A 10-minute soak once counted 5541 more clouds than were sent: a cloud counted ``lost``
(announced, not received within 2 ``max_wait``) that then arrived late was counted a second
time (``queue_full``, ``no_pose`` or ``published``). Synthetic, in-process, no DDS."""
import heapq

import numpy as np
import pytest

from lsmetro_ros.core.cdr import FieldInfo, build_pointcloud2_cdr
from lsmetro_ros.core.globalizer import Extrinsics, Globalizer, GlobalizerConfig

NS = 1_000_000_000
MS = 1_000_000
Q = [0.0, 0.0, 0.0, 1.0]
XYZ = [FieldInfo('x', 0, 7), FieldInfo('y', 4, 7), FieldInfo('z', 8, 7)]
FATES = ('on_time', 'late', 'never', 'before_info', 'malformed', 'wrong_frame', 'very_late')


def _cloud(stamp_ns, frame='scanner'):
    msg, data = build_pointcloud2_cdr(stamp_ns=stamp_ns, frame_id=frame, fields=XYZ,
                                      n_points=4, point_step=12)
    data[:] = np.arange(data.size, dtype=np.uint8) % 7
    return bytes(msg)


def _run(seed, n_clouds=150, max_wait=1.0):
    """Replay one random interleaving; returns (core, fates, published stamps)."""
    rng = np.random.default_rng(seed)
    out = []
    core = Globalizer(Extrinsics(np.eye(4), np.eye(6) * 1e-12,
                                 {'tracker_1': (np.eye(4), np.eye(6) * 1e-12)}),
                      GlobalizerConfig(max_pose_gap_ns=200 * MS,
                                       max_pending=int(rng.integers(1, 6)),
                                       max_pose_lead_ns=None),
                      emit=lambda g: out.append(g.stamp_ns))
    period = float(rng.uniform(0.02, 0.15))
    pose_delay = float(rng.uniform(0.0, 1.5))      # slow poses: clouds wait, queue overflows
    events, fates, k = [], [], 0

    def at(t, kind, arg):
        nonlocal k
        heapq.heappush(events, (t, k, kind, arg))
        k += 1

    t_end = n_clouds * period
    for i in range(n_clouds):
        t = i * period
        stamp = int(t * NS)
        fate = FATES[rng.choice(len(FATES), p=[.4, .15, .1, .1, .05, .05, .15])]
        fates.append(fate)
        t_info = t + float(rng.uniform(0, 0.05))
        arrive = {'on_time': t + float(rng.uniform(0, 0.3)),    # out of order within 0.3 s
                  'late': t + float(rng.uniform(2.2, 4.0)) * max_wait,
                  'very_late': t + float(rng.uniform(5, 20)) * max_wait,
                  'before_info': t_info - float(rng.uniform(0.001, 0.5)),
                  'malformed': t + 0.01, 'wrong_frame': t + 0.01}.get(fate)
        at(t_info, 'info', (stamp, i))
        if arrive is not None:
            raw = _cloud(stamp, 'other' if fate == 'wrong_frame' else 'scanner')
            at(arrive, 'cloud', raw[:40] if fate == 'malformed' else raw)
    for j in range(int((t_end + 25 * max_wait) / 0.01)):
        at(j * 0.01 + pose_delay, 'pose', j * 10 * MS)
    for j in range(int((t_end + 25 * max_wait) / 0.05)):
        at(j * 0.05, 'expire', None)
    while events:
        t, _, kind, arg = heapq.heappop(events)
        if kind == 'info':
            core.set_exposure(arg[0], 0, t_arrival=t, scan_id=arg[1])
        elif kind == 'cloud':
            core.add_cloud(arg, t_arrival=t)
        elif kind == 'pose':
            core.add_pose(arg, 'tracker_1', [0, 0, 0], Q, np.eye(6) * 1e-10)
        else:
            core.expire(t, max_wait)
    core.flush()
    return core, fates, out


@pytest.mark.parametrize('seed', range(16))
def test_every_cloud_counted_exactly_once(seed):
    core, fates, out = _run(seed)
    c = core.counters
    assert len(out) == len(set(out)), 'a cloud published twice'
    assert c['announced'] == len(fates) and c.get('info_gaps', 0) == 0
    drops = {k: v for k, v in c.items() if k.startswith('dropped_') and v}
    assert c['published'] + core.cloud_drops() == len(fates), (c, fates.count('never'))
    assert all(v >= 0 for v in c.values())
    # a cloud never received is lost; one received is never lost
    assert c.get('dropped_lost', 0) == fates.count('never'), drops
    assert not core.pending and not core.announced


def test_late_cloud_after_lost_is_moved_not_counted_twice():
    """The soak's case, by hand: announced, counted lost after 2 max_wait, then arriving."""
    out = []
    core = Globalizer(Extrinsics(np.eye(4), np.eye(6) * 1e-12,
                                 {'tracker_1': (np.eye(4), np.eye(6) * 1e-12)}),
                      GlobalizerConfig(max_pending=1, max_pose_lead_ns=None),
                      emit=out.append)
    core.set_exposure(NS, 0, t_arrival=0.0)
    core.expire(2.5, 1.0)
    assert core.counters['dropped_lost'] == 1
    core.add_cloud(_cloud(NS), t_arrival=3.0)
    assert core.counters['dropped_lost'] == 0 and core.counters['late_after_lost'] == 1
    core.add_cloud(_cloud(2 * NS), t_arrival=3.1)        # pushes the first out: queue_full
    core.flush()
    assert core.counters['published'] + core.cloud_drops() == 2
    assert core.counters['dropped_queue_full'] == 1


def test_sustainable_rate_is_the_median_not_the_last_cloud():
    from lsmetro_ros.bench.soak import sustainable_rate

    # the last cloud was quick (4.8 ms: 207 Hz), the median of the probe's 50 ms: 20 Hz
    diag = {'transform_ms': '4.0', 'publish_ms': '0.83', 'cloud_ms_median': '50.0'}
    assert sustainable_rate(diag) == pytest.approx(20.0)
    assert sustainable_rate({'transform_ms': '40', 'publish_ms': '10'}) == pytest.approx(20.0)
    assert sustainable_rate({}) is None


@pytest.mark.ros
def test_node_loads_its_point_loop_before_subscribing(tmp_path, monkeypatch):
    """Else the first clouds wait in the DDS queue for the compiler and are lost."""
    rclpy = pytest.importorskip('rclpy')
    from rclpy.parameter import Parameter

    from lsmetro_ros.io.extrinsics import (
        Calibration,
        Field,
        Station,
        write_calibration,
        write_field,
    )
    from lsmetro_ros.nodes import globalizer as N

    calib, fld = tmp_path / 'c.yaml', tmp_path / 'f.yaml'
    write_calibration(calib, Calibration(np.eye(4), np.eye(6) * 1e-12, method='test'))
    write_field(fld, Field({'tracker_1': Station('tracker_1', np.eye(4), np.eye(6) * 1e-12)},
                           method='test'))
    order = []
    warm_up, create = N._affine_jit.warm_up, N.GlobalizerNode.create_subscription
    monkeypatch.setattr(N._affine_jit, 'warm_up', lambda: (order.append('warm_up'),
                                                           warm_up())[1])
    monkeypatch.setattr(N.GlobalizerNode, 'create_subscription',
                        lambda self, *a, **k: (order.append(a[1]),
                                               create(self, *a, **k))[1])
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = N.GlobalizerNode(context=ctx, parameter_overrides=[
            Parameter('calibration_file', value=str(calib)),
            Parameter('field_file', value=str(fld))])
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    # (rclpy's own /clock subscription of use_sim_time comes first: no clouds there)
    assert order.index('warm_up') < order.index('/scanner/points'), order
    assert order.index('warm_up') < order.index('/scanner/info'), order
