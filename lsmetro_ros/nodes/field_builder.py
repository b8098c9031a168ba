r"""``field_builder``: the large-scale measurement field, from a bag or from live measurements.

With ``bag`` set, the node runs the same build as ``lsmetro field build`` (core/fieldbuild.py,
pipeline/field.py) on that bag once, writes ``field_file`` (and ``report_file``) and publishes the
result.  With ``bag`` empty it collects the GCP rows (kind 0) of ``/tracker/measurements``
and builds when the survey is done: when ``expected_measurements`` rows have arrived, or when
no new GCP row came for ``idle_timeout_s`` (node clock) after at least one per station.

Publishes, latched (transient local, reliable), once the field is built:

* ``/field/stations``: geometry_msgs/PoseArray in ``world_frame``, ``T_world_tracker_<k>`` for
  k = 1..S in order;
* ``/field/station_poses``: one geometry_msgs/PoseWithCovarianceStamped per station (the 6x6
  covariance, REP 103), ``child_frame_id`` not carried: the k-th message is tracker_k;
* ``/field/gcps``: sensor_msgs/PointCloud2 in ``world_frame``, fields ``x y z`` float64 (m),
  ``cov_xx cov_xy cov_xz cov_yy cov_yz cov_zz`` float64 (m^2), ``gcp_id`` uint32;
* ``/field/markers``: visualization_msgs/MarkerArray, a 3-sigma ellipsoid per GCP (ns
  ``gcps``) and per station position (ns ``stations``), enlarged ``marker_scale`` times;
* ``/diagnostics``: the build's state, variance factor, chi-square result, rejections.

``use_sim_time`` defaults to true in live mode (the simulated cell's clock) and stays false
when building from a bag.

Example::

    field_builder --ros-args -p bag:=out/field_bag -p field_file:=out/field.yaml \
        -p scenario:=rlshs-field
"""
from __future__ import annotations

import numpy as np
from rclpy.node import Node

from lsmetro_ros.core.se3 import q_xyzw_from_R
from lsmetro_ros.errors import LsmetroError
from lsmetro_ros.nodes import _common as C

#: core.fieldbuild's METHODS and DATUMS (a test keeps them equal)
METHODS = ('lsmetro', 'rlshs', 'single-constraint', 'best-fit')
DATUMS = ('station1', 'free')

PARAMS = {
    'bag': C.Param('', 'build from this bag once; empty = from the live survey topic',
                   read_only=True),
    'field_file': C.Param('field.yaml', 'field file written (atomically, with provenance)',
                          read_only=True),
    'report_file': C.Param('', 'report JSON written beside the field; empty = none',
                           read_only=True),
    'method': C.Param('lsmetro', 'network adjustment method', read_only=True,
                      choices=METHODS),
    'datum': C.Param('station1', 'datum: station1 fixed, or free (inner constraints, minimum '
                     'trace)', read_only=True, choices=DATUMS),
    'bar_mode': C.Param('observation', 'scale bars as observations or as constraints',
                        read_only=True, choices=('observation', 'constraint')),
    'robust': C.Param('', "robust weights: '' (none) or huber", read_only=True,
                      choices=('', 'huber')),
    'snooping': C.Param(True, 'Baarda data snooping', read_only=True),
    'bars_file': C.Param('', 'bar certificates; empty = certificates.yaml beside the bag',
                         read_only=True),
    'scenario': C.Param('', "a built-in scenario whose published certificates to use",
                        read_only=True),
    'use_truth': C.Param(True, 'compare with truth.yaml beside a simulated bag',
                         read_only=True),
    'world_frame': C.Param('world', 'frame of the published field', read_only=True),
    'measurements_topic': C.Param('/tracker/measurements', 'live: the survey topic',
                                  read_only=True, check=C.TOPIC),
    'expected_measurements': C.Param(0, 'live: build when this many GCP rows arrived; 0 = '
                                     'when the survey is idle', '[0, 1000000000]'),
    'idle_timeout_s': C.Param(30.0, 'live: build after no GCP row came for this long (node '
                              'clock, s)', '(0, 1e6]'),
    'marker_scale': C.Param(50.0, 'ellipsoid magnification in /field/markers', '(0, 1e6]',
                            read_only=True),
}


