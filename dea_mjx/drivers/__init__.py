"""The backends' drivers: one module each (``dea_mjx/backends.py`` is their table)."""
