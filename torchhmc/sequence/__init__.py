"""Sequences on disk: the folder format, streaming loaders, the bodytrack layout."""
