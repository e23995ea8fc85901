# Top-level ScenarioConfig overrides of the `quadrotor` preset for BenchMARL (empty: the preset as it is).
{}
