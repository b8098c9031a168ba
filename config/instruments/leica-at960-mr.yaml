format: lsmetro-instrument
version: 1
type: laser_tracker
model: Leica AT960-MR
source: >-
  RLSHS paper (Sensors 2025, 25, 7518) section 5.1: full-range accuracy +-(0.015 mm + 6 ppm x L),
  angular accuracy 1.7 arcsec, range 80 m, +-145 deg tilt. Read as MPE = 2 sigma.
coverage_k: 2          # the MPE values below are k * sigma
range:
  mode: ifm            # absolute interferometer (AIFM)
  mpe_const_m: 15.0e-6
  mpe_per_m: 6.0e-6
angle:
  mpe_arcsec: 1.7      # azimuth and elevation each
limits:
  min_range_m: 0.8
  max_range_m: 80.0
  max_elevation_deg: 145.0
timing:
  point_time_s: 2.0      # a stationary (averaged) point of the field survey
  ics_point_time_s: 0.5  # one ICS nest while following the scanner (lock + measure)
  slew_s: 0.5            # turning to the next target
