"""simreal.workers."""
