format: lsmetro-scenario
version: 1
extends: _rlshs-site
name: rlshs-field
description: >-
  The large-scale spatial measurement field of RLSHS section 5.3: 14 x 6 x 3 m, five MDCC bars
  (~1000 mm, 8 x 1.5 in SMR nests each, CMM-calibrated distances +-2 um at k = 2), four tracker
  stations (Leica AT960-MR); every station measures every GCP it sees; station 1 is the GCS.
  Station-to-GCP distances up to about 10 m.
source: RLSHS (Sensors 2025, 25, 7518) section 5.3, Fig. 12-14, Tables 4-6
plan:
  survey:
    - {station: tracker_1, targets: [mdcc_1, mdcc_2, mdcc_3, mdcc_4, mdcc_5]}
    - {station: tracker_2, targets: [mdcc_1, mdcc_2, mdcc_3, mdcc_4, mdcc_5]}
    - {station: tracker_3, targets: [mdcc_1, mdcc_2, mdcc_3, mdcc_4, mdcc_5]}
    - {station: tracker_4, targets: [mdcc_1, mdcc_2, mdcc_3, mdcc_4, mdcc_5]}
