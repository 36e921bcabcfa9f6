"""Worlds: SDF loading, the plain-data world model and its ground truth."""
