"""Studies built on the physics: the pipeline of one path, correlation, summary, placement, maps,
optimisation (computation only)."""
