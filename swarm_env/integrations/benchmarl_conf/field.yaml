# Top-level ScenarioConfig overrides of the `field` preset for BenchMARL (empty: the preset as it is).
{}
