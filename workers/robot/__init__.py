"""simreal.workers.robot."""
