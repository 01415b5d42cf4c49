"""Periodic motor patterns: exact tandem repeats of per-step motor symbols.

Symbolisation (`symbolise`): each motor gives a level per step, and the levels of all motors form
one integer symbol per step, the first motor being the most significant digit:

* ``dead_band == 0`` (default): level 1 if the command is > 0 (inflate), else 0 (deflate); with
  three motors the symbol is ``4·b₁ + 2·b₂ + b₃`` (0–7).
* ``dead_band > 0``: level 0 below −dead_band (deflate), 1 within ±dead_band (hold), 2 above
  +dead_band (inflate); the symbol is ``9·l₁ + 3·l₂ + l₃``.

Detection (`find_patterns`, `specs/analysis.md` §C.2): for each period P in
[min_period, max_period], every maximal stretch with ``m[t] == m[t+P]`` throughout that holds at
least `min_cycles` copies of a word of minimal period exactly P (so constant runs, alternations and
multiples of a shorter cycle are not reported again at P). Stretches are grouped by the
lexicographically smallest rotation of their cycle (the pattern's key), so one gait entered at two
phases, or twice in a run, is one pattern. Exact: no mismatches are tolerated.

Chance level (`pattern_surrogates`): the same count on shuffled and on first-order Markov
surrogate sequences of the run's own symbols.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from analysis.errors import AnalysisError

MIN_PERIOD = 3
"""Shortest cycle reported, in steps (periods 1 and 2 are holds and alternations)."""

MAX_PERIOD = 11
"""Longest cycle reported, in steps."""

MIN_CYCLES = 2
"""A pattern must be repeated at least this many times in a row."""


class PatternInputError(AnalysisError):
    """The motor commands or the search parameters of a pattern search are invalid."""


@dataclass(frozen=True)
class Occurrence:
    """One maximal stretch of steps that repeats a pattern's cycle.

    Attributes:
        start_step: first step of the stretch (index into the run's steps).
        end_step: one past its last step; the stretch may end inside a cycle.
        cycles: whole cycles in the stretch, ``(end_step − start_step) // period`` (≥ 2).
        phase: position in the pattern's key of the symbol at `start_step`: the canonical
            cycle begins at step ``start_step + (period − phase) % period``.
    """

    start_step: int
    end_step: int
    cycles: int
    phase: int


@dataclass(frozen=True, eq=False)
class Pattern:
    """A periodic motor pattern and where the run repeats it.

    Attributes:
        key: the cycle's symbols, rotated to the lexicographically smallest rotation (the
            canonical phase); two stretches are the same pattern iff their keys are equal.
        period: cycle length in steps, ``len(key)``.
        occurrences: the stretches, in order of `start_step`.
        motor_prototype: (period, n_motors) mean motor command of each step of the cycle, from
            the canonical phase, over every step of every occurrence: one cycle to replay
            open-loop. Its symbols are `key`. Read-only.
    """

    key: tuple[int, ...]
    period: int
    occurrences: tuple[Occurrence, ...]
    motor_prototype: NDArray[np.float64]

    @property
    def repeat_counts(self) -> tuple[int, ...]:
        """Whole cycles of each occurrence."""
        return tuple(occurrence.cycles for occurrence in self.occurrences)

    @property
    def total_cycles(self) -> int:
        """Whole cycles over all occurrences."""
        return sum(self.repeat_counts)


@dataclass(frozen=True, eq=False)
class PatternSurrogates:
    """Pattern counts of a run beside those of surrogate symbol sequences of the same length.

    A pattern is a distinct key; a run is one occurrence (a maximal repeating stretch).

    Attributes:
        observed_patterns: patterns in the run.
        observed_runs: occurrences in the run.
        shuffled_patterns: (n_surrogates,) patterns in random permutations of the run's symbols.
        shuffled_runs: (n_surrogates,) occurrences in those permutations.
        markov_patterns: (n_surrogates,) patterns in sequences drawn from the first-order
            Markov chain fitted to the run (`markov_surrogate`).
        markov_runs: (n_surrogates,) occurrences in those sequences.
    """

    observed_patterns: int
    observed_runs: int
    shuffled_patterns: NDArray[np.int64]
    shuffled_runs: NDArray[np.int64]
    markov_patterns: NDArray[np.int64]
    markov_runs: NDArray[np.int64]


@dataclass(frozen=True)
class _Stretch:
    period: int
    start_step: int
    end_step: int
    key: tuple[int, ...]
    phase: int


def symbolise(motors: ArrayLike, *, dead_band: float = 0.0) -> NDArray[np.int64]:
    """One integer symbol per step from motor commands (n_steps, n_motors); see the module doc."""
    commands = _checked_motors(motors)
    if not (np.isfinite(dead_band) and dead_band >= 0.0):
        raise PatternInputError(f"dead_band = {dead_band}; use 0 (two levels) or a positive value")
    if dead_band == 0.0:
        levels, base = (commands > 0.0).astype(np.int64), 2
    else:
        levels = 1 + (commands > dead_band).astype(np.int64) - (commands < -dead_band)
        base = 3
    weights = base ** np.arange(commands.shape[1] - 1, -1, -1, dtype=np.int64)
    return levels @ weights


def _checked_motors(motors: ArrayLike) -> NDArray[np.float64]:
    commands = np.asarray(motors, dtype=np.float64)
    if commands.ndim != 2 or commands.shape[1] == 0:
        raise PatternInputError(
            f"motors has shape {commands.shape}; pass (n_steps, n_motors), one row per step"
        )
    if commands.shape[1] > 32:
        raise PatternInputError(f"{commands.shape[1]} motors; symbols support at most 32")
    if not np.all(np.isfinite(commands)):
        raise PatternInputError(
            f"motors holds {np.count_nonzero(~np.isfinite(commands))} non-finite values; "
            "drop or repair those steps first"
        )
    return commands


def _checked_search(min_period: int, max_period: int, min_cycles: int) -> None:
    if not 1 <= min_period <= max_period:
        raise PatternInputError(
            f"periods [{min_period}, {max_period}]; need 1 ≤ min_period ≤ max_period"
        )
    if min_cycles < 2:
        raise PatternInputError(f"min_cycles = {min_cycles}; a repeat needs at least 2 cycles")


def minimal_period(word: ArrayLike) -> int:
    """Shortest p such that ``word[i] == word[i+p]`` for all i (the KMP failure function)."""
    symbols = np.asarray(word).tolist()
    if not symbols:
        return 0
    border = [0] * len(symbols)  # border[i]: longest proper prefix of word[:i+1] that ends it
    for i in range(1, len(symbols)):
        length = border[i - 1]
        while length > 0 and symbols[i] != symbols[length]:
            length = border[length - 1]
        if symbols[i] == symbols[length]:
            length += 1
        border[i] = length
    return len(symbols) - border[-1]


def canonical_rotation(cycle: ArrayLike) -> tuple[tuple[int, ...], int]:
    """The lexicographically smallest rotation of `cycle` and the index it starts at."""
    symbols = tuple(int(s) for s in np.asarray(cycle).tolist())
    rotations = [(symbols[i:] + symbols[:i], i) for i in range(len(symbols))]
    return min(rotations)


def _maximal_true_runs(flags: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(start, length) of every maximal run of True values."""
    edges = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), (ends - starts).tolist(), strict=True))


