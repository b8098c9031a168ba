format: lsmetro-scenario
version: 1
extends: _igps-cell
name: igps-field
description: >-
  The iGPS-to-world alignment of the iGPS paper section 4.1 step 1 (Experiment I, Table 1)
  on the igps-cal site: the tracker (station 1, its frame = world) measures the SMRs of the
  4 monuments 3 times while the iGPS measures their receivers at its system rate. Nothing
  else moves; `lsmetro field align-igps` makes the field file (T_world_igps) from it.
source: Han et al. iGPS globalization (Sensors 2024, 24, 6114) section 4.1, Table 1
rig:                          # the scanner unit is not part of the survey (nothing on the
  igps_receivers: null        # robot is measured)
plan:
  survey:
    - {station: tracker_1, targets: [monuments], repeats: 3}
  agv_stations: null
