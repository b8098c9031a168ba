"""Calibration of ``T_ics_scanner``: the papers' methods and the project's own.

Methods (``METHODS``):

* ``conventional`` -- the indirect method RLSHS compares against (Fig. 11): per position
  ``T_tracker_scanner`` and ``T_tracker_ics`` by unweighted SVD registration of the raw
  (repeat-averaged) points, ``T_ics_scanner = T_tracker_ics^-1 T_tracker_scanner`` (eq. 6),
  averaged over the positions.
* ``rlshs-mnct`` -- RLSHS §3: distance-constrained correction of the common points of both
  instruments and of the ICS nests (§3.3, with virtual points, Fig. 6), three-point initial
  transform and the weighted Bursa-Wolf correction (§3.4) of each transform, eq. 7 per
  position, positions combined by their covariances.
* ``igps-tracker`` (M-A) / ``igps-no-tracker`` (M-B) -- the iGPS paper's eq. 1-2, 8-9 and
  eq. 3, 10-12 (see :mod:`lsmetro_ros.core.calib_igps`).
* ``lsmetro`` -- one weighted adjustment of all observations of the run (every fused tracker
  point with its 3x3 covariance, every sphere centre with its covariance, the CMM
  certificates as priors) on SE(3) x R^3, giving the full 6x6 covariance of
  ``T_ics_scanner`` (:class:`~lsmetro_ros.core.lsq.Adjustment`).

This module is the facade: the code lives by concern in

* :mod:`~lsmetro_ros.core.lsq` -- the least-squares engine and the pose/point adjustment;
* :mod:`~lsmetro_ros.core.calib_events` -- a calibration run from its measurement records;
* :mod:`~lsmetro_ros.core.calib_mnct`, :mod:`~lsmetro_ros.core.calib_igps` -- the methods;
* :mod:`~lsmetro_ros.core.calib_metrics` -- the error measures and the truth metrics;
* :mod:`~lsmetro_ros.core.observability` -- the refusal of a poorly determined result.

Every method returns a :class:`CalibrationResult` whose ``report`` holds the paper's error
measure and, given the truth, the errors against it and the CRLB ratio.  A result whose
sigma passes the method's limit (:data:`LIMITS`) is refused with
:class:`~lsmetro_ros.errors.PoorlyDetermined` naming the undetermined direction; with
``accept_poorly_determined`` it is returned with ``poorly_determined`` set to the reason.
"""
from __future__ import annotations

from typing import Any

from lsmetro_ros.core.calib_events import (
    ROLES,
    IgpsData,
    IgpsDwell,
    MnctData,
    MnctPosition,
    igps_data_from_events,
    match_to_nominal,
    mnct_data_from_events,
    payload_role,
    resolve_symmetry,
    scanner_model_from_certificates,
)
from lsmetro_ros.core.calib_igps import calibrate_igps, igps_crlb, igps_paper_error
from lsmetro_ros.core.calib_metrics import (
    LIMITS,
    CalibrationResult,
    paper_error,
    pose_errors,
    truth_errors,
)
from lsmetro_ros.core.calib_mnct import calibrate_mnct, mnct_crlb, scanner_covariance
from lsmetro_ros.core.lsq import Adjustment, AdjustmentResult
from lsmetro_ros.errors import InputError

__all__ = ['METHODS', 'Adjustment', 'AdjustmentResult', 'CalibrationResult', 'MnctPosition',
           'MnctData', 'mnct_data_from_events', 'match_to_nominal', 'calibrate_mnct',
           'calibrate', 'pose_errors', 'IgpsDwell', 'IgpsData', 'igps_data_from_events',
           'calibrate_igps', 'resolve_symmetry', 'scanner_model_from_certificates',
           'scanner_covariance', 'paper_error', 'truth_errors', 'igps_paper_error',
           'igps_crlb', 'mnct_crlb', 'ROLES', 'payload_role', 'LIMITS']

METHODS = ('rlshs-mnct', 'conventional', 'igps-tracker', 'igps-no-tracker', 'lsmetro')


def calibrate(method: str, data, *, truth: dict | None = None, limits: dict | None = None,
              accept_poorly_determined: bool = False) -> CalibrationResult:
    """Dispatch ``method`` on a calibration run (:class:`MnctData` or :class:`IgpsData`);
    ``limits`` override the method's :data:`LIMITS`."""
    kw: dict[str, Any] = {'truth': truth, 'limits': limits,
                          'accept_poorly_determined': accept_poorly_determined}
    if method not in METHODS:
        raise InputError('method', f'one of {METHODS}', method)
    if isinstance(data, MnctData):
        if method.startswith('igps'):
            raise InputError('method', 'an MNCT method for an MNCT run (rlshs-mnct, '
                             'conventional, lsmetro)', method)
        return calibrate_mnct(data, method, **kw)
    return calibrate_igps(data, method, **kw)
