"""Paper reproductions in simulation (``lsmetro reproduce PAPER``): RLSHS, Chen et al. and
the iGPS paper, each with its headline table against the paper's numbers and a report.

They run the acceptance-test machinery of :mod:`lsmetro_ros.verify` over many seeds; the
``lsmetro verify`` tests of the papers (``lengths``, ``igps``) live here beside them.
"""
