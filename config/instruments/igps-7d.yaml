format: lsmetro-instrument
version: 1
type: igps
model: 7D Metrology iGPS (transmitters with two rotating fan planes, i5IS receivers)
source: >-
  iGPS paper (Han et al., Sensors 2024, 24, 6114) section 2.1 (two rotating laser planes and a
  strobe give each receiver azimuth and elevation; >= 2 transmitters position a receiver) and
  Table 1 (receiver 3D errors 16-69 um, mean 47 um). The fan timing noise below is tuned to
  reproduce Table 1 in a 10 x 10 x 5 m volume with 4 transmitters (test/test_sim_igps.py);
  it is a 1-sigma value (coverage_k 1).
coverage_k: 1
transmitter:
  fan_tilt_deg: 30.0
  min_range_m: 1.0
  max_range_m: 40.0
noise:
  fan_angle_arcsec: 1.66
output_rate_hz: 10.0
