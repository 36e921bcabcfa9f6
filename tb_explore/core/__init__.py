"""The pure numeric core (numpy + stdlib only): never imports pybullet or matplotlib."""
