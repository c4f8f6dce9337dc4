"""simreal.protocol."""
