"""simreal.cli."""
