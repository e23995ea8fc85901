# Top-level ScenarioConfig overrides of the `hard` preset for BenchMARL (empty: the preset as it is).
{}
