"""Shared fixtures of the analysis tests: quick replay settings and a run with a known gait.

Replays here use a 0.5 s control interval: the inchworm's crawl is quasi-static, so a cycle
moves it as far as with 2 s steps (`test_replay.py` checks that), at a quarter of the cost.
"""

from __future__ import annotations

import numpy as np

from experiment.replay import ReplaySettings
from experiment.runs import RunRecord

WAVE = np.array([[1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]])
"""Rear, then middle, then front cell swollen: a travelling wave along +x."""

QUICK_REPLAY = ReplaySettings(
    rest_steps=1,
    warmup_cycles=1,
    measured_cycles=3,
    replays=2,
    control_interval_s=0.5,
    mi_steps=6,
    mi_surrogates=20,
)


def motor_run(motors: np.ndarray, seed: int = 1) -> RunRecord:
    """A run record with the given motors (as if explored), a straight COM path along x."""
    n_steps, n_motors = motors.shape
    com = np.column_stack([np.linspace(0.0, 1e-3, n_steps), np.zeros(n_steps), np.zeros(n_steps)])
    return RunRecord(
        params={"robot": "inchworm", "seed": seed, "steps": n_steps, "control_interval_s": 2.0},
        step=np.arange(1, n_steps + 1),
        time_s=2.0 * np.arange(1, n_steps + 1),
        motors=motors,
        sensors=np.zeros((n_steps, 3 + n_motors)),
        controller_input=np.zeros((n_steps, 3 + n_motors)),
        com_position_m=com,
        stats={"tipi": np.linspace(0.0, 0.1, n_steps)},
        start_com_position_m=np.zeros(3),
    )


def wave_run_motors() -> np.ndarray:
    """Alternating filler, the travelling wave four times, filler: one pattern, of period 3."""
    rng = np.random.default_rng(5)
    filler = np.array([[1.0, 1.0, 1.0], [-1.0, -1.0, -1.0]] * 3)  # period 2: never a pattern
    motors = np.vstack([filler, np.tile(WAVE, (4, 1)), filler])
    return motors * rng.uniform(0.8, 1.0, motors.shape)  # same signs, so same symbols
