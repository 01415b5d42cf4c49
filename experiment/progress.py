"""Progress bars of the long commands (`analyse`, `reproduce`): tqdm on stderr, over their
explorations and replays; none when stderr is not a terminal (a log, CI) or with `--quiet`.

    progress = progress_bar(quiet=args.quiet)
    for replay in progress(mapper(replay_job, jobs), len(jobs), "replays"): ...
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TextIO

from tqdm import tqdm

Progress = Callable[[Iterable[Any], int, str], Iterator[Any]]
"""Wraps an iterable of `total` items of work named `what`, yielding them as they come."""


def no_progress(items: Iterable[Any], total: int, what: str) -> Iterator[Any]:
    """The items as they are: no bar."""
    return iter(items)


def progress_bar(quiet: bool = False, stream: TextIO | None = None) -> Progress:
    """A tqdm bar on `stream` (stderr) per wrapped iterable; off with `quiet`, or when the
    stream is not a terminal."""
    out = stream if stream is not None else sys.stderr

    def wrap(items: Iterable[Any], total: int, what: str) -> Iterator[Any]:
        disable = True if quiet or total == 0 else not out.isatty()
        return iter(
            tqdm(items, total=total, desc=what, unit=what.rstrip("s"), file=out, disable=disable)
        )

    return wrap
