"""simreal.workers.gait."""
