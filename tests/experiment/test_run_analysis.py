"""The analysis of a run: patterns, chance level, replays, and the MI-vs-travel verdict."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.patterns import Occurrence, Pattern
from analysis.summary import PatternSummary
from experiment.replay import Replay, ReplayInformation
from experiment.run_analysis import PatternResult, analyse_runs, information_vs_travel
from tests.experiment.conftest import QUICK_REPLAY, motor_run, wave_run_motors


@pytest.fixture(scope="module")
def analysis():
    return analyse_runs([motor_run(wave_run_motors())], QUICK_REPLAY)[0]


def test_the_injected_gait_is_the_only_pattern_and_it_travels(analysis):
    (result,) = analysis.patterns
    # Wave symbols 4, 2, 1 (rear cell = most significant bit); smallest rotation 1, 4, 2.
    assert result.pattern.key == (1, 4, 2)
    assert result.pattern.period == 3 and result.pattern.total_cycles == 4
    assert len(result.replays) == QUICK_REPLAY.replays
    assert result.travels and result.direction_consistent
    # The wave crawls the inchworm backwards (−x): heading 180° from its built +x axis.
    assert abs(abs(result.heading_deg) - 180.0) < 5.0


def test_the_report_states_counts_against_surrogates(analysis):
    report = analysis.as_dict()
    assert report["patterns"] == 1 and report["cycle_lengths"] == [3]
    assert report["travelling_patterns"] == 1
    surrogates = report["surrogates"]
    assert surrogates["observed_patterns"] == 1
    assert 0.0 <= surrogates["shuffled_patterns_mean"] < 1.0
    assert 0.0 < surrogates["markov_p_value"] <= 1.0
    # The in-situ distance comes from the run's own straight COM path, 1 mm along x in equal
    # steps between rows 0 and 23 (24 steps: 6 filler, 4 wave cycles, 6 filler). The wave's
    # 4 cycles are rows 6-17: from the end of row 5 to the end of row 17, 12 steps over 4
    # cycles, exactly 3 steps' worth per cycle.
    (row,) = report["pattern_table"]
    assert row["occurrences"] == [{"start_step": 6, "end_step": 18, "cycles": 4}]
    per_step_m = 1e-3 / 23
    assert row["in_situ_distance_per_cycle_mm"] == pytest.approx(3 * per_step_m * 1e3, rel=1e-12)


def replay_moving(displacement_m: list[float]) -> Replay:
    """A replay of a body along +x whose COM moves `displacement_m` (x, y) at every cycle."""
    step = np.array([*displacement_m, 0.0])
    return Replay(
        np.tile(step, (5, 1)), np.array([1.0, 0, 0]), 6.0, np.ones((1, 3)), np.ones((1, 1, 1))
    )


def pattern_result(
    mi_bits: float, distance_m: float, moves: list[list[float]] | None = None
) -> PatternResult:
    replays = tuple(replay_moving(m) for m in moves or [[distance_m, 0.0]] * 3)
    information = ReplayInformation(mi_bits, 0.0, 0.1, mi_bits, 0.01, 1.6, 24)
    pattern = Pattern((1, 2, 4), 3, (Occurrence(0, 6, 2, 0),), np.zeros((3, 3)))
    in_run = PatternSummary("1-2-4", 3, 2, (), np.zeros((3, 3)), np.zeros(3), 0.0, None)
    return PatternResult(pattern, replays, information, in_run)


def test_a_pattern_that_walks_sideways_travels_and_the_row_says_where_to():
    # Three replays of a body along x drifting +y by 0.3 mm per cycle (one also a little in x).
    moves = [[0.0, 0.3e-3], [0.0, 0.3e-3], [0.02e-3, 0.3e-3]]
    result = pattern_result(1.0, 0.0, moves)
    assert result.travels
    row = result.as_dict()
    mean_x, mean_y = 0.02 / 3, 0.3
    assert row["distance_per_cycle_mm"] == pytest.approx(np.hypot(mean_x, mean_y))
    assert row["heading_deg"] == pytest.approx(np.degrees(np.arctan2(mean_y, mean_x)))
    assert row["along_axis_per_cycle_mm"] == pytest.approx(mean_x)
    assert row["lateral_per_cycle_mm"] == pytest.approx(mean_y)
    assert row["heading_replays_deg"][:2] == pytest.approx([90.0, 90.0])
    assert row["travels"] is True and row["direction_consistent"] is True


def test_replays_that_disagree_on_the_direction_do_not_travel():
    result = pattern_result(1.0, 0.0, [[0.5e-3, 0.0], [0.5e-3, 0.0], [-0.5e-3, 0.1e-3]])
    assert not result.direction_consistent and not result.travels
    assert result.as_dict()["travels"] is False


def test_information_vs_travel_sees_a_monotone_relation():
    results = [
        pattern_result(mi, d) for mi, d in [(0.2, 0.0), (0.5, 1e-4), (1.0, 3e-4), (1.5, 6e-4)]
    ]
    summary = information_vs_travel(results)
    assert summary["spearman_rho"] == pytest.approx(1.0)
    assert summary["high_mi_mean_abs_distance_mm"] > summary["low_mi_mean_abs_distance_mm"]


def test_information_vs_travel_with_too_few_patterns_has_no_correlation():
    summary = information_vs_travel([pattern_result(1.0, 1e-4), pattern_result(0.5, 0.0)])
    assert summary["spearman_rho"] is None and summary["n_patterns"] == 2
