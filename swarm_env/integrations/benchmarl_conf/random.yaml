# Top-level ScenarioConfig overrides of the `random` preset for BenchMARL (empty: the preset as it is).
{}
