"""Mock drivers for tests and the ``mock`` profile."""
