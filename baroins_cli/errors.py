"""Exceptions of baroins, each carrying the documented exit code.

Exit codes (docs/design.md): 0 success; 1 the run completed but a check failed; 2 usage or
config error; 3 input could not be used.  The CLI turns a :class:`BaroinsError` into one
line ``Error: <message>`` and its exit code, never a traceback.  Messages say what is
wrong *and* what to do about it.
"""
from __future__ import annotations


class BaroinsError(Exception):
    """Base class: a user-facing error with an exit code."""

    exit_code = 2

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message


class UsageError(BaroinsError):
    """Bad command-line usage (exit 2)."""

    exit_code = 2


class ConfigError(BaroinsError):
    """Bad config file or config value (exit 2)."""

    exit_code = 2


class InputError(BaroinsError):
    """The input log cannot be used: unreadable, unknown format, missing sensors (exit 3)."""

    exit_code = 3


class CheckFailed(BaroinsError):
    """The run completed but a check (batch threshold) failed (exit 1)."""

    exit_code = 1