class FieldBuilder(Node):
    """Builds the field (offline from a bag, or from the live survey) and publishes it."""

    def __init__(self, **kw):
        super().__init__('field_builder', **kw)
        from geometry_msgs.msg import PoseArray, PoseWithCovarianceStamped
        from sensor_msgs.msg import PointCloud2
        from visualization_msgs.msg import MarkerArray

        self.p = C.declare_params(self, PARAMS)
        if not self.p['bag']:
            # live: the survey's clock (sim time in the simulated cell); from a bag the
            # build runs on the wall clock (nothing publishes /clock)
            C.use_sim_time_by_default(self)
        latched = C.qos_subscriber(10, transient_local=True)
        self.pub_stations = self.create_publisher(PoseArray, '/field/stations', latched)
        self.pub_station_poses = self.create_publisher(PoseWithCovarianceStamped,
                                                       '/field/station_poses',
                                                       C.qos_subscriber(100,
                                                                        transient_local=True))
        self.pub_gcps = self.create_publisher(PointCloud2, '/field/gcps', latched)
        self.pub_markers = self.create_publisher(MarkerArray, '/field/markers', latched)
        self.diag = C.Diagnostics(self, 'field')
        self.report = None
        self.failed = None
        self._rows: list = []
        self._last_row_ns = None
        if self.p['bag']:
            self.diag.set(self.diag.OK, f'building from {self.p["bag"]}')
            self._once = self.create_timer(0.1, self._build_from_bag)
        else:
            self.diag.set(self.diag.OK, 'waiting for the survey')
            self.create_subscription(PointCloud2, self.p['measurements_topic'], self._on_rows,
                                     C.qos_subscriber())
            self.create_timer(1.0, self._check_live)
        self.create_timer(2.0, self._publish_diag)

    # ------------------------------------------------------------------ building
    def _options(self) -> dict:
        return dict(method=self.p['method'], datum=self.p['datum'],
                    bar_mode=self.p['bar_mode'], robust=self.p['robust'] or None,
                    snooping=bool(self.p['snooping']))

    def _build_from_bag(self) -> None:
        self._once.cancel()
        from lsmetro_ros.pipeline.field import build_bag

        try:
            rep = build_bag(self.p['bag'], self.p['field_file'],
                            report=self.p['report_file'] or None,
                            bars=self.p['bars_file'] or None,
                            scenario=self.p['scenario'] or None, truth=self.p['use_truth'],
                            progress=lambda s: self.get_logger().info(s), **self._options())
        except LsmetroError as e:
            self._fail(str(e))
            return
        self._publish_field(rep)

    def _on_rows(self, msg) -> None:
        from lsmetro_ros.io.messages import cloud_from_msg

        arr = cloud_from_msg(msg)
        if 'kind' not in (arr.dtype.names or ()):
            return
        arr = arr[arr['kind'] == 0]
        if arr.size:
            self._rows.append(arr)
            self._last_row_ns = self.get_clock().now().nanoseconds
            self.diag.count('gcp_rows', int(arr.size))

    def _check_live(self) -> None:
        if self.report is not None or self.failed is not None or not self._rows:
            return
        n = sum(a.size for a in self._rows)
        exp = int(self.p['expected_measurements'])
        idle = (self.get_clock().now().nanoseconds - self._last_row_ns) / 1e9
        stations = len({int(s) for a in self._rows for s in a['station']})
        if (exp > 0 and n >= exp) or (exp <= 0 and stations >= 2
                                      and idle >= float(self.p['idle_timeout_s'])):
            self._build_live()

    def _build_live(self) -> None:
        from lsmetro_ros.core.fieldbuild import (
            build_field,
            measurements_from_rows,
            rows_from_payloads,
        )
        from lsmetro_ros.io.extrinsics import write_field
        from lsmetro_ros.io.fileio import provenance, write_json_atomic
        from lsmetro_ros.pipeline.field import field_from_build, load_calibrations

        try:
            meas = measurements_from_rows(rows_from_payloads(self._rows),
                                          source=self.p['measurements_topic'])
            cals, src = load_calibrations(None, bars=self.p['bars_file'] or None,
                                          scenario=self.p['scenario'] or None,
                                          warn=lambda s: self.get_logger().warning(s))
            fbr = build_field(meas, cals, progress=lambda s: self.get_logger().info(s),
                              **self._options())
            prov = provenance(f'field_builder (live) --method {fbr.method} '
                              f'--datum {fbr.datum}')
            prov.update({'bar_calibration': src, 'topic': self.p['measurements_topic']})
            write_field(self.p['field_file'], field_from_build(fbr, prov))
            rep = dict(fbr.report, provenance=prov, field_file=self.p['field_file'])
            if self.p['report_file']:
                write_json_atomic(self.p['report_file'], rep)
        except LsmetroError as e:
            self._fail(str(e))
            return
        self._publish_field(rep)

    def _fail(self, message: str) -> None:
        self.failed = message
        self.get_logger().error(message)
        self.diag.set(self.diag.ERROR, message)
        self.diag.publish()

    # ------------------------------------------------------------------ publishing
    def _publish_field(self, rep: dict) -> None:
        from geometry_msgs.msg import Pose, PoseArray

        from lsmetro_ros.io.extrinsics import read_field
        from lsmetro_ros.io.messages import cloud_to_msg, pose_to_msg

        fld = read_field(self.p['field_file'])
        self.report = rep
        stamp = self.get_clock().now()
        frame = self.p['world_frame']
        names = sorted(fld.stations, key=lambda n: int(n.split('_')[-1]))
        pa = PoseArray()
        pa.header.frame_id = frame
        pa.header.stamp = stamp.to_msg()
        for n in names:
            T = fld.T_world(n)
            p = Pose()
            p.position.x, p.position.y, p.position.z = (float(v) for v in T[:3, 3])
            q = q_xyzw_from_R(T[:3, :3])
            p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = \
                (float(v) for v in q)
            pa.poses.append(p)
        self.pub_stations.publish(pa)
        for n in names:
            self.pub_station_poses.publish(pose_to_msg(fld.T_world(n), fld.stations[n].covariance,
                                                       frame_id=frame,
                                                       stamp_ns=stamp.nanoseconds))
        self.pub_gcps.publish(cloud_to_msg(gcps_array(fld), frame_id=frame,
                                           stamp_ns=stamp.nanoseconds))
        self.pub_markers.publish(self._markers(fld, names, stamp.to_msg()))
        self.diag.values.update(stations=len(names), gcps=len(fld.gcps),
                                variance_factor=rep.get('variance_factor'),
                                chi2_test_passed=rep.get('chi2_test_passed'),
                                rejected=len(rep.get('rejected', [])),
                                field_file=self.p['field_file'])
        level = self.diag.OK if rep.get('chi2_test_passed') else self.diag.WARN
        self.diag.set(level, f'field built: {len(names)} stations, {len(fld.gcps)} GCPs, '
                             f'variance factor {rep.get("variance_factor", 0):.3f}')
        self.diag.publish()
        self.get_logger().info(f'field published and written to {self.p["field_file"]}')

    def _markers(self, fld, names, stamp):
        from lsmetro_ros.io.markers import ellipsoid_markers

        items = [('gcps', int(i), x, c, (0.2, 0.8, 0.2, 0.8))
                 for i, (x, c) in sorted(fld.gcps.items())]
        items += [('stations', n_, fld.T_world(n)[:3, 3], fld.stations[n].covariance[:3, :3],
                   (0.9, 0.2, 0.2, 0.8)) for n_, n in enumerate(names, start=1)]
        return ellipsoid_markers(items, frame_id=self.p['world_frame'], stamp=stamp,
                                 scale=float(self.p['marker_scale']))

    def _publish_diag(self) -> None:
        self.diag.publish()


def gcps_array(fld) -> np.ndarray:
    """Structured array of the ``/field/gcps`` PointCloud2 layout from a Field."""
    from lsmetro_ros.io.markers import points_with_covariance

    items = sorted(fld.gcps.items())
    return points_with_covariance(
        [x for _, (x, _) in items], np.array([c for _, (_, c) in items]).reshape(-1, 3, 3),
        {'gcp_id': ('u4', [i for i, _ in items])})


def main(args=None) -> int:
    return C.run_node(FieldBuilder, args)


if __name__ == '__main__':
    raise SystemExit(main())
