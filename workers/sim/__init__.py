"""simreal.workers.sim."""
