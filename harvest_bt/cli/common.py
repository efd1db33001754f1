"""What every `harvest-bt` command shares: the one-line usage error and the exit codes."""

from __future__ import annotations

EXIT_FAULT, EXIT_USAGE = 1, 2


class UsageError(Exception):
    """A one-line complaint about the command's input."""
