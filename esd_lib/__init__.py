"""ESD kit."""
