"""Helpers shared by the tests that go through DDS (all of them marked ``ros``).

Imported as ``from _dds import ...`` (pytest puts ``test/`` on ``sys.path``). Everything
here imports rclpy lazily, so that a module importing it still collects without ROS.
"""
import os
import subprocess
import sys
import time

import numpy as np

from lsmetro_ros.core.se3 import make_transform
from lsmetro_ros.io.extrinsics import Calibration, Field, Station, write_calibration, write_field

#: The field and calibration that :func:`write_files` writes: station 1 at x = 10 m, the
#: scanner 0.1 m along the ICS's z axis.
T_WORLD_TRACKER = make_transform(np.eye(3), [10.0, 0.0, 0.0])
T_ICS_SCANNER = make_transform(np.eye(3), [0.0, 0.0, 0.1])


def env():
    """The environment for a node subprocess: this test process's, DDS kept on loopback
    (conftest has set the worker's ``ROS_DOMAIN_ID``), output unbuffered."""
    e = dict(os.environ, PYTHONUNBUFFERED='1')
    e.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return e


def write_files(d, *, dz=0.1):
    """A calibration (``T_ics_scanner`` a shift of ``dz`` along z) and a one-station field
    file in ``d``, both with tiny covariances; returns their paths."""
    calib, field = d / 'calib.yaml', d / 'field.yaml'
    write_calibration(calib, Calibration(make_transform(np.eye(3), [0, 0, dz]),
                                         np.eye(6) * 1e-12, method='test'))
    write_field(field, Field({'tracker_1': Station('tracker_1', T_WORLD_TRACKER,
                                                   np.eye(6) * 1e-12)}, method='test'))
    return calib, field


def start_globalizer(calib, field, *extra):
    """A globalizer process on wall time with short periods and gaps (fast tests)."""
    cmd = [sys.executable, '-m', 'lsmetro_ros.nodes.globalizer', '--ros-args',
           '-p', f'calibration_file:={calib}', '-p', f'field_file:={field}',
           '-p', 'use_sim_time:=false', '-p', 'diagnostics_period_s:=0.2',
           '-p', 'max_wait_s:=0.5', '-p', 'reload_check_period_s:=0.2',
           '-p', 'max_pose_gap_s:=0.1', *extra]
    return subprocess.Popen(cmd, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def spin_until(executor, cond, timeout=20.0) -> bool:
    """Spin ``executor`` until ``cond()`` holds or ``timeout`` seconds passed; ``cond()``."""
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    return bool(cond())
