"""numpy / core types <-> ROS 2 messages, at the ROS boundary only.

Readers (``*_from_msg``) are duck-typed: they take an rclpy message or a message that
``rosbags`` deserialised, since both carry the same attribute names.  Writers
(``*_to_msg``) build rclpy messages; the message packages are imported lazily inside them, so
importing this module pulls in no ROS package.

Payloads (what the simulation's events carry, what :func:`payload_to_msg` takes and
:func:`payload_from_msg` returns), per message type:

* ``sensor_msgs/msg/PointCloud2``: a dict with ``'frame_id'`` and the points, either as a
  structured array under ``'cloud'`` (or ``'points'``) or as one (N,) array per field
  (``x y z cov_xx ... target_id``; other keys are ignored).  :func:`payload_from_msg`
  returns all three views: ``'cloud'`` and ``'points'`` (the structured array) and one
  column view per field.
* ``geometry_msgs/msg/PoseWithCovarianceStamped``: ``{'frame_id': parent, 'T': 4x4
  T_parent_child (m), 'covariance': 6x6 (REP 103, parent-frame perturbation, m and rad)}``;
  ``'child_frame_id'`` is not carried by the message (read back from :data:`CHILD_FRAMES`).
* ``nav_msgs/msg/Odometry``: as the pose plus ``'child_frame_id'`` and optional ``'twist'``
  (6,) and ``'twist_covariance'`` 6x6.
* ``std_msgs/msg/String``: a dict (sent as JSON) or a str.
* ``std_msgs/msg/Bool``: ``{'data': bool}`` (a bare bool is accepted).
* ``rosgraph_msgs/msg/Clock``: an int (ns).

Time is integer nanoseconds throughout (``stamp_ns``).
"""
from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from lsmetro_ros.core.plain import json_default as _json_default
from lsmetro_ros.errors import InputError
from lsmetro_ros.io.pointcloud2 import cloud_array, fields_from_dtype

POINTCLOUD2 = 'sensor_msgs/msg/PointCloud2'
POSE_COV = 'geometry_msgs/msg/PoseWithCovarianceStamped'
ODOMETRY = 'nav_msgs/msg/Odometry'
STRING = 'std_msgs/msg/String'
BOOL = 'std_msgs/msg/Bool'
CLOCK = 'rosgraph_msgs/msg/Clock'
DIAGNOSTICS = 'diagnostic_msgs/msg/DiagnosticArray'

#: The message type of every topic of docs/interfaces.md.
TOPIC_TYPES: dict[str, str] = {
    '/clock': CLOCK,
    '/tracker/measurements': POINTCLOUD2,
    '/tracker/ics_pose': POSE_COV,
    '/igps/receivers': POINTCLOUD2,
    '/igps/sensor_pose': POSE_COV,
    '/scanner/points': POINTCLOUD2,
    '/scanner/info': STRING,
    '/agv/odom': ODOMETRY,
    '/robot/flange_pose': POSE_COV,
    '/robot/moving': BOOL,
    '/global/points': POINTCLOUD2,
    '/global/scanner_pose': POSE_COV,
    '/diagnostics': DIAGNOSTICS,
}

#: Child frame of the pose topics (not carried by PoseWithCovarianceStamped).
CHILD_FRAMES: dict[str, str] = {
    '/tracker/ics_pose': 'ics',
    '/igps/sensor_pose': 'ics',
    '/robot/flange_pose': 'flange',
    '/global/scanner_pose': 'scanner',
    '/sim/truth/scanner_pose': 'scanner',
}

_NS = 1_000_000_000


# --- time ---------------------------------------------------------------------------------

def stamp_to_ns(stamp) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time`` (rclpy or rosbags)."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def ns_to_stamp(t_ns: int):
    """A ``builtin_interfaces.msg.Time`` for ``t_ns`` (integer ns, >= 0)."""
    from builtin_interfaces.msg import Time

    t_ns = int(t_ns)
    if t_ns < 0:
        raise InputError('t_ns', 'a time >= 0 ns', t_ns)
    return Time(sec=t_ns // _NS, nanosec=t_ns % _NS)


def message_type_name(msg_or_class) -> str:
    """``'pkg/msg/Name'`` of an rclpy message (instance or class)."""
    cls = msg_or_class if isinstance(msg_or_class, type) else type(msg_or_class)
    pkg = cls.__module__.split('.')[0]
    return f'{pkg}/msg/{cls.__name__}'


def message_class(msgtype: str):
    """The rclpy message class of ``'pkg/msg/Name'`` (imports the message package)."""
    import importlib

    parts = msgtype.split('/')
    if len(parts) != 3 or parts[1] != 'msg':
        raise InputError('msgtype', "'pkg/msg/Name'", repr(msgtype))
    try:
        return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError):
        raise InputError('msgtype', 'an installed message type', repr(msgtype)) from None


