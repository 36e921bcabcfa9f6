"""Batch experiments: sweeps over worlds, seeds, strategies and parameters."""
