"""Random world generation for sweeps."""
