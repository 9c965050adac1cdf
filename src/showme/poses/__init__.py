"""Stage 1: one rigid transform per frame (methods registered by name)."""
