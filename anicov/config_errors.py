"""The one error type for bad user input (case files, study files).

Shared by ``anicov cells`` and ``anicov study`` so both report a bad field the same way:
one line, ``<field path>: <what was expected, what was found>``, exit code 2.
"""

from __future__ import annotations


class ConfigError(ValueError):
    """A field of a user-supplied configuration is missing or invalid.

    Parameters
    ----------
    message : str
        ``"<field path>: <expected ...>"``, e.g.
        ``"density.components[0].cov: expected a 2x2 list of numbers, got 3"``.
    """
