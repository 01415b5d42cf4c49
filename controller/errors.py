"""Errors raised by the controllers, their noise stage and their saved states.

Every error is a ``ValueError`` too, so generic callers (the service, scripts) can catch bad input
without knowing this package. Messages say what was wrong and what to do instead.
"""

from __future__ import annotations


class ControllerError(ValueError):
    """Base class of every error raised by :mod:`controller`."""


class ParameterError(ControllerError):
    """A parameter value is out of its allowed range or of the wrong type."""


class SensorError(ControllerError):
    """A sensor vector has the wrong size or contains NaN or infinite values."""


class StateError(ControllerError):
    """A state (saved dictionary, matrix set by hand, learned values) is unusable."""
