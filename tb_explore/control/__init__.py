"""Controllers: motion library, speed governor and exploration strategies (messages only)."""
