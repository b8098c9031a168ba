"""The ROS topic names of docs/interfaces.md, for the layers above io/ (pipeline, verify,
reproduce) that read them from bags or event lists; io/messages.TOPIC_TYPES gives their
message types.  core/ never sees a topic name."""
from __future__ import annotations

CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'
TRACKER_MEASUREMENTS = '/tracker/measurements'
TRACKER_ICS_POSE = '/tracker/ics_pose'
IGPS_RECEIVERS = '/igps/receivers'
IGPS_SENSOR_POSE = '/igps/sensor_pose'
SCANNER_POINTS = '/scanner/points'
SCANNER_INFO = '/scanner/info'
AGV_ODOM = '/agv/odom'
ROBOT_FLANGE_POSE = '/robot/flange_pose'
ROBOT_MOVING = '/robot/moving'
GLOBAL_POINTS = '/global/points'
GLOBAL_SCANNER_POSE = '/global/scanner_pose'
FEATURES_SPHERES = '/features/spheres'
FEATURES_HOLES = '/features/holes'
FEATURES_MARKERS = '/features/markers'

#: the pose streams a scanner cloud can be globalized with (tracker, or iGPS)
POSE_TOPICS = (TRACKER_ICS_POSE, IGPS_SENSOR_POSE)

#: Topic -> role of a calibration run's records (core/calib_events.py ``ROLES``): core takes
#: role-keyed records, the caller maps its topics.
CALIBRATION_STREAMS: dict[str, str] = {
    TRACKER_MEASUREMENTS: 'tracker_measurements',
    SCANNER_POINTS: 'scanner_points',
    ROBOT_MOVING: 'robot_moving',
    IGPS_RECEIVERS: 'igps_receivers',
}
