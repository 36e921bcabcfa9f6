"""The PyBullet simulation: the only package that imports pybullet."""
