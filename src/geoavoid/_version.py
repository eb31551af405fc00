"""The package version (one place: __init__ and the outputs read it)."""

__version__ = "0.1.0"
