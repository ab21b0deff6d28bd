"""Default directory of the reasoner's program cache (diskcache)."""
