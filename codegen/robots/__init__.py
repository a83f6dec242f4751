"""Robot families: one module per family."""
