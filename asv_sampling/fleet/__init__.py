"""asv_sampling.fleet."""
