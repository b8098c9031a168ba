# agv_robot: simulated instrument, publishes Cell(scenario, seed).events(instrument='agv_robot') and the 'truth' events.
/**:
  ros__parameters:
    use_sim_time: true
    scenario: rlshs-field     # built-in scenario name or path to a scenario YAML
    seed: 0                   # simulation seed (same seed, same measured values)
    end_time: 0.0             # s (sim); publish events up to this time; 0 = whole plan
    depth: 1000               # publisher queue depth (reliable, transient-local)
    diagnostics_period: 1.0   # s (sim), period of the /diagnostics status
    publish_truth: true       # publish the /sim/truth/... events (ground truth of the plan)
