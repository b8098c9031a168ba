"""``laser_tracker``: the simulated laser tracker stations of a scenario, on sim time.

Publishes ``/tracker/measurements`` (sensor_msgs/PointCloud2, frame ``tracker_<k>``: one row per
target measured with x y z, range az el, covariance, sigmas, target_id, station, kind) and
``/tracker/ics_pose`` (geometry_msgs/PoseWithCovarianceStamped, frame ``tracker_<k>``:
T_tracker_k_ics with its REP 103 covariance), plus the tracker's ``/sim/truth/...`` events.

Each event of ``Cell(scenario, seed).events(instrument='tracker')`` is published when
``/clock`` passes its stamp (``header.stamp`` = the event time).  Parameters
(config/params/laser_tracker.yaml):

* ``scenario`` (str, ``'rlshs-field'``): built-in scenario name or YAML path.
* ``seed`` (int, 0): simulation seed (same seed, same measured values).
* ``end_time`` (float, 0.0 s): publish only events up to this sim time; 0 = the whole plan.
* ``depth`` (int, 1000): publisher queue depth (reliable, transient-local).
* ``diagnostics_period`` (float, 1.0 s sim): period of the ``/diagnostics`` status.
* ``use_sim_time`` (bool, true).
"""
from __future__ import annotations

from lsmetro_ros.nodes import _common as C


class LaserTrackerNode(C.SimInstrumentNode):
    """Publishes the laser tracker stations events of the cell."""

    instrument = 'laser_tracker'
    cell_instruments = ('tracker',)

    def __init__(self, *, cell=None, **kwargs):
        super().__init__('laser_tracker', cell=cell, **kwargs)


def main(args=None) -> int:
    return C.run_node(LaserTrackerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
