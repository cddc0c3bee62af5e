"""From a real camera to a capture."""
