"""`voxplore explore | analyse | reproduce` on tiny runs, and their answers to bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis.patterns import find_patterns
from experiment.runs import RunRecord, read_run, write_run
from server.cli import main
from tests.experiment.conftest import WAVE, motor_run

TINY = ["--steps", "22", "--interval", "0.1"]
QUICK_REPLAY_ARGS = [
    "--replays", "1", "--measured-cycles", "2", "--warmup-cycles", "0", "--mi-steps", "4",
    "--mi-surrogates", "5", "--replay-interval", "0.5", "--workers", "1",
]  # fmt: skip
FIGURES = ("tipi.png", "mi_vs_distance.png", "pattern_counts.png")


def assert_report_describes_the_run(entry: dict, run: RunRecord) -> None:
    """A report's run entry against what the run directory implies, recomputed here from its
    arrays: start-to-end and path distances written out with NumPy, the patterns found anew."""
    assert entry["steps"] == run.n_steps == len(run.motors)
    track = np.vstack([run.start_com_position_m, run.com_position_m])
    moved = track[-1] - track[0]
    np.testing.assert_allclose(entry["displacement_mm"], 1e3 * moved, rtol=1e-12, atol=1e-12)
    assert entry["net_travel_mm"] == pytest.approx(1e3 * np.hypot(moved[0], moved[1]), rel=1e-12)
    path = np.sum(np.hypot(*np.diff(track[:, :2], axis=0).T))
    assert entry["path_mm"] == pytest.approx(1e3 * path, rel=1e-12)
    assert entry["path_mm"] >= entry["net_travel_mm"]
    patterns = find_patterns(run.motors)
    assert entry["patterns"] == len(patterns) == len(entry["pattern_table"])
    assert entry["cycle_lengths"] == [p.period for p in patterns]
    for row, pattern in zip(entry["pattern_table"], patterns, strict=True):
        assert row["key"] == list(pattern.key)
        starts = [(o.start_step, o.end_step) for o in pattern.occurrences]
        assert [(o["start_step"], o["end_step"]) for o in row["occurrences"]] == starts
    positive = run.motors > 0
    flips = sum(int(np.sum(positive[i] != positive[i + 1])) for i in range(len(positive) - 1))
    assert entry["motor_sign_changes"] == flips


def test_explore_writes_a_run_directory(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["explore", "--seed", "2", "--out", str(out), "--eps-c", "3", "--interval", "0.1"]
    assert main([*args, "--steps", "50"]) == 0
    run = read_run(out)
    assert run.n_steps == 50 and run.motors.shape == (50, 3)
    assert run.params["eps_c"] == 3.0 and run.params["seed"] == 2
    # No TiPI estimate during the 20 warm-up steps and until 4 samples per sensor (6) are in.
    first_estimate = 20 + 4 * 6
    assert np.all(np.isnan(run.tipi[: first_estimate - 1]))
    assert np.all(np.isfinite(run.tipi[first_estimate:]))
    captured = capsys.readouterr()
    assert "step 50/50" in captured.err and "TiPI" in captured.err and "distance" in captured.err


def test_analyse_writes_figures_and_reports(tmp_path, capsys):
    motors = np.vstack([np.zeros((2, 3)), np.tile(WAVE, (3, 1))])
    write_run(tmp_path / "run", motor_run(motors))
    assert main(["analyse", str(tmp_path / "run"), *QUICK_REPLAY_ARGS]) == 0
    out = tmp_path / "run" / "analysis"
    report = json.loads((out / "report.json").read_text())
    assert report["runs"][0]["patterns"] == 1
    assert report["runs"][0]["cycle_lengths"] == [3]
    run = read_run(tmp_path / "run")
    assert_report_describes_the_run(report["runs"][0], run)
    # The one pattern is the wave from step 2 on, three cycles: its in-run travel per cycle is
    # the COM from the end of step 1 (row 1) to the end of the last cycle (row 10), over 3.
    (row,) = report["runs"][0]["pattern_table"]
    assert row["occurrences"] == [{"start_step": 2, "end_step": 11, "cycles": 3}]
    in_run = (run.com_position_m[10] - run.com_position_m[1]) / 3
    np.testing.assert_allclose(row["in_situ_displacement_per_cycle_mm"], 1e3 * in_run, rtol=1e-12)
    assert "claims, checked" in (out / "report.md").read_text()
    for name in (*FIGURES, "patterns_seed1.png"):
        assert (out / name).stat().st_size < 200_000
    assert "seed 1: 1 patterns" in capsys.readouterr().out


def test_reproduce_runs_the_whole_experiment(tmp_path):
    out = tmp_path / "repro"
    args = ["reproduce", "--seeds", "2", "--out", str(out), *TINY, *QUICK_REPLAY_ARGS]
    assert main(args) == 0
    report = json.loads((out / "report.json").read_text())
    assert [run["seed"] for run in report["runs"]] == [1, 2]
    assert report["wall_time_s"] > 0
    for entry in report["runs"]:
        run = read_run(out / f"run-seed{entry['seed']}")
        assert run.params["seed"] == entry["seed"] and entry["steps"] == 22
        assert_report_describes_the_run(entry, run)
    assert (out / "run-seed2" / "steps.parquet").is_file()
    for name in (*FIGURES, "patterns_seed1.png", "patterns_seed2.png", "report.md"):
        assert (out / name).is_file()


@pytest.mark.parametrize(
    ("args", "status", "message"),
    [
        (["analyse", "/no/such/run"], 1, "no run directory"),
        (["explore", "--robot", "blob", *TINY], 1, "unknown robot"),
        (["explore", "--steps", "-3"], 1, "steps: input should be greater than or equal to 1"),
        (["explore", "--noise", "nan"], 2, "not a finite number"),
        (["explore", "--eps-c", "fast"], 2, "not a float"),
        (["reproduce", "--seeds", "0"], 2, "--seeds must be at least 1"),
        (["reproduce", "--workers", "0", "--seeds", "1"], 1, "--workers must be at least 1"),
    ],
)
def test_bad_input_ends_with_a_clear_message(args, status, message, capsys):
    try:
        result = main(args)
    except SystemExit as exit_:  # argparse refuses its own arguments this way
        result = exit_.code
    assert result == status
    error = capsys.readouterr().err
    assert message in error and "Traceback" not in error
