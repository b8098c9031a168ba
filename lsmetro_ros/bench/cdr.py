"""CDR parsing: the hand-written parsers of core/cdr.py against rosbags' deserializer.

``lsmetro bench cdr --json`` prints one JSON object: for a serialised PointCloud2 of
``--points`` points and a PoseWithCovarianceStamped, the median time (µs) of

* ``ours``: :func:`lsmetro_ros.core.cdr.parse_pointcloud2_cdr` (+ a zero-copy numpy view of
  the data) / :func:`~lsmetro_ros.core.cdr.parse_pose_cdr`;
* ``rosbags``: ``Typestore.deserialize_cdr`` (its data array is a zero-copy view too);

and ``rosbags_over_ours`` (how many times longer rosbags takes). The globalizer keeps the
hand-written parsers only where this ratio is well above 1 (docs/globalizer.md).
"""
from __future__ import annotations

import time

import numpy as np


def add_arguments(parser) -> None:
    parser.add_argument('--points', type=int, default=1_000_000, help='points of the cloud')
    parser.add_argument('--repeat', type=int, default=200, help='timed repeats')


def _median_us(fn, repeat: int) -> float:
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) * 1e6


def run(args) -> dict:
    from lsmetro_ros.bench.globalizer import cloud_cdr, make_cloud
    from lsmetro_ros.core import cdr
    from lsmetro_ros.io.bag import typestore

    ts = typestore()
    cloud = bytes(cloud_cdr(make_cloud(int(args.points)), stamp_ns=123_000_000_007))
    pose = cdr.pose_with_covariance_cdr(stamp_ns=5, frame_id='tracker_1', T=np.eye(4),
                                        covariance=np.eye(6) * 1e-10)
    view = memoryview(cloud)

    def ours_cloud():
        h = cdr.parse_pointcloud2_cdr(view)
        return np.frombuffer(view, np.uint8, h.data_nbytes, h.data_offset)

    def rosbags_cloud():
        return ts.deserialize_cdr(cloud, 'sensor_msgs/msg/PointCloud2').data

    def ours_pose():
        return cdr.parse_pose_cdr(pose)

    def rosbags_pose():
        return ts.deserialize_cdr(pose, 'geometry_msgs/msg/PoseWithCovarianceStamped')

    # same answers before timing
    m = ts.deserialize_cdr(cloud, 'sensor_msgs/msg/PointCloud2')
    h = cdr.parse_pointcloud2_cdr(cloud)
    assert (h.width, h.point_step, [f.name for f in h.fields]) == \
        (m.width, m.point_step, [f.name for f in m.fields])
    rosbags_zero_copy = bool(np.shares_memory(m.data, np.frombuffer(cloud, np.uint8)))
    out = {'points': int(args.points), 'cloud_bytes': len(cloud)}
    for name, a, b in (('cloud', ours_cloud, rosbags_cloud), ('pose', ours_pose, rosbags_pose)):
        t_ours, t_rb = _median_us(a, args.repeat), _median_us(b, args.repeat)
        out[name] = {'ours_us': t_ours, 'rosbags_us': t_rb, 'rosbags_over_ours': t_rb / t_ours}
    out['cloud']['rosbags_data_zero_copy'] = rosbags_zero_copy
    return out
