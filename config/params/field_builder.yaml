# field_builder: the measurement field by network adjustment (docs/field.md).
/**:
  ros__parameters:
    bag: ''                     # build from this bag; empty: from the live survey topic
    field_file: field.yaml      # field file written (atomically, with provenance)
    report_file: ''             # optional report JSON
    method: lsmetro             # lsmetro | rlshs | single-constraint | best-fit
    datum: station1             # station1 | free (inner constraints, minimum trace)
    bar_mode: observation       # observation | constraint
    robust: ''                  # '' or huber
    snooping: true              # Baarda data snooping
    bars_file: ''               # bar certificates (default: certificates.yaml beside the bag)
    scenario: ''                # or a built-in scenario's published certificates
    use_truth: true             # compare with truth.yaml beside a simulated bag
    world_frame: world
    measurements_topic: /tracker/measurements
    expected_measurements: 0    # live: build when this many rows arrived (0: on idle)
    idle_timeout_s: 30.0        # s; live: build after the survey is quiet this long
    marker_scale: 50.0          # ellipsoid magnification in /field/markers
