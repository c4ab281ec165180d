"""asv_sampling.mavlink."""
