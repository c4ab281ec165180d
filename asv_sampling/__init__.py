"""asv_sampling: informed multi-robot sampling surveys for autonomous surface vehicles."""

__version__ = "0.1.0"
