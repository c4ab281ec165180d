"""asv_sampling.core.baselines."""
