"""GRiD: the per-frame perception, grounding and reasoning pipeline (program per EOI -> observations). Arrives with the reasoner/GRiD issue."""
