# Acceptance tests of the iGPS cell of `lsmetro demo --scenario igps` (verify/igps_cell.py).
format: lsmetro-verify
version: 1
paper: iGPS
sse:                          # sphere spacing through the iGPS chain (igps-sse)
  scenario: igps-sse
  mpe_limit_mm: 0.2           # pass: every |spacing error| <= 0.2 mm, the level the iGPS
                              # paper's chain is judged at (config/verify/igps.yaml; its
                              # Experiment II M-A max error 0.146 mm, Table 4) and the
                              # RLSHS / VDI/VDE threshold of the tracker cell
  sphere_diameter_mm: 25.4    # the metric tool's ceramic spheres
  scanner_sigma_mm: 0.0175    # Gocator 3210 VDE 0.035 mm read as 2 sigma (per-point noise)
  pose_window_s: 2.0          # the i5IS sensor poses within +-2 s of a scan are fused: the
                              # robot rests 1 s settle + 6 s dwell with the scan 3 s after it
                              # settled (scenario timing), so the window holds only rest poses
  label_gate_mm: 5.0          # a fitted centre labels the set-up sphere within this distance
  pairs:
    - {name: D1, a: 1, b: 2, calibrated_mm: 851.476}
    - {name: D2, a: 3, b: 4, calibrated_mm: 1007.418}
alignment:                    # iGPS paper Table 1 (Experiment I), reported, not a criterion
  epochs_per_point: 10
