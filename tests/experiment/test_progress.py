"""`analyse` and `reproduce` show tqdm bars on stderr over their replays (and explorations):
one item per replay job, only on a terminal, never with --quiet."""

from __future__ import annotations

import io
from typing import Any

from experiment.progress import progress_bar
from experiment.run_analysis import analyse_runs
from tests.experiment.conftest import QUICK_REPLAY, motor_run, wave_run_motors


class Terminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def test_the_bar_counts_the_items_on_a_terminal_only() -> None:
    terminal, log = Terminal(), io.StringIO()
    assert list(progress_bar(stream=terminal)(iter(range(3)), 3, "replays")) == [0, 1, 2]
    assert "replays" in terminal.getvalue() and "3/3" in terminal.getvalue()
    assert list(progress_bar(stream=log)(iter(range(3)), 3, "replays")) == [0, 1, 2]
    assert log.getvalue() == ""  # a log file or a pipe: no bar


def test_quiet_shows_no_bar_even_on_a_terminal() -> None:
    terminal = Terminal()
    assert list(progress_bar(quiet=True, stream=terminal)(iter("ab"), 2, "replays")) == ["a", "b"]
    assert terminal.getvalue() == ""


def test_the_analysis_shows_each_replay_once() -> None:
    seen: list[tuple[int, str, int]] = []

    def recording(items: Any, total: int, what: str) -> Any:
        for count, item in enumerate(items, start=1):
            seen.append((total, what, count))
            yield item

    run = motor_run(wave_run_motors())
    (analysis,) = analyse_runs([run], QUICK_REPLAY, progress=recording)
    replays = QUICK_REPLAY.replays * len(analysis.patterns)
    assert len(analysis.patterns) == 1  # the wave, of period 3 (conftest)
    assert seen == [(replays, "replays", n) for n in range(1, replays + 1)]
