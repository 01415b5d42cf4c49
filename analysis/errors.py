"""The errors of the analysis package: bad input to a measure (shape, size, values)."""

from __future__ import annotations


class AnalysisError(ValueError):
    """Base class of every error raised by :mod:`analysis`; its message says what to pass."""