def _find_stretches(
    symbols: NDArray[np.int64], min_period: int, max_period: int, min_cycles: int
) -> list[_Stretch]:
    stretches = []
    for period in range(min_period, min(max_period, len(symbols) // min_cycles) + 1):
        matches = symbols[:-period] == symbols[period:]
        for start, n_matches in _maximal_true_runs(matches):
            end = start + n_matches + period
            if end - start < min_cycles * period:
                continue
            if minimal_period(symbols[start:end]) != period:
                continue
            key, rotation = canonical_rotation(symbols[start : start + period])
            phase = (period - rotation) % period
            stretches.append(_Stretch(period, start, end, key, phase))
    return stretches


def find_symbol_patterns(
    symbols: ArrayLike,
    *,
    min_period: int = MIN_PERIOD,
    max_period: int = MAX_PERIOD,
    min_cycles: int = MIN_CYCLES,
) -> dict[tuple[int, ...], list[Occurrence]]:
    """Every periodic pattern of a symbol sequence: key -> its occurrences (by start step).

    The search of `find_patterns` on symbols that are already discrete (1-D integers).
    """
    sequence = np.asarray(symbols)
    if sequence.ndim != 1 or not np.issubdtype(sequence.dtype, np.integer):
        raise PatternInputError(
            f"symbols has shape {sequence.shape} and dtype {sequence.dtype}; pass a 1-D integer "
            "array (see symbolise)"
        )
    _checked_search(min_period, max_period, min_cycles)
    grouped: dict[tuple[int, ...], list[Occurrence]] = {}
    stretches = _find_stretches(sequence.astype(np.int64), min_period, max_period, min_cycles)
    for stretch in sorted(stretches, key=lambda s: (s.start_step, s.period)):
        cycles = (stretch.end_step - stretch.start_step) // stretch.period
        occurrence = Occurrence(stretch.start_step, stretch.end_step, cycles, stretch.phase)
        grouped.setdefault(stretch.key, []).append(occurrence)
    return grouped


def _motor_prototype(
    commands: NDArray[np.float64], period: int, occurrences: list[Occurrence]
) -> NDArray[np.float64]:
    total = np.zeros((period, commands.shape[1]))
    count = np.zeros(period)
    for occurrence in occurrences:
        steps = np.arange(occurrence.start_step, occurrence.end_step)
        position = (steps - occurrence.start_step + occurrence.phase) % period
        np.add.at(total, position, commands[steps])
        np.add.at(count, position, 1.0)
    prototype = total / count[:, None]
    prototype.setflags(write=False)
    return prototype


def find_patterns(
    motors: ArrayLike,
    *,
    dead_band: float = 0.0,
    min_period: int = MIN_PERIOD,
    max_period: int = MAX_PERIOD,
    min_cycles: int = MIN_CYCLES,
) -> list[Pattern]:
    """Every periodic motor pattern of a run, in order of first occurrence.

    `motors` is (n_steps, n_motors), one command per control step. Steps are symbolised
    (`symbolise` with `dead_band`), and every cycle of min_period…max_period steps repeated at
    least `min_cycles` times in a row is returned once, with all its occurrences and a motor
    prototype of one cycle. A run too short for any repeat gives an empty list.
    """
    commands = _checked_motors(motors)
    symbols = symbolise(commands, dead_band=dead_band)
    grouped = find_symbol_patterns(
        symbols, min_period=min_period, max_period=max_period, min_cycles=min_cycles
    )
    return [
        Pattern(
            key=key,
            period=len(key),
            occurrences=tuple(occurrences),
            motor_prototype=_motor_prototype(commands, len(key), occurrences),
        )
        for key, occurrences in grouped.items()
    ]


def markov_surrogate(symbols: ArrayLike, rng: np.random.Generator) -> NDArray[np.int64]:
    """A sequence as long as `symbols` drawn from the first-order Markov chain fitted to it.

    Transition probabilities are the observed transition frequencies; the chain starts at the
    sequence's first symbol. A symbol never left within the sequence (only seen at its end)
    is followed by a draw from the overall symbol frequencies.
    """
    sequence = np.asarray(symbols, dtype=np.int64)
    if sequence.ndim != 1 or sequence.size == 0:
        raise PatternInputError(
            f"symbols has shape {sequence.shape}; pass a non-empty 1-D sequence of symbols"
        )
    alphabet, index = np.unique(sequence, return_inverse=True)
    n_symbols = alphabet.size
    transitions = np.zeros((n_symbols, n_symbols))
    np.add.at(transitions, (index[:-1], index[1:]), 1.0)
    frequencies = np.bincount(index, minlength=n_symbols).astype(np.float64)
    never_left = transitions.sum(axis=1) == 0.0
    transitions[never_left] = frequencies
    cumulative = np.cumsum(transitions / transitions.sum(axis=1, keepdims=True), axis=1)
    draws = rng.random(len(sequence))
    states = np.empty(len(sequence), dtype=np.int64)
    states[0] = index[0]
    for t in range(1, len(sequence)):
        row = cumulative[states[t - 1]]
        states[t] = min(int(np.searchsorted(row, draws[t], side="right")), n_symbols - 1)
    return alphabet[states]


def _counts(symbols: NDArray[np.int64], search: dict[str, int]) -> tuple[int, int]:
    grouped = find_symbol_patterns(symbols, **search)
    return len(grouped), sum(len(occurrences) for occurrences in grouped.values())


def pattern_surrogates(
    motors: ArrayLike,
    *,
    rng: np.random.Generator,
    n_surrogates: int = 200,
    dead_band: float = 0.0,
    min_period: int = MIN_PERIOD,
    max_period: int = MAX_PERIOD,
    min_cycles: int = MIN_CYCLES,
) -> PatternSurrogates:
    """Count the run's patterns and those found by chance in surrogate sequences.

    Two surrogates, `n_surrogates` of each, with the run's own symbols (`symbolise` with
    `dead_band`): random permutations (same symbol frequencies, no order) and first-order
    Markov chains fitted to the run (same frequencies and typical dwell times, no longer
    memory; `markov_surrogate`). The search options are those of `find_patterns`.
    """
    if n_surrogates < 1:
        raise PatternInputError(f"n_surrogates = {n_surrogates}; ask for at least 1")
    symbols = symbolise(motors, dead_band=dead_band)
    search = {"min_period": min_period, "max_period": max_period, "min_cycles": min_cycles}
    observed = _counts(symbols, search)
    shuffled = np.array([_counts(rng.permutation(symbols), search) for _ in range(n_surrogates)])
    markov = np.array(
        [_counts(markov_surrogate(symbols, rng), search) for _ in range(n_surrogates)]
    )
    return PatternSurrogates(
        observed_patterns=observed[0],
        observed_runs=observed[1],
        shuffled_patterns=shuffled[:, 0],
        shuffled_runs=shuffled[:, 1],
        markov_patterns=markov[:, 0],
        markov_runs=markov[:, 1],
    )