# --- PointCloud2 --------------------------------------------------------------------------

def cloud_to_msg(points: np.ndarray, *, frame_id: str, stamp_ns: int):
    """``sensor_msgs.msg.PointCloud2`` (height 1, dense) of a structured array (N,).

    The array's dtype (packed or padded) is the cloud layout: itemsize is ``point_step``.
    """
    from sensor_msgs.msg import PointCloud2, PointField

    points = np.asarray(points)
    if points.dtype.names is None or points.ndim != 1:
        raise InputError('points', 'a 1-D structured array', f'{points.dtype} {points.shape}')
    msg = PointCloud2()
    msg.header.frame_id = str(frame_id)
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.height = 1
    msg.width = int(points.shape[0])
    msg.fields = [PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
                  for f in fields_from_dtype(points.dtype)]
    msg.is_bigendian = False
    msg.point_step = int(points.dtype.itemsize)
    msg.row_step = msg.point_step * msg.width
    msg.is_dense = True
    msg.data = np.ascontiguousarray(points).tobytes()
    return msg


def cloud_from_msg(msg) -> np.ndarray:
    """Structured array (width*height,) viewing a PointCloud2's data (rclpy or rosbags)."""
    data = msg.data
    if not isinstance(data, np.ndarray):
        data = memoryview(data)
    return cloud_array(msg.fields, int(msg.point_step), data, int(msg.width), int(msg.height),
                       is_bigendian=bool(msg.is_bigendian))


# --- poses --------------------------------------------------------------------------------

def _check_cov6(cov, name: str) -> np.ndarray:
    cov = np.asarray(cov, dtype=np.float64)
    if cov.shape == (36,):
        cov = cov.reshape(6, 6)
    if cov.shape != (6, 6):
        raise InputError(name, 'a 6x6 covariance', f'shape {cov.shape}')
    return cov


def fast_q_xyzw_from_R(R) -> tuple[float, float, float, float]:
    """``q_xyzw`` (w >= 0) of a 3x3 rotation, Shepperd's method in scalar math.

    Same result as :func:`lsmetro_ros.core.se3.q_xyzw_from_R` (a test checks it) at a
    fraction of the cost for one matrix (scipy's per-call overhead dominated publishing).
    """
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(R, dtype=np.float64).tolist()
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2.0
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2.0
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = math.sqrt(1.0 + m22 - m00 - m11) * 2.0
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return x / n, y / n, z / n, w / n


