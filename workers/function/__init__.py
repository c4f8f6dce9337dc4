"""simreal.workers.function."""
