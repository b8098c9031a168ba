format: lsmetro-instrument
version: 1
type: igps
model: 7D Metrology iGPS (transmitters with two rotating fan planes, i5IS receivers)
source: >-
  iGPS paper (Han et al., Sensors 2024, 24, 6114) section 2.1 (two rotating laser planes and a
  strobe give each receiver azimuth and elevation; >= 2 transmitters position a receiver) and
  Table 1 (3D errors of static measurements at 10 positions after the tracker alignment,
  16-69 um, mean 47 um). Two parts, 1 sigma (coverage_k 1): fan_angle_arcsec is the white
  timing noise of each hit (new every epoch; the single-epoch receiver error it gives, ~47 um,
  was the whole model before); systematic_fan_angle_arcsec is a constant error of each fan's
  angle (plane tilt / strobe-zero calibration), fixed for an installation, which averaging
  does not remove. Table 1 is of static measurements and the paper's Table 2 STD (6.5 um)
  bounds their random part, so the constant part carries Table 1: it is tuned so that
  static (50-epoch) measurements at check points in the 10 x 10 x 5 m volume, after a
  best-fit alignment on the 4 monuments, have a mean 3D error of ~47 um
  (test/test_sim_igps.py).
coverage_k: 1
transmitter:
  fan_tilt_deg: 30.0
  min_range_m: 1.0
  max_range_m: 40.0
noise:
  fan_angle_arcsec: 1.66
  systematic_fan_angle_arcsec: 2.9
output_rate_hz: 10.0