def fast_R_from_q_xyzw(x: float, y: float, z: float, w: float, *, tol: float = 1e-6
                       ) -> np.ndarray:
    """3x3 rotation of a unit quaternion (scalar math; as :func:`core.se3.R_from_q_xyzw`,
    which a test checks).  A quaternion whose norm is off by more than ``tol`` is refused."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or abs(n - 1.0) > tol:
        raise InputError('q_xyzw', 'a finite unit quaternion', f'norm {n:.9g}')
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _fill_pose(pose_msg, T) -> None:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise InputError('T', 'a 4x4 transform', f'shape {T.shape}')
    q = fast_q_xyzw_from_R(T[:3, :3])
    pose_msg.position.x, pose_msg.position.y, pose_msg.position.z = (float(v) for v in T[:3, 3])
    (pose_msg.orientation.x, pose_msg.orientation.y, pose_msg.orientation.z,
     pose_msg.orientation.w) = (float(v) for v in q)


def _pose_T(pose_msg) -> np.ndarray:
    p, o = pose_msg.position, pose_msg.orientation
    T = np.eye(4)
    T[:3, :3] = fast_R_from_q_xyzw(float(o.x), float(o.y), float(o.z), float(o.w))
    T[:3, 3] = (p.x, p.y, p.z)
    return T


def pose_to_msg(T_parent_child, covariance, *, frame_id: str, stamp_ns: int):
    """``geometry_msgs.msg.PoseWithCovarianceStamped`` of ``T_parent_child`` (4x4, m) and its
    6x6 covariance (REP 103, parent-frame perturbation); ``frame_id`` is the parent frame."""
    from geometry_msgs.msg import PoseWithCovarianceStamped

    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = str(frame_id)
    msg.header.stamp = ns_to_stamp(stamp_ns)
    _fill_pose(msg.pose.pose, T_parent_child)
    msg.pose.covariance = _check_cov6(covariance, 'covariance').ravel()
    return msg


def pose_from_msg(msg) -> tuple[np.ndarray, np.ndarray]:
    """``(T_parent_child 4x4, covariance 6x6)`` of a PoseWithCovariance(Stamped) message."""
    pwc = msg.pose if hasattr(msg, 'header') else msg
    return _pose_T(pwc.pose), np.asarray(pwc.covariance, dtype=np.float64).reshape(6, 6).copy()


def odom_to_msg(T_parent_child, covariance, *, frame_id: str, child_frame_id: str,
                stamp_ns: int, twist=None, twist_covariance=None):
    """``nav_msgs.msg.Odometry``: pose of ``child_frame_id`` in ``frame_id`` with covariance,
    optional twist (6,) (m/s, rad/s, child frame) and its 6x6 covariance."""
    from nav_msgs.msg import Odometry

    msg = Odometry()
    msg.header.frame_id = str(frame_id)
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.child_frame_id = str(child_frame_id)
    _fill_pose(msg.pose.pose, T_parent_child)
    msg.pose.covariance = _check_cov6(covariance, 'covariance').ravel()
    if twist is not None:
        v = np.asarray(twist, dtype=np.float64).reshape(6)
        (msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.linear.z,
         msg.twist.twist.angular.x, msg.twist.twist.angular.y,
         msg.twist.twist.angular.z) = (float(x) for x in v)
    if twist_covariance is not None:
        msg.twist.covariance = _check_cov6(twist_covariance, 'twist_covariance').ravel()
    return msg


def odom_from_msg(msg) -> dict[str, Any]:
    """Payload dict of an Odometry message (see the module docstring)."""
    T, cov = pose_from_msg(msg.pose)
    tw = msg.twist.twist
    return {
        'frame_id': msg.header.frame_id, 'child_frame_id': msg.child_frame_id,
        'T': T, 'covariance': cov,
        'twist': np.array([tw.linear.x, tw.linear.y, tw.linear.z,
                           tw.angular.x, tw.angular.y, tw.angular.z]),
        'twist_covariance': np.asarray(msg.twist.covariance, dtype=np.float64).reshape(6, 6),
    }


# --- diagnostics --------------------------------------------------------------------------

def diagnostics_to_msg(statuses: list[dict[str, Any]], *, stamp_ns: int):
    """``diagnostic_msgs.msg.DiagnosticArray`` from dicts ``{name, level (0 OK, 1 WARN,
    2 ERROR, 3 STALE), message, hardware_id, values: {key: value}}``."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    for s in statuses:
        st = DiagnosticStatus()
        st.level = bytes([int(s.get('level', 0))])
        st.name = str(s.get('name', ''))
        st.message = str(s.get('message', ''))
        st.hardware_id = str(s.get('hardware_id', ''))
        st.values = [KeyValue(key=str(k), value=str(v)) for k, v in s.get('values', {}).items()]
        msg.status.append(st)
    return msg


def diagnostics_from_msg(msg) -> list[dict[str, Any]]:
    """The status dicts of a DiagnosticArray (inverse of :func:`diagnostics_to_msg`)."""
    out = []
    for st in msg.status:
        level = st.level
        level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
        out.append({'name': st.name, 'level': int(level), 'message': st.message,
                    'hardware_id': st.hardware_id,
                    'values': {kv.key: kv.value for kv in st.values}})
    return out


# --- generic payloads ---------------------------------------------------------------------

def infer_msgtype(topic: str, payload: Any) -> str:
    """The message type of ``topic`` (table above), else guessed from the payload's form."""
    if topic in TOPIC_TYPES:
        return TOPIC_TYPES[topic]
    if isinstance(payload, (bool, np.bool_)):
        return BOOL
    if isinstance(payload, np.ndarray) and payload.dtype.names:
        return POINTCLOUD2
    if isinstance(payload, dict):
        if _is_cloud_payload(payload):
            return POINTCLOUD2
        if 'T' in payload and 'child_frame_id' in payload and 'twist' in payload:
            return ODOMETRY
        if 'T' in payload:
            return POSE_COV
        return STRING
    if isinstance(payload, str):
        return STRING
    raise InputError(f'payload of {topic}', 'a cloud, pose, odometry, dict, str or bool',
                     type(payload).__name__)


