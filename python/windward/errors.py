"""Errors windward raises for bad input.

Every message is one line that names the field, the value and what was expected
(python-control's ``exception.py`` style). The command line prints it and exits with code 2.
"""

from __future__ import annotations


class WindwardError(ValueError):
    """Base class of windward's input errors."""


class ConfigError(WindwardError):
    """A vessel or scenario description that is malformed or physically impossible."""


class LogError(WindwardError):
    """A log that cannot be read, or lacks what is asked of it."""


class LogWarning(UserWarning):
    """Something in a log that windward read as missing, so that the rest can be used."""
