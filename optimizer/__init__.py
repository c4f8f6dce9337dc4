"""simreal.optimizer."""
