"""Fault injection into the globalizer's core (issue 10, "The live nodes cannot be stopped by
input"): an empty cloud, a future pose, a clock jump back, a restarted pose stream, duplicate
and overlapping fields, two stations on one pose topic. Each was observed to kill or brick
the globalizer before; here each must be counted by name and leave it working."""
import numpy as np
import pytest

from lsmetro_ros.core.cdr import FieldInfo, build_pointcloud2_cdr, parse_pointcloud2_cdr
from lsmetro_ros.core.globalizer import Extrinsics, Globalizer, GlobalizerConfig
from lsmetro_ros.core.se3 import make_transform

NS = 1_000_000_000
MS = 1_000_000
Q = [0.0, 0.0, 0.0, 1.0]
XYZ = [FieldInfo('x', 0, 7), FieldInfo('y', 4, 7), FieldInfo('z', 8, 7)]


def _cloud(stamp_ns, n=5, *, fields=XYZ, point_step=12, width=None, height=1):
    """A serialised PointCloud2 of n points (or width x height, for the empty ones)."""
    msg, data = build_pointcloud2_cdr(stamp_ns=stamp_ns, frame_id='scanner', fields=fields,
                                      n_points=n, point_step=point_step)
    data[:] = np.arange(data.size, dtype=np.uint8) % 7    # small finite floats or zeros
    msg = bytearray(msg)
    if width is not None:       # rewrite height/width (header: stamp, frame_id, then these)
        h = parse_pointcloud2_cdr(bytes(msg))
        pos = 12 + 4 + len(h.frame_id) + 1
        pos += (-(pos - 4)) % 4
        msg[pos:pos + 8] = np.array([height, width], dtype='<u4').tobytes()
    return bytes(msg)


class Rig:
    def __init__(self, stations=('tracker_1',), **cfg):
        self.ext = Extrinsics(np.eye(4), np.eye(6) * 1e-12,
                              {s: (make_transform(np.eye(3), [10.0 * k, 0, 0]),
                                   np.eye(6) * (1e-12 if k == 0 else 1e-6))
                               for k, s in enumerate(stations)})
        self.out, self.drops, self.resets = [], [], []
        self.core = Globalizer(self.ext, GlobalizerConfig(max_pose_gap_ns=100 * MS, **cfg),
                               emit=self.out.append, on_drop=lambda r, d: self.drops.append(r),
                               on_reset=self.resets.append)

    def pose(self, t_ns, frame='tracker_1', x=0.0, now_ns=None):
        return self.core.add_pose(t_ns, frame, [x, 0, 0], Q, np.eye(6) * 1e-10, now_ns=now_ns)


@pytest.mark.parametrize('width, height', [(0, 1), (5, 0), (0, 0)])
def test_empty_cloud_is_published_empty(width, height):
    r = Rig()
    r.pose(0)
    assert r.core.add_cloud(_cloud(10 * MS, n=0, width=width, height=height))
    r.pose(20 * MS)
    assert [g.n_points for g in r.out] == [0] and not r.drops
    assert r.core.counters['empty'] == 1 and r.core.counters['published'] == 1
    r.core.add_cloud(_cloud(30 * MS))        # and the next cloud goes through
    r.pose(40 * MS)
    assert [g.n_points for g in r.out] == [0, 5]


def test_empty_cloud_offline_globalize(tmp_path):
    """`lsmetro globalize` on a bag with an empty cloud between two good ones."""
    from lsmetro_ros.cli.globalize import globalize_bag
    from lsmetro_ros.core.cdr import pose_with_covariance_cdr
    from lsmetro_ros.io.bag import BagWriter
    from lsmetro_ros.io.extrinsics import (
        Calibration,
        Field,
        Station,
        write_calibration,
        write_field,
    )

    calib, field = tmp_path / 'c.yaml', tmp_path / 'f.yaml'
    write_calibration(calib, Calibration(np.eye(4), np.eye(6) * 1e-12, method='test'))
    write_field(field, Field({'tracker_1': Station('tracker_1', np.eye(4), np.eye(6) * 1e-12)},
                             method='test'))
    bag = tmp_path / 'in'
    with BagWriter(bag) as w:
        w.add_topic('/scanner/points', 'sensor_msgs/msg/PointCloud2')
        w.add_topic('/tracker/ics_pose', 'geometry_msgs/msg/PoseWithCovarianceStamped')
        for k in range(8):
            t = NS + k * 10 * MS
            w.write_raw('/tracker/ics_pose', t, pose_with_covariance_cdr(
                stamp_ns=t, frame_id='tracker_1', T=np.eye(4), covariance=np.eye(6) * 1e-10))
            if k in (1, 3, 5):
                w.write_raw('/scanner/points', t + 5 * MS,
                            _cloud(t + 5 * MS, n=0 if k == 3 else 4, width=0 if k == 3 else None))
    rep = globalize_bag(bag, tmp_path / 'out', calib=calib, field=field, progress=False)
    assert rep['counters']['published'] == 3 and rep['counters']['empty'] == 1, rep['counters']


