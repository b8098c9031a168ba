# Acceptance tests and reproduction of the RLSHS paper (Sensors 2025, 25, 7518).
format: lsmetro-verify
version: 1
paper: RLSHS
sse:                          # VDI/VDE 2634-3 sphere spacing as RLSHS section 5.4, Table 7
  scenario: rlshs-sse
  mpe_limit_mm: 0.2           # the paper's threshold: every |spacing error| <= 0.2 mm
  sphere_diameter_mm: 25.4    # the metric tool's ceramic spheres
  scanner_sigma_mm: 0.0125    # Gocator VDE 0.025 mm read as 2 sigma (per-point noise)
  label_gate_mm: 5.0          # a fitted centre labels the set-up sphere within this distance
  plate_aid:                  # lsmetro: the tool's plate seen in every scan as one plane
    flatness_rad: 2.0e-5      # assumed tilt between the plate patches of a placement (1 sigma)
    flatness_m: 2.0e-5        # assumed height difference between the patches (1 sigma)
  grid_spacing_m: 2.0e-4      # simulated scanner grid for the reproduction (native 2.5e-5)
  grid_spacing_m_quick: 4.0e-4
  pairs:
    - {name: D1, a: 1, b: 2, calibrated_mm: 851.476}
    - {name: D2, a: 3, b: 4, calibrated_mm: 1007.418}
transfer:                     # station transfer error of the GCPs, RLSHS Table 6
  scenario: rlshs-field
  method: lsmetro
  mpe_limit_mm: 0.2           # pass when every GCP's transfer error is within this: the
                              # paper's 0.2 mm threshold (a single station's measurement at
                              # ~10 m has ~30 um per axis; over ~120 GCP sightings the largest
                              # transfer error of a correct field reaches ~0.1 mm: 20 seeds
                              # gave lsmetro MPE 0.107 mm on average)
calibration:                  # RLSHS section 5.2 / Fig. 11 (rlshs-mnct run per seed)
  scenario: rlshs-mnct
  grid_spacing_m: 2.0e-4
  grid_spacing_m_quick: 4.0e-4
