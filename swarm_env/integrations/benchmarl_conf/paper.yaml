# Top-level ScenarioConfig overrides of the `paper` preset for BenchMARL (empty: the preset as it is).
{}
