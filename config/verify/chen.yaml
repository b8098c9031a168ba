# Reproduction of Chen et al. (handheld scanner + laser tracker) and `lsmetro verify lengths`.
format: lsmetro-verify
version: 1
paper: Chen
lengths:
  scenario: chen-lengths
  mpe_limit_mm: 0.1           # pass: every combined-method length error within this
  ball_diameter_mm: 38.1      # 1.5 in TBR / probe-tip balls
  scanner_sigma_mm: 0.025     # MAXscan accuracy 0.05 mm read as 2 sigma
  scanner_accuracy_mm: 0.05   # eq. 18, Delta_s
  adm_const_um: 10.0          # eq. 17, FARO Xi ADM: 10 um + 1.1 um/m
  adm_per_m_um: 1.1
  grid_spacing_m: 1.5e-3
  grid_spacing_m_quick: 1.5e-3
ring:
  scenario: chen-ring
  mpe_limit_mm: 0.1           # pass: the combined-method diameter error within this
  crop_mm: 3.0                # bore points within 3 mm of the nominal bore
  grid_spacing_m: 1.5e-3
  grid_spacing_m_quick: 2.0e-3
