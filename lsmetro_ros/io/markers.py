"""Points with covariance as PointCloud2 layouts, and uncertainty ellipsoids as markers.

Shared by the nodes that publish estimated points (``field_builder``: GCPs and stations;
``feature_node``: key features).
"""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from lsmetro_ros.core.se3 import q_xyzw_from_R

#: The PointCloud2 field names of a 3x3 covariance (m^2) and the matrix entries they hold.
COV_FIELDS = ('cov_xx', 'cov_xy', 'cov_xz', 'cov_yy', 'cov_yz', 'cov_zz')
COV_INDEX = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def points_with_covariance(points, covariances,
                           extra: dict[str, tuple[str, np.ndarray]] | None = None) -> np.ndarray:
    """Packed structured array: ``x y z`` float64 (m), ``cov_*`` float64 (m^2), then the
    ``extra`` columns ``{name: (numpy format, (N,) values)}`` in order.

    points : (N, 3); covariances : (N, 3, 3).
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cov = np.asarray(covariances, dtype=np.float64).reshape(-1, 3, 3)
    extra = extra or {}
    dt = np.dtype([('x', 'f8'), ('y', 'f8'), ('z', 'f8')] + [(c, 'f8') for c in COV_FIELDS]
                  + [(k, fmt) for k, (fmt, _) in extra.items()])
    arr = np.zeros(pts.shape[0], dtype=dt)
    arr['x'], arr['y'], arr['z'] = pts.T
    for name, (a, b) in zip(COV_FIELDS, COV_INDEX, strict=True):
        arr[name] = cov[:, a, b]
    for k, (_, values) in extra.items():
        arr[k] = values
    return arr


def ellipsoid_markers(items: Iterable[tuple[str, int, np.ndarray, np.ndarray,
                                            tuple[float, float, float, float]]], *,
                      frame_id: str, stamp, scale: float = 1.0, k_sigma: float = 3.0):
    """``visualization_msgs/MarkerArray`` of k-sigma ellipsoids.

    items : ``(namespace, id, centre (3,) m, covariance (3, 3) m^2, rgba)`` each;
    scale : magnification of the ellipsoid (so that a person can see micrometres).
    """
    from visualization_msgs.msg import Marker, MarkerArray

    out = MarkerArray()
    for ns, mid, centre, cov, rgba in items:
        w, V = np.linalg.eigh(np.asarray(cov, dtype=np.float64))
        if np.linalg.det(V) < 0:
            V[:, 0] = -V[:, 0]
        m = Marker()
        m.header.frame_id = frame_id
        m.header.stamp = stamp
        m.ns, m.id, m.type, m.action = ns, int(mid), Marker.SPHERE, Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in centre)
        (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
         m.pose.orientation.w) = (float(v) for v in q_xyzw_from_R(V))
        m.scale.x, m.scale.y, m.scale.z = (
            max(float(2 * k_sigma * scale * np.sqrt(max(v, 0.0))), 1e-4) for v in w)
        m.color.r, m.color.g, m.color.b, m.color.a = (float(c) for c in rgba)
        out.markers.append(m)
    return out