def test_future_pose_is_rejected_and_never_buffered():
    r = Rig()
    now = 100 * NS
    r.pose(now - 10 * MS, now_ns=now)
    assert not r.pose(now + 3600 * NS, now_ns=now)       # an hour ahead
    assert r.drops == ['pose_future'] and len(r.core.poses) == 1
    assert r.pose(now + 500 * MS, now_ns=now)           # within max_pose_lead (1 s)
    assert r.pose(now + 550 * MS, now_ns=now + 550 * MS)   # later poses still accepted
    assert r.drops == ['pose_future'] and len(r.core.poses) == 3
    r2 = Rig()                       # before the fix: every later pose out of order, bricked
    for k in range(5):
        r2.pose(now + k * 10 * MS, now_ns=now + k * 10 * MS)
        if k == 1:
            r2.pose(now + 3600 * NS, now_ns=now)
            r2.core.add_cloud(_cloud(now + 15 * MS))
    assert len(r2.out) == 1 and r2.drops == ['pose_future']


def test_clock_jump_back_resets_buffer_and_pending():
    r = Rig()
    r.core.observe_clock(50 * NS)
    for k in range(3):
        r.pose(50 * NS + k * 10 * MS)
    r.core.add_cloud(_cloud(50 * NS + 40 * MS))      # waits for a pose after it
    assert len(r.core.pending) == 1
    assert r.core.observe_clock(10 * NS)             # sim /clock goes back 40 s
    assert len(r.core.poses) == 0 and not r.core.pending
    assert r.drops == ['clock_reset'] and r.core.counters['resets'] == 1
    assert 'jumped back by 40.000 s' in r.resets[0]
    for k in range(3):                               # the new time line works at once
        r.pose(10 * NS + k * 10 * MS)
    r.core.add_cloud(_cloud(10 * NS + 5 * MS))
    assert len(r.out) == 1 and r.drops == ['clock_reset']
    assert not r.core.observe_clock(10 * NS + 30 * MS)   # forward: nothing


def test_pose_stream_jump_back_resets_even_without_a_clock():
    """Offline (no clock): a pose stream that restarts further back than the history kept
    (a bag played again) resets instead of making every later pose pose_out_of_order."""
    r = Rig()
    for k in range(3):
        r.pose(500 * NS + k * 10 * MS)
    assert not r.pose(500 * NS - 500 * MS) and r.drops == ['pose_out_of_order']  # a stray one
    for k in range(3):
        assert r.pose(100 * NS + k * 10 * MS)
    assert r.core.counters['resets'] == 1
    r.core.add_cloud(_cloud(100 * NS + 5 * MS))
    assert len(r.out) == 1


@pytest.mark.parametrize('fields, reason', [
    ([FieldInfo('x', 0, 7), FieldInfo('x', 4, 7), FieldInfo('y', 4, 7), FieldInfo('z', 8, 7)],
     'duplicate_field'),
    ([FieldInfo('x', 0, 7), FieldInfo('y', 0, 7), FieldInfo('z', 0, 7)], 'overlapping_fields'),
    (XYZ + [FieldInfo('rgb', 6, 2, 3)], 'overlapping_fields'),      # spans y and z
    ([FieldInfo('x', 0, 8), FieldInfo('y', 4, 7), FieldInfo('z', 8, 7)], 'overlapping_fields'),
])
def test_duplicate_or_overlapping_fields_are_refused_by_name(fields, reason):
    r = Rig()
    r.pose(0)
    assert not r.core.add_cloud(_cloud(5 * MS, fields=fields, point_step=16))
    r.pose(10 * MS)
    assert r.drops == [reason] and not r.out


def test_two_stations_interleaved_on_one_topic():
    """Two trackers measuring the same ICS, their poses interleaved: each cloud goes out
    once, with one station's poses only (never a blend), the more precise one."""
    r = Rig(stations=('tracker_1', 'tracker_2'))
    for k in range(10):
        r.pose(k * 10 * MS, 'tracker_1', x=1.0)
        r.pose(k * 10 * MS + 1, 'tracker_2', x=-9.0)   # both give world x = 1
        if k in (3, 6):
            r.core.add_cloud(_cloud(k * 10 * MS + 5 * MS))
    assert not r.drops and [g.station for g in r.out] == ['tracker_1', 'tracker_1']
    assert all(abs(g.T_world_scanner[0, 3] - 1.0) < 1e-12 for g in r.out)
    r1 = Rig(stations=('tracker_1', 'tracker_2'))     # only tracker_2 has poses there
    for k in range(5):
        r1.pose(k * 10 * MS, 'tracker_1')
    for k in range(5, 10):
        r1.pose(k * 10 * MS + 1, 'tracker_2', x=-9.0)
    r1.core.add_cloud(_cloud(75 * MS))
    assert [g.station for g in r1.out] == ['tracker_2'] and not r1.drops
