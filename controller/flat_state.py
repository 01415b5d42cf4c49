"""Saved states as one flat dictionary: nested parts are merged under ``prefix.`` keys.

A flat dict of arrays, numbers and bools stays easy to serialise (JSON after ``.tolist()``,
npz, SQLite columns) and to inspect.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def prefixed(prefix: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` with every key written as ``prefix.key``."""
    return {f"{prefix}.{key}": value for key, value in values.items()}


def unprefixed(prefix: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """The entries of ``values`` whose key starts with ``prefix.``, without the prefix."""
    start = f"{prefix}."
    return {key.removeprefix(start): v for key, v in values.items() if key.startswith(start)}