def _is_cloud_payload(payload: dict) -> bool:
    for key in ('cloud', 'points'):
        v = payload.get(key)
        if isinstance(v, np.ndarray) and v.dtype.names:
            return True
    return all(isinstance(payload.get(k), np.ndarray) for k in ('x', 'y', 'z'))


def cloud_of_payload(payload: dict) -> np.ndarray:
    """The structured (N,) array of a cloud payload (``'cloud'``, ``'points'`` or columns)."""
    for key in ('cloud', 'points'):
        v = payload.get(key)
        if isinstance(v, np.ndarray) and v.dtype.names:
            return v
    cols = {k: np.asarray(v) for k, v in payload.items()
            if isinstance(v, np.ndarray) and v.ndim == 1}
    if not all(k in cols for k in ('x', 'y', 'z')):
        raise InputError('cloud payload', "'cloud', 'points' or (N,) columns x, y, z",
                         sorted(payload))
    n = cols['x'].shape[0]
    bad = [k for k, v in cols.items() if v.shape[0] != n]
    if bad:
        raise InputError(f'cloud payload columns {bad}', f'{n} rows each', 'other lengths')
    out = np.empty(n, dtype=[(k, v.dtype.newbyteorder('<')) for k, v in cols.items()])
    for k, v in cols.items():
        out[k] = v
    return out


def payload_to_msg(msgtype: str, payload: Any, *, stamp_ns: int):
    """The rclpy message of a simulation payload (forms in the module docstring)."""
    if msgtype == POINTCLOUD2:
        if not isinstance(payload, dict):
            raise InputError('payload', "a dict with 'frame_id' and the points",
                             type(payload).__name__)
        return cloud_to_msg(cloud_of_payload(payload), frame_id=payload['frame_id'],
                            stamp_ns=stamp_ns)
    if msgtype == POSE_COV:
        return pose_to_msg(payload['T'], payload['covariance'], frame_id=payload['frame_id'],
                           stamp_ns=stamp_ns)
    if msgtype == ODOMETRY:
        return odom_to_msg(payload['T'], payload['covariance'], frame_id=payload['frame_id'],
                           child_frame_id=payload['child_frame_id'], stamp_ns=stamp_ns,
                           twist=payload.get('twist'),
                           twist_covariance=payload.get('twist_covariance'))
    if msgtype == STRING:
        from std_msgs.msg import String

        text = payload if isinstance(payload, str) else json.dumps(
            payload, default=_json_default, sort_keys=True)
        return String(data=text)
    if msgtype == BOOL:
        from std_msgs.msg import Bool

        return Bool(data=bool(payload['data'] if isinstance(payload, dict) else payload))
    if msgtype == CLOCK:
        from rosgraph_msgs.msg import Clock

        return Clock(clock=ns_to_stamp(int(payload)))
    raise InputError('msgtype', 'a payload message type of io/messages.py', repr(msgtype))


def payload_from_msg(msgtype: str, msg, *, topic: str | None = None) -> Any:
    """The payload form (module docstring) of an rclpy or rosbags message of ``msgtype``."""
    if msgtype == POINTCLOUD2:
        cloud = cloud_from_msg(msg)
        out = {name: cloud[name] for name in cloud.dtype.names}
        out.update({'frame_id': msg.header.frame_id, 'cloud': cloud, 'points': cloud})
        return out
    if msgtype == POSE_COV:
        T, cov = pose_from_msg(msg)
        out = {'frame_id': msg.header.frame_id, 'T': T, 'covariance': cov}
        if topic in CHILD_FRAMES:
            out['child_frame_id'] = CHILD_FRAMES[topic]
        return out
    if msgtype == ODOMETRY:
        return odom_from_msg(msg)
    if msgtype == STRING:
        try:
            return json.loads(msg.data)
        except ValueError:
            return msg.data
    if msgtype == BOOL:
        return {'data': bool(msg.data)}
    if msgtype == CLOCK:
        return stamp_to_ns(msg.clock)
    if msgtype == DIAGNOSTICS:
        return diagnostics_from_msg(msg)
    raise InputError('msgtype', 'a payload message type of io/messages.py', repr(msgtype))


def header_stamp_ns(msg) -> int | None:
    """``header.stamp`` in ns of a message that has a header, else None."""
    header = getattr(msg, 'header', None)
    return None if header is None else stamp_to_ns(header.stamp)
