"""Benchmarks behind ``lsmetro bench NAME --json``.

A module ``lsmetro_ros/bench/<name>.py`` defines ``add_arguments(parser)`` and
``run(args) -> dict``; the dict is printed as one JSON object.  Benchmarks measure ratios
against a baseline in the same run, since this machine is shared and noisy.
"""
