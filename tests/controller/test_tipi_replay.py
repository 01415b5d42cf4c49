"""Replays of the reference implementation's trajectories (shared/reference/tipi/).

Sensor-forced: the recorded sensors go in and every recorded quantity must come out, row by row.
Closed-loop: the controller drives the README's LCG plant and must produce the same trajectory.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from controller.tipi import TipiController, TipiParams

TOLERANCE = 1e-9
SCENARIO_PARAMS = {
    "C": TipiParams(use_sigma=False, metric=False, eps_c=1.0),
    "E": TipiParams(),
}
COMPARED = ("y", "C", "h", "A", "b", "S", "Sigma", "ds0", "L")


@dataclass(frozen=True)
class Trajectory:
    """One reference run: its configuration and each column group as a (rows, ...) array."""

    config: dict
    columns: dict[str, np.ndarray]


def _load(reference_dir: Path, name: str) -> Trajectory:
    folder = reference_dir / "tipi"
    path = folder / f"run_{name}.csv"
    header = path.open().readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    config = json.loads((folder / "summary.json").read_text())[name]
    groups: dict[str, list[int]] = {}
    for index, label in enumerate(header):
        groups.setdefault(label.rsplit("_", 1)[0], []).append(index)
    columns = {group: data[:, indices] for group, indices in groups.items()}
    return Trajectory(config, columns)


@pytest.fixture(scope="module", params=["C", "E"])
def trajectory(request, reference_dir: Path) -> tuple[str, Trajectory]:
    return request.param, _load(reference_dir, request.param)


def _observed(ctrl: TipiController, motors: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "y": motors,
        "C": ctrl.C,
        "h": ctrl.h,
        "A": ctrl.A,
        "b": ctrl.b,
        "S": ctrl.S,
        "Sigma": ctrl.Sigma,
        "ds0": ctrl.delta_x,
        "L": ctrl.L,
    }


def _assert_row(ctrl, motors, trajectory: Trajectory, row: int) -> None:
    for name, value in _observed(ctrl, motors).items():
        expected = trajectory.columns[name][row]
        deviation = np.max(np.abs(value.ravel() - expected))
        assert deviation <= TOLERANCE, f"{name} deviates by {deviation:.3g} at t = {row}"


def _controller(name: str, trajectory: Trajectory) -> TipiController:
    return TipiController(trajectory.config["n"], trajectory.config["m"], SCENARIO_PARAMS[name])


def test_sensor_forced_replay_matches_every_row(trajectory):
    name, run = trajectory
    ctrl = _controller(name, run)
    for row, sensors in enumerate(run.columns["x"]):
        _assert_row(ctrl, ctrl.step(sensors), run, row)


class LcgPlant:
    """The README's plant: x' = Ms x + My y + amp (2u − 1), u from a 64-bit LCG."""

    def __init__(self, config: dict) -> None:
        self.state = config["seed"]
        self.amp = config["amp"]
        self.Ms = np.array(config["Ms"], dtype=float)
        self.My = np.array(config["My"], dtype=float)

    def uniform(self) -> float:
        self.state = (6364136223846793005 * self.state + 1442695040888963407) % 2**64
        return (self.state >> 11) * 2.0**-53

    def step(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        following = np.empty_like(x)
        for i in range(len(x)):
            drive = sum(self.Ms[i, j] * x[j] for j in range(len(x)))
            drive += sum(self.My[i, j] * y[j] for j in range(len(y)))
            following[i] = drive + self.amp * (2.0 * self.uniform() - 1.0)
        return following


def test_closed_loop_with_lcg_plant_matches_every_row(trajectory):
    name, run = trajectory
    ctrl = _controller(name, run)
    plant = LcgPlant(run.config)
    x = np.zeros(run.config["n"])
    for row in range(run.config["N"]):
        np.testing.assert_allclose(x, run.columns["x"][row], rtol=0, atol=TOLERANCE)
        motors = ctrl.step(x)
        _assert_row(ctrl, motors, run, row)
        x = plant.step(x, motors)


def test_summary_checkpoints(trajectory):
    name, run = trajectory
    ctrl = _controller(name, run)
    checkpoints = {int(t): values for t, values in run.config["checkpoints"].items()}
    for row, sensors in enumerate(run.columns["x"][: max(checkpoints) + 1]):
        motors = ctrl.step(sensors)
        if row in checkpoints:
            observed = {"y": motors, "C": ctrl.C, "h": ctrl.h, "A": ctrl.A, "b": ctrl.b}
            for label, expected in checkpoints[row].items():
                group, index = label.rsplit("_", 1)
                value = observed[group].reshape(len(observed[group]), -1)[
                    int(index[0]), int(index[1])
                ]
                assert value == pytest.approx(expected, abs=TOLERANCE), f"{label} at t = {row}"


def test_saved_state_resumes_the_reference_run_through_json(trajectory):
    name, run = trajectory
    first = _controller(name, run)
    split = 777
    for sensors in run.columns["x"][:split]:
        first.step(sensors)
    saved = json.loads(json.dumps(_plain(first.state_dict())))
    resumed = TipiController(run.config["n"], run.config["m"], TipiParams(eps_c=0.0))
    resumed.load_state_dict(saved)
    assert resumed.params == SCENARIO_PARAMS[name]
    for row in range(split, split + 300):
        _assert_row(resumed, resumed.step(run.columns["x"][row]), run, row)


def _plain(state: dict) -> dict:
    return {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in state.items()}
