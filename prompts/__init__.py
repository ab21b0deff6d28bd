"""Prompt templates and few-shot programs for the reasoner (text files, versioned by content hash)."""
