"""The project's root exception and the kinds every package shares.

Each error derives from ``RasauvError`` and from the builtin it resembles, so
callers can catch either (``except ValueError`` keeps working for code that
knows nothing of us).
"""

from __future__ import annotations

__all__ = ["ConfigError", "InputError", "RasauvError"]


class RasauvError(Exception):
    """Root of every error this project raises on purpose."""


class ConfigError(RasauvError, ValueError):
    """A configuration or data file is missing, malformed or inconsistent.

    The message names the file, the key and what was expected.
    """


class InputError(RasauvError, ValueError):
    """A function was called with a value outside its domain (the message says which and what was expected)."""
