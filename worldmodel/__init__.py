"""Probabilistic world model: world reasoning, Bayesian filtering, attribute beliefs, EOI reports, belief map. Arrives with the world-model issue."""
