"""Training loops, datasets of windows and losses (``crowdes train``)."""
