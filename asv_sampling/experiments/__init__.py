"""asv_sampling.experiments."""
