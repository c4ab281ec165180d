"""asv_sampling.cli."""
