"""The built-in strategies: reference examples of what any user strategy can be."""
