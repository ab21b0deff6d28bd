"""Built-in backends of the tool API (one module per family)."""
