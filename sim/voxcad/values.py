"""Typed values of a VoxCAD document's tags, for the reader's parts (`sim.voxcad.reader`).

Each helper finds a tag by its path below an element that may be absent (None: the block is not
in the file), reads its text as the type asked for, and raises `RobotFileError` naming where it
is (`where`, then the path as tags) when the text is not of that type. `warn` reports a quirk as
a `VoxcadWarning`, or into the list of the innermost `collected_warnings()` of this thread.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

from sim.description import Range
from sim.errors import RobotFileError
from sim.voxcad.format import VoxcadWarning

INTEGER_LIMIT = 2**31 - 1
"""The largest magnitude of an integer tag (a C int, as VoxCAD reads them)."""


def find_element(parent: ET.Element | None, path: str) -> ET.Element | None:
    """The element at `path` below `parent`; None when either is absent."""
    return None if parent is None else parent.find(path)


def find_elements(parent: ET.Element | None, path: str) -> list[ET.Element]:
    """Every element at `path` below `parent`; none when `parent` is absent."""
    return [] if parent is None else parent.findall(path)


def tag_path(path: str) -> str:
    """A path as tags for messages: "Gravity/GravAcc" -> "<Gravity><GravAcc>"."""
    return "".join(f"<{tag}>" for tag in path.split("/"))


def optional_number(parent: ET.Element | None, path: str, where: str) -> float | None:
    """The finite number at `path`; None when the tag is absent."""
    element = find_element(parent, path)
    if element is None:
        return None
    text = (element.text or "").strip()
    try:
        value = float(text)
    except ValueError:
        raise RobotFileError(f"{where} {tag_path(path)}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise RobotFileError(f"{where} {tag_path(path)}: {text!r} is not finite")
    return value


def number(parent: ET.Element | None, path: str, default: float, where: str) -> float:
    """The finite number at `path`; `default` when the tag is absent."""
    value = optional_number(parent, path, where)
    return default if value is None else value


def integer(parent: ET.Element | None, path: str, default: int, where: str) -> int:
    """The integer at `path` (a number without fraction); `default` when the tag is absent."""
    value = number(parent, path, default, where)
    if value != int(value):
        raise RobotFileError(f"{where} {tag_path(path)}: {value!r} is not an integer")
    if abs(value) > INTEGER_LIMIT:
        raise RobotFileError(
            f"{where} {tag_path(path)}: {value:g} is beyond ±{INTEGER_LIMIT} (a C int)"
        )
    return int(value)


def checked(value: float, allowed: Range, where: str) -> float:
    """`value`, or RobotFileError naming `where` (the tag) and the range it must lie in."""
    problem = allowed.problem(value)
    if problem is not None:
        raise RobotFileError(f"{where}: {problem}")
    return value


def flag(parent: ET.Element | None, path: str, where: str) -> bool:
    """A switch: 0 / 1 (or true / false, which evosoro writes too); absent = off."""
    element = find_element(parent, path)
    word = "" if element is None else (element.text or "").strip().lower()
    if word in ("true", "false"):
        return word == "true"
    return number(parent, path, 0.0, where) != 0.0


# Per context (so per thread), unlike `warnings.catch_warnings`, whose filters are global: two
# uploads read at once in two threads each get their own warnings.
_collector: ContextVar[list[str] | None] = ContextVar("voxcad_warnings", default=None)


@contextmanager
def collected_warnings() -> Iterator[list[str]]:
    """Within the block, quirks go into the yielded list (in the order found) instead of being
    issued as `VoxcadWarning`s; safe to use from several threads at once."""
    found: list[str] = []
    token = _collector.set(found)
    try:
        yield found
    finally:
        _collector.reset(token)


def warn(message: str) -> None:
    """Report a quirk of the file: into the list of `collected_warnings`, else as a
    `VoxcadWarning`."""
    found = _collector.get()
    if found is not None:
        found.append(message)
        return
    warnings.warn(message, VoxcadWarning, stacklevel=4)
