"""tb_explore: autonomous exploration of unknown indoor worlds with a simulated TurtleBot 2."""

__version__ = "0.1.0"
