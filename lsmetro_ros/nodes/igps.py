"""``igps``: the simulated iGPS of a scenario, on sim time.

Publishes ``/igps/receivers`` (sensor_msgs/PointCloud2, frame ``igps``: receiver x y z,
covariance, receiver_id, sensor_id) and ``/igps/sensor_pose``
(geometry_msgs/PoseWithCovarianceStamped, frame ``igps``: the i5IS sensor frame ``ics``),
plus the iGPS' ``/sim/truth/...`` events.

Each event of ``Cell(scenario, seed).events(instrument='igps')`` is published when
``/clock`` passes its stamp (``header.stamp`` = the event time).  Parameters
(config/params/igps.yaml):

* ``scenario`` (str, ``'rlshs-field'``): built-in scenario name or YAML path.
* ``seed`` (int, 0): simulation seed (same seed, same measured values).
* ``end_time`` (float, 0.0 s): publish only events up to this sim time; 0 = the whole plan.
* ``depth`` (int, 1000): publisher queue depth (reliable, transient-local).
* ``diagnostics_period`` (float, 1.0 s sim): period of the ``/diagnostics`` status.
* ``use_sim_time`` (bool, true).
"""
from __future__ import annotations

from lsmetro_ros.nodes import _common as C


class IgpsNode(C.SimInstrumentNode):
    """Publishes the iGPS events of the cell."""

    instrument = 'igps'
    cell_instruments = ('igps',)

    def __init__(self, *, cell=None, **kwargs):
        super().__init__('igps', cell=cell, **kwargs)


def main(args=None) -> int:
    return C.run_node(IgpsNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
