format: lsmetro-instrument
version: 1
type: laser_tracker
model: FARO Laser Tracker Xi (ADM)
source: >-
  Chen et al. section 2.1: ADM uncertainty 10 um + 1.1 um/m (verified by NIM, CDjx2008-0782).
  The paper gives no angular figure; the transverse 18 um + 3 um/m is the FARO Xi data sheet
  value (assumption). Read as MPE = 2 sigma.
coverage_k: 2
range:
  mode: adm
  mpe_const_m: 10.0e-6
  mpe_per_m: 1.1e-6
angle:
  mpe_const_m: 18.0e-6   # transverse, at the target
  mpe_per_m: 3.0e-6
limits:
  min_range_m: 0.5
  max_range_m: 35.0
  max_elevation_deg: 60.0
timing:
  point_time_s: 2.0
  ics_point_time_s: 0.5
  slew_s: 0.5
