"""Periodic pattern extraction (specs/analysis.md §C.2): edge cases, properties, chance level."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from analysis.errors import AnalysisError
from analysis.patterns import (
    PatternInputError,
    canonical_rotation,
    find_patterns,
    find_symbol_patterns,
    markov_surrogate,
    minimal_period,
    pattern_surrogates,
    symbolise,
)

INFLATE, DEFLATE = 0.7, -0.4


def valve_motors(symbols: list[int], n_motors: int = 3) -> np.ndarray:
    """Motor commands whose step symbols are `symbols` (bit i of the symbol: motor i inflates)."""
    bits = (np.asarray(symbols)[:, None] >> np.arange(n_motors - 1, -1, -1)) & 1
    return np.where(bits == 1, INFLATE, DEFLATE)


def runs_of(symbols: list[int]) -> list[tuple[tuple[int, ...], int, int, int]]:
    """(key, start, end, cycles) of every occurrence, in order of start."""
    found = find_symbol_patterns(np.asarray(symbols))
    runs = [(key, o.start_step, o.end_step, o.cycles) for key, occ in found.items() for o in occ]
    return sorted(runs, key=lambda run: run[1])


# --- symbolisation ------------------------------------------------------------------------


def test_symbolise_two_levels_per_motor():
    motors = np.array([[0.5, -0.5, 0.5], [-1.0, -1.0, -1.0], [1.0, 1.0, 1.0], [0.0, 0.2, 0.0]])
    # 4·b₁ + 2·b₂ + b₃ with b = command > 0; exactly 0 counts as deflate.
    assert symbolise(motors).tolist() == [5, 0, 7, 2]


def test_symbolise_with_dead_band_has_a_hold_level():
    motors = np.array([[-0.5, 0.05, 0.5], [0.1, -0.1, 0.11]])
    # Levels 0 (< −0.1), 1 (hold, within ±0.1), 2 (> 0.1); symbol 9·l₁ + 3·l₂ + l₃.
    assert symbolise(motors, dead_band=0.1).tolist() == [0 + 3 + 2, 9 + 3 + 2]


def test_symbols_round_trip_through_valve_motors():
    symbols = list(range(8))
    assert symbolise(valve_motors(symbols)).tolist() == symbols


# --- the edge cases of analysis.md §C.2 ---------------------------------------------------


def test_constant_and_alternating_runs_are_not_patterns():
    assert find_patterns(valve_motors([3] * 20)) == []
    assert find_patterns(valve_motors([1, 2] * 10)) == []


def test_three_cycle_after_a_lead_in():
    (pattern,) = find_patterns(valve_motors([5] + [1, 2, 3] * 5))
    assert (pattern.key, pattern.period) == ((1, 2, 3), 3)
    (occurrence,) = pattern.occurrences
    assert (occurrence.start_step, occurrence.end_step, occurrence.cycles) == (1, 16, 5)
    assert pattern.repeat_counts == (5,) and pattern.total_cycles == 5


def test_six_cycle_with_a_repeated_half_word():
    (pattern,) = find_patterns(valve_motors([1, 2, 3, 1, 2, 4] * 2))
    assert pattern.period == 6 and pattern.repeat_counts == (2,)
    assert pattern.key == (1, 2, 3, 1, 2, 4)


def test_cycles_longer_than_eleven_are_out_of_range():
    word = list(range(12))
    assert runs_of(word * 2) == []
    assert len(runs_of(word * 2 + [99] + word[:11] * 2)) == 1  # the 11-step one is found


def test_fewer_than_two_cycles_is_not_a_pattern():
    assert runs_of([0, 1, 2, 3, 4, 5, 0, 1, 2, 3]) == []  # 1.67 cycles


def test_multiples_of_the_period_give_no_duplicate():
    assert runs_of([1, 2, 3] * 8) == [((1, 2, 3), 0, 24, 8)]


def test_one_gait_at_two_phases_is_one_pattern():
    patterns = find_patterns(valve_motors([1, 2, 3] * 3 + [7, 6] + [2, 3, 1] * 3))
    assert len(patterns) == 1
    first, second = patterns[0].occurrences
    assert (first.start_step, first.phase) == (0, 0)
    assert (second.start_step, second.phase) == (11, 1)  # step 11 holds key[1] = 2


def test_a_partial_last_cycle_belongs_to_the_occurrence():
    (run,) = runs_of([9] + [4, 0, 6, 6] * 3 + [4, 0] + [8])
    assert run == ((0, 6, 6, 4), 1, 15, 3)


def test_too_short_runs_give_no_patterns():
    assert find_patterns(np.zeros((0, 3))) == []
    assert find_patterns(valve_motors([1, 2, 3, 1, 2])) == []


# --- building blocks ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("word", "period"),
    [([0], 1), ([2, 2, 2, 2], 1), ([1, 2, 1, 2], 2), ([1, 2, 3, 1, 2], 3), ([1, 2, 3], 3), ([], 0)],
)
def test_minimal_period(word, period):
    assert minimal_period(word) == period


def test_canonical_rotation_is_shared_by_all_rotations():
    word = (3, 1, 4, 1, 5)
    for shift in range(len(word)):
        key, start = canonical_rotation(word[shift:] + word[:shift])
        assert key == (1, 4, 1, 5, 3)
        assert (word[shift:] + word[:shift])[start] == key[0]


def test_motor_prototype_is_the_mean_cycle_from_the_canonical_phase():
    rng = np.random.default_rng(3)
    symbols = [6] + [2, 5, 1, 7] * 4
    motors = valve_motors(symbols) + rng.uniform(-0.05, 0.05, (len(symbols), 3))
    (pattern,) = find_patterns(motors)
    assert pattern.key == (1, 7, 2, 5)
    prototype = pattern.motor_prototype
    assert prototype.shape == (4, 3)
    assert symbolise(prototype).tolist() == list(pattern.key)
    # key[0] = 1 sits at steps 3, 7, 11, 15 of the run
    assert np.allclose(prototype[0], motors[[3, 7, 11, 15]].mean(axis=0))
    assert not prototype.flags.writeable


# --- property: injected tandem repeats are found exactly -----------------------------------


def is_primitive(word: list[int]) -> bool:
    """A word is primitive iff it differs from each of its non-trivial rotations."""
    return all(word[i:] + word[:i] != word for i in range(1, len(word)))


def has_inner_repeat(word: list[int]) -> bool:
    """Whether the periodic extension of `word` holds two copies of a shorter primitive word of
    3 or more symbols (a genuine pattern of its own)."""
    extension = word * 3
    for period in range(3, len(word)):
        for start in range(len(word)):
            half = extension[start : start + period]
            if half == extension[start + period : start + 2 * period] and is_primitive(half):
                return True
    return False


@settings(max_examples=150, deadline=None)
@given(
    word=st.lists(st.integers(0, 3), min_size=3, max_size=11),
    copies=st.integers(2, 5),
    tail=st.integers(0, 10),
    lead_in=st.integers(0, 8),
    lead_out=st.integers(0, 8),
)
def test_injected_tandem_repeats_are_found(word, copies, tail, lead_in, lead_out):
    period = len(word)
    assume(is_primitive(word) and not has_inner_repeat(word))
    tail %= period
    # Filler symbols are all distinct and unlike the word's, so they repeat nothing.
    filler = iter(range(100, 200))
    symbols = [next(filler) for _ in range(lead_in)] + word * copies + word[:tail]
    symbols += [next(filler) for _ in range(lead_out)]
    expected_key = min(tuple(word[i:] + word[:i]) for i in range(period))
    found = find_symbol_patterns(np.asarray(symbols))
    assert list(found) == [expected_key]
    (occurrence,) = found[expected_key]
    assert occurrence.start_step == lead_in
    assert occurrence.end_step == lead_in + copies * period + tail
    assert occurrence.cycles == copies
    assert expected_key[occurrence.phase] == symbols[lead_in]


@settings(max_examples=50, deadline=None)
@given(
    word=st.lists(st.integers(0, 7), min_size=3, max_size=11),
    shift=st.integers(0, 10),
    copies=st.integers(2, 4),
)
def test_key_does_not_depend_on_the_phase(word, shift, copies):
    assume(is_primitive(word) and not has_inner_repeat(word))
    shift %= len(word)
    rotated = word[shift:] + word[:shift]
    separator = [13, 14, 15]  # symbols outside the word's, so nothing repeats across it
    (both,) = find_patterns(valve_motors(word * copies + separator + rotated * copies, 4))
    (alone,) = find_patterns(valve_motors(rotated * copies, 4))
    assert both.key == alone.key
    assert both.repeat_counts == (copies, copies)


def brute_force_runs(symbols: list[int]) -> set[tuple[int, int, int]]:
    """(period, start, end) of every maximal stretch with period P, ≥ 2P long and no shorter
    period, straight from the definition."""
    found = set()
    n = len(symbols)
    for period in range(3, 12):
        for start in range(n):
            if (
                start > 0
                and start - 1 + period < n
                and symbols[start - 1] == symbols[start - 1 + period]
            ):
                continue  # not maximal to the left
            end = min(start + period, n)
            while end < n and symbols[end] == symbols[end - period]:
                end += 1
            stretch = symbols[start:end]
            shortest = next(
                p
                for p in range(1, len(stretch) + 1)
                if all(stretch[i] == stretch[i + p] for i in range(len(stretch) - p))
            )
            if end - start >= 2 * period and shortest == period:
                found.add((period, start, end))
    return found


def test_agrees_with_the_definition_on_random_sequences():
    rng = np.random.default_rng(6)
    for _ in range(150):
        symbols = rng.integers(0, 3, 60).tolist()
        found = find_symbol_patterns(np.asarray(symbols))
        runs = {(len(key), o.start_step, o.end_step) for key, occ in found.items() for o in occ}
        assert runs == brute_force_runs(symbols)
        for key, occurrences in found.items():
            for o in occurrences:
                cycle = symbols[o.start_step : o.start_step + len(key)]
                assert key == min(tuple(cycle[i:] + cycle[:i]) for i in range(len(key)))


# --- chance level --------------------------------------------------------------------------


def moebius(n: int) -> int:
    result, factor = 1, 2
    while factor * factor <= n:
        if n % factor == 0:
            n //= factor
            if n % factor == 0:
                return 0
            result = -result
        factor += 1
    return -result if n > 1 else result


def expected_runs_iid(n_steps: int, n_symbols: int, periods: range) -> float:
    """Mean number of occurrences in an iid uniform sequence, from first principles.

    An occurrence of period P starts at t₀ iff m[t₀ … t₀+P) is a primitive word, the next P
    symbols repeat it, and t₀ = 0 or m[t₀−1] ≠ m[t₀+P−1]. Primitive words of length P:
    Σ_{d|P} μ(d) q^{P/d}.
    """
    q = n_symbols
    total = 0.0
    for p in periods:
        primitive = sum(moebius(d) * q ** (p // d) for d in range(1, p + 1) if p % d == 0)
        starts = 1 + (n_steps - 2 * p) * (q - 1) / q
        total += primitive / q**p * q**-p * starts
    return total


def test_chance_level_of_iid_sequences_matches_first_principles():
    rng = np.random.default_rng(7)
    counts = [len(runs_of(rng.integers(0, 8, 200).tolist())) for _ in range(3000)]
    truth = expected_runs_iid(200, 8, range(3, 12))
    assert truth == pytest.approx(0.39, abs=0.02)  # analysis.md §C.2 quotes 0.39
    standard_error = np.std(counts, ddof=1) / math.sqrt(len(counts))
    assert abs(np.mean(counts) - truth) <= 3 * standard_error


def test_markov_surrogate_reproduces_the_transition_frequencies():
    rng = np.random.default_rng(8)
    stay = 0.8
    transition = np.full((4, 4), (1 - stay) / 3) + (stay - (1 - stay) / 3) * np.eye(4)
    chain = [0]
    for _ in range(20_000 - 1):
        chain.append(int(rng.choice(4, p=transition[chain[-1]])))
    surrogate = markov_surrogate(np.asarray(chain) + 10, rng)
    assert surrogate[0] == 10 and len(surrogate) == len(chain)
    counts = np.zeros((4, 4))
    np.add.at(counts, (surrogate[:-1] - 10, surrogate[1:] - 10), 1)
    assert np.allclose(counts / counts.sum(axis=1, keepdims=True), transition, atol=0.03)


def test_pattern_surrogates_put_a_periodic_run_far_above_chance():
    rng = np.random.default_rng(9)
    gaits = [[1, 4, 6, 3] * 3, [2, 5, 0] * 4, [7, 1, 2, 4, 6] * 2, [3, 0, 5, 1, 6, 2] * 2]
    symbols = [s for gait in gaits for s in gait + rng.integers(0, 8, 20).tolist()]
    motors = valve_motors(symbols)
    result = pattern_surrogates(motors, rng=np.random.default_rng(1), n_surrogates=100)
    assert result.observed_patterns == len(find_patterns(motors))
    assert result.observed_runs >= result.observed_patterns >= 4
    assert result.shuffled_runs.shape == result.markov_runs.shape == (100,)
    assert np.all(result.shuffled_patterns <= result.shuffled_runs)
    assert np.mean(result.shuffled_patterns >= result.observed_patterns) < 0.05
    assert np.mean(result.markov_patterns >= result.observed_patterns) < 0.05
    again = pattern_surrogates(motors, rng=np.random.default_rng(1), n_surrogates=100)
    assert np.array_equal(again.markov_runs, result.markov_runs)


def test_pattern_surrogates_of_a_random_run_are_at_chance():
    rng = np.random.default_rng(10)
    counts = []
    for _ in range(20):
        result = pattern_surrogates(
            valve_motors(rng.integers(0, 8, 200).tolist()), rng=rng, n_surrogates=50
        )
        counts.append(np.mean(result.shuffled_runs))
    # A shuffle keeps the symbol frequencies of an iid run, so its chance level is the iid one.
    assert np.mean(counts) == pytest.approx(expected_runs_iid(200, 8, range(3, 12)), abs=0.05)


# --- bad input ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: find_patterns(np.zeros(10)), "pass \\(n_steps, n_motors\\)"),
        (lambda: find_patterns(np.zeros((4, 3, 2))), "pass \\(n_steps, n_motors\\)"),
        (lambda: find_patterns(np.full((6, 3), np.nan)), "non-finite"),
        (lambda: find_patterns(np.zeros((6, 3)), min_period=4, max_period=3), "min_period"),
        (lambda: find_patterns(np.zeros((6, 3)), min_cycles=1), "at least 2 cycles"),
        (lambda: symbolise(np.zeros((6, 3)), dead_band=-0.1), "dead_band"),
        (lambda: find_symbol_patterns(np.zeros(6)), "1-D integer"),
        (lambda: markov_surrogate(np.array([], dtype=int), np.random.default_rng()), "non-empty"),
        (
            lambda: pattern_surrogates(
                np.ones((6, 3)), rng=np.random.default_rng(), n_surrogates=0
            ),
            "at least 1",
        ),
    ],
)
def test_bad_input_raises_a_clear_error(call, message):
    with pytest.raises(PatternInputError, match=message) as caught:
        call()
    assert isinstance(caught.value, AnalysisError)
    assert isinstance(caught.value, ValueError)


@pytest.mark.parametrize("cycle", [[1, 4, 6], [0, 3, 3, 5], [2, 7, 1, 1, 4], [6, 0, 5, 2, 3, 1, 4]])
def test_motor_prototype_starts_at_the_canonical_phase_whatever_phase_the_run_enters(cycle):
    """Every entry phase of periods 3, 4, 5 and 7: the prototype is the cycle read from its
    lexicographically smallest rotation (found here by brute force), value for value."""
    period = len(cycle)
    smallest = min(tuple(cycle[i:] + cycle[:i]) for i in range(period))
    canonical = next(i for i in range(period) if tuple(cycle[i:] + cycle[:i]) == smallest)
    # Distinct commands per step of the cycle, with the valve signs of its symbols: the
    # prototype must put each step's own value in its row.
    values = valve_motors(cycle) * (1.0 + 0.1 * np.arange(period))[:, None]
    for entry in range(period):
        order = [(entry + i) % period for i in range(3 * period + 1)]
        absent = min(set(range(8)) - set(cycle))
        lead_in = valve_motors([absent] * 2)  # a symbol the cycle lacks: the repeat starts after
        motors = np.vstack([lead_in, values[order]])
        (pattern,) = [p for p in find_patterns(motors) if p.period == period]
        (occurrence,) = pattern.occurrences
        assert pattern.key == smallest
        expected = values[[(canonical + i) % period for i in range(period)]]
        np.testing.assert_allclose(
            pattern.motor_prototype, expected, rtol=1e-12, err_msg=f"entry {entry}"
        )
        # The documented meaning of phase: the canonical cycle begins at this step.
        first = occurrence.start_step + (period - occurrence.phase) % period
        assert tuple(symbolise(motors)[first : first + period]) == smallest
