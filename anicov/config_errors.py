"""Transitional: the error type is :class:`anicov.fields.InputError`.

Only ``agents/node.py`` still imports ``ConfigError`` from here (it was outside the change
that made :mod:`anicov.fields`); delete this module with that import.
"""

from anicov.fields import InputError as ConfigError

__all__ = ["ConfigError"]
