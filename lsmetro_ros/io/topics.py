"""The package's topic names for the core consumers that take plain, role-keyed records.

Core does not know ROS topic names (docs/conventions.md, layers): a caller that reads a bag
or the simulation's events maps each topic to the role its records play in the consumer.
"""
from __future__ import annotations

#: Topic -> role of a calibration run's records (core/calib_events.py ``ROLES``).
CALIBRATION_STREAMS: dict[str, str] = {
    '/tracker/measurements': 'tracker_measurements',
    '/scanner/points': 'scanner_points',
    '/robot/moving': 'robot_moving',
    '/igps/receivers': 'igps_receivers',
}
