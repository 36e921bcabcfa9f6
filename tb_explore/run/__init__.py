"""The contest run: wiring sim -> core -> control at fixed rates, metrics and outputs."""
