# Reproduction of the iGPS paper (Han et al., Sensors 2024, 24, 6114) and `lsmetro verify igps`.
format: lsmetro-verify
version: 1
paper: iGPS
igps:
  scenario: igps-cal
  mpe_limit_mm: 0.2           # pass: every alignment / sphere error within this
  epochs_per_point: 10        # single-epoch iGPS measurements per monument (Table 1)
  grid_spacing_m: 2.0e-4
  grid_spacing_m_quick: 4.0e-4
