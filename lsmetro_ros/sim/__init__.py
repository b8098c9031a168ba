"""Seeded, deterministic simulation of the metrology cell (scene and instruments). No rclpy.

* :mod:`~lsmetro_ros.sim.scenario` -- scenario and instrument files (``load_scenario``,
  ``list_scenarios``, ``load_instrument``), validated on load;
* :mod:`~lsmetro_ros.sim.scene` -- sphere, plane patch with holes, cylinder; vectorised ray
  casting and line of sight (usable outside the simulation);
* :mod:`~lsmetro_ros.sim.tracker`, :mod:`~lsmetro_ros.sim.igps`,
  :mod:`~lsmetro_ros.sim.scanner`, :mod:`~lsmetro_ros.sim.robot` -- the instrument models;
* :mod:`~lsmetro_ros.sim.cell` -- ``Cell(scenario, seed=...)``: truth, one RNG stream per
  instrument, time-ordered events.

See docs/sim.md.
"""
