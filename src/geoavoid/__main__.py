"""``python -m geoavoid``."""

from .cli import entry

entry()
