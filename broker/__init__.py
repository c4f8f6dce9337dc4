"""simreal.broker."""
