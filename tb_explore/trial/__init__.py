"""A contest trial: the run loop wiring sim -> core -> control, strategies, metrics, outputs."""
