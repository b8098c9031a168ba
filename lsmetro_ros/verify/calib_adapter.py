"""Calibration runs for the reproductions, through the calibration pipeline when it exists.

Returns ``{method: (T_ics_scanner 4x4, cov 6x6, report dict)}``; the report's
``per_position_mm`` maps ``position1..3`` to the paper's mean calibration error (mm).
"""
from __future__ import annotations

from lsmetro_ros.verify import common as cm


def rlshs_calibrations(seed: int, cfg: dict, say) -> tuple[dict, list[str]]:
    if not cm.available('core.calibration'):
        return {}, ['not available: calibration pipeline (lsmetro_ros/core/calibration.py)']
    return {}, ['not available: calibration pipeline API not wired yet']
