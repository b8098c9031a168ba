"""``feature_node``: sphere and hole centres (RLSHS §5.5, Table 8) from the global clouds.

Subscribes ``/global/points`` (PointCloud2 in ``world``) and ``/global/scanner_pose``
(PoseWithCovarianceStamped, the ``T_world_scanner`` of each cloud, same stamp).  In each
cloud it fits sphere centres (``sphere_radius_m``) or, when there is none, the centre of a
circular hole in a plane patch; adds the pose part of the covariance; associates the fits
of one feature across clouds and fuses them (core/feature_map.py).  Publishes, latched
(transient local), after every update:

* ``/features/spheres`` and ``/features/holes``: PointCloud2 in ``world``, fields
  ``x y z`` float64 (m), ``cov_xx cov_xy cov_xz cov_yy cov_yz cov_zz`` float64 (m^2),
  ``radius`` float64 (m), ``n_obs`` uint32, ``feature_id`` uint32;
* ``/features/markers``: MarkerArray, one 3-sigma ellipsoid per feature (scaled up
  ``marker_scale`` times so a person can see it).

With ``calibration_file`` and ``field_file`` (and ``station`` for a multi-station field)
the shared calibration/field part of the covariance is kept apart, so that more looks at a
feature never make it look better known than the calibration and the field allow.

Example::

    feature_node --ros-args -p sphere_radius_m:=0.00635 -p use_sim_time:=true
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np
from rclpy.node import Node

from lsmetro_ros.core.feature_map import FeatureMap, common_pose_covariance, fit_cloud_features
from lsmetro_ros.errors import LsmetroError
from lsmetro_ros.nodes import _common as C

PARAMS = {
    'cloud_topic': C.Param('/global/points', 'the world-frame clouds', read_only=True,
                           check=C.TOPIC),
    'pose_topic': C.Param('/global/scanner_pose', 'T_world_scanner of each cloud (same stamp)',
                          read_only=True, check=C.TOPIC),
    'sphere_radius_m': C.Param(0.00635, 'nominal sphere radius (m); 0 = no spheres', '[0, 1]'),
    'detect_holes': C.Param(True, 'fit a hole centre in a plane patch when no sphere is '
                            'found'),
    'hole_radius_max_m': C.Param(0.0135, 'larger holes are refused (m)', '(0, 1]'),
    'scanner_sigma_m': C.Param(0.0, 'per-point noise of the fits (m); 0 = a posteriori',
                               '[0, 1]'),
    'gate_m': C.Param(0.002, 'association distance between looks at one feature (m)',
                      '(0, 1]', read_only=True),
    'calibration_file': C.Param('', 'with field_file: keep the shared calibration part of '
                                'the covariance apart', read_only=True),
    'field_file': C.Param('', 'the field of the pose stream', read_only=True),
    'station': C.Param('', 'field station of the pose stream; empty = the first',
                       read_only=True),
    'world_frame': C.Param('world', 'frame of the published features', read_only=True),
    'marker_scale': C.Param(50.0, 'ellipsoid magnification in /features/markers', '(0, 1e6]'),
}


class FeatureNode(Node):
    """Fits, associates and fuses key local features of the global clouds."""

    def __init__(self, **kw):
        super().__init__('feature_node', **kw)
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from sensor_msgs.msg import PointCloud2
        from visualization_msgs.msg import MarkerArray

        C.use_sim_time_by_default(self)
        self.p = C.declare_params(self, PARAMS)
        self.map = FeatureMap(gate_m=float(self.p['gate_m']))
        self.calib = self.station = None
        self._load_extrinsics()
        self._poses: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._clouds: OrderedDict[int, object] = OrderedDict()
        latched = C.qos_subscriber(10, transient_local=True)
        self.pub_spheres = self.create_publisher(PointCloud2, '/features/spheres', latched)
        self.pub_holes = self.create_publisher(PointCloud2, '/features/holes', latched)
        self.pub_markers = self.create_publisher(MarkerArray, '/features/markers', latched)
        self.create_subscription(PointCloud2, self.p['cloud_topic'], self._on_cloud,
                                 C.qos_subscriber(50))
        self.create_subscription(PoseWithCovarianceStamped, self.p['pose_topic'],
                                 self._on_pose, C.qos_subscriber(200))
        self.diag = C.Diagnostics(self, 'features')
        # health goes out on wall time: it must not stop when the sim clock does
        from rclpy.clock import Clock, ClockType

        self.create_timer(1.0, self._publish_diag, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.processed = 0

    def _load_extrinsics(self) -> None:
        from lsmetro_ros.io.extrinsics import read_calibration, read_field

        if self.p['calibration_file']:
            c = read_calibration(self.p['calibration_file'])
            self.calib = (c.T_ics_scanner, c.covariance)
        if self.p['field_file']:
            f = read_field(self.p['field_file'], world_frame=self.p['world_frame'])
            name = self.p['station'] or next(iter(f.stations))
            if name not in f.stations:
                raise LsmetroError(f'{self.p["field_file"]}: no station {name!r} '
                                   f'(has {", ".join(f.stations)})')
            st = f.stations[name]
            self.station = (st.T_world_station, st.covariance)

    def _on_pose(self, msg) -> None:
        from lsmetro_ros.io.messages import pose_from_msg, stamp_to_ns

        t = stamp_to_ns(msg.header.stamp)
        self._poses[t] = pose_from_msg(msg)
        while len(self._poses) > 200:
            self._poses.popitem(last=False)
        self._drain()

    def _on_cloud(self, msg) -> None:
        from lsmetro_ros.io.messages import stamp_to_ns

        self._clouds[stamp_to_ns(msg.header.stamp)] = msg
        while len(self._clouds) > 50:
            self._clouds.popitem(last=False)
            self.diag.count('dropped_no_pose')
        self._drain()

    def _drain(self) -> None:
        for t in [t for t in self._clouds if t in self._poses]:
            msg = self._clouds.pop(t)
            T, cov6 = self._poses[t]
            try:
                self._process(msg, T, cov6)
            except LsmetroError as e:  # a bad cloud is counted, never fatal
                self.diag.count('dropped_bad_cloud')
                self.get_logger().warning(f'cloud at {t} ns: {e}')

    def _process(self, msg, T_world_scanner, cov_world_scanner) -> None:
        from lsmetro_ros.io.messages import cloud_from_msg
        from lsmetro_ros.io.pointcloud2 import structured_xyz

        pts = structured_xyz(cloud_from_msg(msg))
        sigma = float(self.p['scanner_sigma_m']) or None
        fits = fit_cloud_features(pts, sphere_radius=float(self.p['sphere_radius_m']) or None,
                                  detect_holes=bool(self.p['detect_holes']),
                                  hole_radius_max=float(self.p['hole_radius_max_m']),
                                  scanner_sigma=sigma)
        self.processed += 1
        if not fits:
            self.diag.count('clouds_without_feature')
            return
        common6 = common_pose_covariance(
            T_world_scanner,
            T_ics_scanner=None if self.calib is None else self.calib[0],
            cov_ics_scanner=None if self.calib is None else self.calib[1],
            T_world_station=None if self.station is None else self.station[0],
            cov_world_station=None if self.station is None else self.station[1])
        self.map.add_cloud(fits, T_world_scanner, cov_world_scanner, cov_common6=common6)
        for f in fits:
            self.diag.count(f'fits_{f.kind}')
        self._publish(msg.header.stamp)

    def _publish(self, stamp) -> None:
        from lsmetro_ros.io.messages import cloud_to_msg, stamp_to_ns

        t = stamp_to_ns(stamp)
        for kind, pub in (('sphere', self.pub_spheres), ('hole', self.pub_holes)):
            feats = [f for f in self.map.features() if f.kind == kind]
            arr = features_array(feats)
            pub.publish(cloud_to_msg(arr, frame_id=self.p['world_frame'], stamp_ns=t))
            self.diag.published(pub.topic_name)     # announced: the recorder's accounting
        self.pub_markers.publish(self._markers(stamp))
        self.diag.published(self.pub_markers.topic_name)

    def _markers(self, stamp):
        from lsmetro_ros.io.markers import ellipsoid_markers

        items = [(f.kind, f.feature_id, f.centre, f.cov,
                  (1.0, 0.4, 0.1, 0.8) if f.kind == 'sphere' else (0.1, 0.6, 1.0, 0.8))
                 for f in self.map.features()]
        return ellipsoid_markers(items, frame_id=self.p['world_frame'], stamp=stamp,
                                 scale=float(self.p['marker_scale']))

    def _publish_diag(self) -> None:
        self.diag.values.update(features=len(self.map), clouds=self.processed)
        self.diag.set(self.diag.OK, f'{len(self.map)} features from {self.processed} clouds')
        self.diag.publish(stamp_ns=self.get_clock().now().nanoseconds)


def features_array(features) -> np.ndarray:
    """Structured array (the /features/* PointCloud2 layout) of fused features."""
    from lsmetro_ros.io.markers import points_with_covariance

    return points_with_covariance(
        [f.centre for f in features], np.array([f.cov for f in features]).reshape(-1, 3, 3),
        {'radius': ('f8', [f.radius for f in features]),
         'n_obs': ('u4', [f.n_obs for f in features]),
         'feature_id': ('u4', [f.feature_id for f in features])})


def main(args=None) -> int:
    return C.run_node(FeatureNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
