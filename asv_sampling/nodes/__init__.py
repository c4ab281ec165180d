"""asv_sampling.nodes."""
