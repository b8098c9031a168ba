"""Offline pipelines from a bag or a simulated cell to result files: the field build and the
iGPS alignment (field.py), the calibration (calibrate.py), their studies over seeds, and the
files a simulated bag carries besides its recording (simulate.py).  cli/ parses arguments
and prints; the nodes (field_builder) call the same functions.
"""
