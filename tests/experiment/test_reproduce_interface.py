"""The `reproduce` interface other tools read: seeds, controls, `report.json`'s runs and claims."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from experiment.claims import CLAIM_IDS, claims
from experiment.cli import seed_list
from experiment.runs import read_run
from server.cli import main
from tests.experiment.test_cli import QUICK_REPLAY_ARGS, TINY

RUN_KEYS = (
    "seed",
    "net_travel_mm",
    "control_net_travel_mm",
    "patterns",
    "travelling_patterns",
    "control_patterns",
    "markov_p",
    "control_markov_p",
    "tipi_first",
    "tipi_last",
    "fell_over_step",
)


@pytest.mark.parametrize(
    ("text", "seeds"),
    [("5", [1, 2, 3, 4, 5]), ("101-105", [101, 102, 103, 104, 105]), ("3,7,11", [3, 7, 11])],
)
def test_seeds_are_a_count_a_range_or_a_list(text: str, seeds: list[int]) -> None:
    assert seed_list(text) == seeds


@pytest.mark.parametrize("text", ["0", "five", "5-3", "3,3", "-2"])
def test_seeds_that_give_no_run_are_refused(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match="--seeds"):
        seed_list(text)


def test_every_seed_runs_with_its_learning_off_control(tmp_path) -> None:
    out = tmp_path / "repro"
    args = ["reproduce", "--seeds", "3,5", "--out", str(out), *TINY, *QUICK_REPLAY_ARGS]
    assert main(args) == 0
    report = json.loads((out / "report.json").read_text())
    assert [run["seed"] for run in report["runs"]] == [3, 5]
    for run in report["runs"]:
        assert set(RUN_KEYS) <= set(run)
        control = read_run(out / f"run-seed{run['seed']}-control")
        learned = read_run(out / f"run-seed{run['seed']}")
        assert control.params["eps_c"] == control.params["eps_a"] == 0.0
        assert control.params["seed"] == learned.params["seed"] == run["seed"]
        # The same seed, noise and start: the first step (before any learning) is the same.
        np.testing.assert_array_equal(control.motors[0], learned.motors[0])
        moved = control.com_position_m[-1, :2] - control.start_com_position_m[:2]
        assert run["control_net_travel_mm"] == pytest.approx(1e3 * np.hypot(*moved))
        # Which start it used: the default, and the scales its calibration found.
        assert (run["start"], run["sensor_scaling"]) == ("neutral", "calibrated")
        assert run["sensor_scale"] == learned.params["sensor_scale"]
        assert len(run["sensor_scale"]) == len(learned.sensor_channels)
    markdown = (out / "report.md").read_text()
    assert "tipi_controls.png" in report["figures"] and (out / "tipi_controls.png").is_file()
    assert "Start: neutral (C₀ = I" in markdown and "sensors calibrated" in markdown
    for run in report["runs"]:
        # The controls' patterns are replayed: their travelling ones are counted among them.
        assert 0 <= run["control_travelling_patterns"] <= run["control_patterns"]
        difference = run["net_travel_mm"] - run["control_net_travel_mm"]
        assert f"| {run['seed']} | {difference:+.2f} |" in markdown
    assert [claim["id"] for claim in report["claims"]] == list(CLAIM_IDS)
    for claim in report["claims"]:
        assert set(claim) == {"id", "statement", "holds", "value"}
        assert isinstance(claim["holds"], bool)


def run_summary(seed: int, **values: object) -> dict:
    base = {
        "seed": seed,
        "cycle_lengths": [4],
        "gaits": ["wave"],
        "patterns": 1,
        "travelling_patterns": 1,
        "net_travel_mm": 5.0,
        "control_net_travel_mm": 1.0,
        "tipi_first": 0.1,
        "tipi_last": 0.5,
        "control_tipi_first": 0.2,
        "control_tipi_last": 0.22,
    }
    return base | values


def test_the_claims_count_what_they_state() -> None:
    runs = [run_summary(seed) for seed in range(1, 11)]
    runs[0] |= {"net_travel_mm": 0.5, "gaits": ["synchronous"]}  # 9 of 10 beat the control
    runs[1] |= {"cycle_lengths": [12]}  # one seed outside 3..11
    runs[2] |= {"tipi_last": 0.05}  # falls: 9 of 10 rise
    pooled = {"spearman_rho": 0.4, "spearman_p_value": 0.01, "n_patterns": 10}
    checked = {claim["id"]: claim for claim in claims(runs, pooled)}
    assert not checked["patterns_cycles_3_11"]["holds"]
    assert checked["patterns_cycles_3_11"]["value"]["seeds_that_hold"] == 9
    assert checked["most_patterns_travel"]["holds"]
    assert checked["high_mi_travels_further"]["holds"]
    assert checked["synchronous_and_wave"]["value"] == {"synchronous": 1, "wave": 9, "one-cell": 0}
    assert checked["learning_beats_control"]["value"] == {
        "seeds_compared": 10,
        "learning_better": 9,
    }
    assert checked["learning_beats_control"]["holds"]
    assert checked["tipi_rises"]["value"] == {"seeds": 10, "rising": 9, "controls_flat": 10}
    assert checked["tipi_rises"]["holds"]


def test_without_controls_the_comparing_claims_do_not_hold() -> None:
    runs = [run_summary(1, control_net_travel_mm=None, control_tipi_first=None)]
    checked = {claim["id"]: claim for claim in claims(runs, {})}
    assert not checked["learning_beats_control"]["holds"]
    assert checked["learning_beats_control"]["value"] is None
    assert not checked["tipi_rises"]["holds"]
    assert not checked["high_mi_travels_further"]["holds"]


def test_a_two_state_alternation_has_a_row_of_its_own() -> None:
    from experiment.run_analysis import period_two_rows
    from tests.experiment.conftest import motor_run

    rocking = np.tile([[1.0, 1.0, 1.0], [-1.0, -1.0, -1.0]], (5, 1))  # all cells, period 2
    (row,) = period_two_rows(motor_run(rocking))
    assert row["total_cycles"] == 5 and row["gait"] == "synchronous"
    # The straight COM path: 1 mm over 10 steps from x = 0 (start) to 1 mm, i.e. per 2 steps:
    assert row["in_situ_distance_per_cycle_mm"] == pytest.approx(1.0 / 5)


def test_the_report_words_each_start() -> None:
    from exploration.parameters import describe_start as start_description

    neutral = {"start": "neutral", "sensor_scaling": "calibrated", "calibration_steps": 10}
    assert start_description(neutral | {"eps_c": 1.0, "eps_a": 0.1}) == (
        "neutral (C₀ = I, TiPI's own wiring: sensor i drives motor i), sensors calibrated "
        "(unit rms over 10 random-command steps)"
    )
    wave = {"start": "seeded_wave", "initial_rotation": 1.0, "sensor_scaling": "fixed"}
    wave |= {"acceleration_scale_g": 0.05, "strain_scale": 0.15, "eps_c": 0.0, "eps_a": 0.0}
    text = start_description(wave)
    assert text.startswith("seeded wave (a control")
    assert "fixed sensor scales (0.05 g and 0.15 strain" in text
    assert text.endswith("learning off (control)")


def test_the_seeds_markov_p_values_are_combined_by_fishers_method() -> None:
    from experiment.report import markov_combined

    # Independent truth: Fisher's statistic −2 Σ ln p on 2k degrees of freedom; for two seeds
    # of p = 0.1 it is 2 ln 100 ≈ 9.21 on 4 d.o.f., whose survival is (1 + x/2) e^(−x/2).
    runs = [{"markov_p": 0.1, "control_markov_p": 0.5}, {"markov_p": 0.1, "control_markov_p": None}]
    combined = markov_combined(runs)
    statistic = -2 * 2 * np.log(0.1)
    expected = (1 + statistic / 2) * np.exp(-statistic / 2)
    assert combined["p_value"] == pytest.approx(expected, rel=1e-12)
    assert combined["seeds"] == 2 and combined["seeds_below_0_05"] == 0
    assert combined["control_p_value"] == pytest.approx(0.5) and combined["control_seeds"] == 1
