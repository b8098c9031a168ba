# scanner: simulated instrument, publishes Cell(scenario, seed).events(instrument='scanner').
/**:
  ros__parameters:
    use_sim_time: true
    scenario: rlshs-field     # built-in scenario name or path to a scenario YAML
    seed: 0                   # simulation seed (same seed, same measured values)
    end_time: 0.0             # s (sim); publish events up to this time; 0 = whole plan
    depth: 1000               # publisher queue depth (reliable, transient-local)
    diagnostics_period: 1.0   # s (sim), period of the /diagnostics status
    decimate: 1               # publish every n-th point of each cloud
    max_points: 0             # the sim scanner's cap on points per cloud; 0 = instrument file
    grid_spacing: 0.0         # m, the sim scanner's XY grid spacing; 0 = instrument file

