"""Reasoner: LLM clients, prompt assembly, program synthesis, validation, sandbox and program cache. Arrives with the reasoner/GRiD issue."""
