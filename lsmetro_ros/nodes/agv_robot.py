"""``agv_robot``: the simulated AGV and robot of a scenario, on sim time.

Publishes ``/agv/odom`` (nav_msgs/Odometry, ``world`` -> ``agv``, the AGV's own
centimetre-class odometry), ``/robot/flange_pose`` (geometry_msgs/PoseWithCovarianceStamped,
frame ``agv``: the robot's own T_agv_flange, 0.3 mm absolute) and ``/robot/moving``
(std_msgs/Bool), plus the ``/sim/truth/...`` poses of the plan.

Each event of ``Cell(scenario, seed).events(instrument='agv_robot')`` and of
``events(instrument='truth')`` (the ground truth of the plan, only on ``/sim/truth/...``) is
published when ``/clock`` passes its stamp (``header.stamp`` = the event time).  Parameters
(config/params/agv_robot.yaml):

* ``scenario`` (str, ``'rlshs-field'``): built-in scenario name or YAML path.
* ``seed`` (int, 0): simulation seed (same seed, same measured values).
* ``end_time`` (float, 0.0 s): publish only events up to this sim time; 0 = the whole plan.
* ``depth`` (int, 1000): publisher queue depth (reliable, transient-local).
* ``diagnostics_period`` (float, 1.0 s sim): period of the ``/diagnostics`` status.
* ``publish_truth`` (bool, true): publish the ``/sim/truth/...`` events.
* ``use_sim_time`` (bool, true).
"""
from __future__ import annotations

from typing import ClassVar

from lsmetro_ros.nodes import _common as C


class AgvRobotNode(C.SimInstrumentNode):
    """Publishes the AGV and robot events of the cell."""

    instrument = 'agv_robot'
    cell_instruments = ('agv_robot', 'truth')
    extra_params: ClassVar[dict[str, C.Param]] = {
        'publish_truth': C.Param(True, 'publish the /sim/truth/... events (the ground truth of '
                                 'the plan)', read_only=True)}

    def __init__(self, *, cell=None, **kwargs):
        super().__init__('agv_robot', cell=cell, **kwargs)

    def selected_instruments(self) -> tuple[str, ...]:
        """The AGV + robot, and the truth stream when ``publish_truth`` is set."""
        return self.cell_instruments if self.params['publish_truth'] else ('agv_robot',)


def main(args=None) -> int:
    return C.run_node(AgvRobotNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
