"""One pattern-row builder: REST, the viewer and the report show the same rows for the same
recorded steps."""

from __future__ import annotations

import numpy as np
import pytest

from experiment.replay import ReplaySettings
from experiment.run_analysis import analyse_runs
from experiment.runs import RunRecord
from server.records import StoredStep

CYCLE = [[1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0], [1.0, 1.0, -1.0]]
"""Four distinct states of the inchworm's three cells: a period-4 pattern."""

TINY_REPLAY = ReplaySettings(
    rest_steps=0,
    warmup_cycles=0,
    measured_cycles=2,
    replays=1,
    control_interval_s=0.5,
    mi_steps=8,
    mi_surrogates=2,
)


def record_steps(manager, session_id: str, n_steps: int) -> RunRecord:
    """Store a run's steps (COM drifting along x and y) and return the same run as a record."""
    rng = np.random.default_rng(3)
    motors = np.array([CYCLE[i % 4] for i in range(n_steps)])
    sensors = rng.normal(size=(n_steps, 6))
    com = np.column_stack(
        [0.001 * np.arange(1, n_steps + 1), 0.0005 * np.arange(1, n_steps + 1), np.zeros(n_steps)]
    )
    com += 1e-5 * rng.normal(size=com.shape)
    for row in range(n_steps):
        step = StoredStep(
            step=row + 1,
            time_s=2.0 * (row + 1),
            motors=motors[row],
            sensors=sensors[row],
            controller_input=np.zeros(6),
            stats={"tipi": 0.0},
            com_position_m=com[row],
        )
        manager.storage.append_step(session_id, step, {})
    manager.storage.update_session(session_id, start_com_m=[0.0, 0.0, 0.0])
    return RunRecord(
        params={"robot": "inchworm", "seed": 1},
        step=np.arange(1, n_steps + 1),
        time_s=2.0 * np.arange(1, n_steps + 1),
        motors=motors,
        sensors=sensors,
        controller_input=np.zeros((n_steps, 6)),
        com_position_m=com,
        stats={"tipi": np.zeros(n_steps)},
        start_com_position_m=np.zeros(3),
    )


def test_rest_the_viewer_and_the_report_show_identical_rows(client) -> None:
    manager = client.app.state.manager
    session = client.post("/sessions", json={"robot": "inchworm", "seed": 1}).json()
    run = record_steps(manager, session["id"], n_steps=24)

    rest = client.get(f"/sessions/{session['id']}/patterns").json()["data"]
    viewer = [row.model_dump() for row in manager.patterns(session["id"])]
    (analysis,) = analyse_runs([run], TINY_REPLAY)
    report = analysis.as_dict()["pattern_table"]

    assert len(rest) == 1 and rest == viewer
    (row,) = rest
    (reported,) = report
    assert "-".join(map(str, reported["key"])) == row["key"]
    assert (row["period"], row["total_cycles"]) == (4, 6)
    assert (reported["period_steps"], reported["total_cycles"]) == (4, 6)
    # 1 mm along x and 0.5 mm along y per step: sqrt(1.25) mm per step, 4 steps a cycle.
    assert row["travel_per_cycle_m"] == pytest.approx(4e-3 * np.sqrt(1.25), rel=1e-3)
    assert reported["in_situ_distance_per_cycle_mm"] == pytest.approx(
        1e3 * row["travel_per_cycle_m"], rel=1e-12
    )
    np.testing.assert_allclose(
        reported["in_situ_displacement_per_cycle_mm"],
        1e3 * np.array(row["displacement_per_cycle_m"]),
        rtol=1e-12,
    )
    assert row["mi_estimator"] == reported["in_situ_mi_estimator"] == "gaussian"
    assert reported["in_situ_mi_bits"] == pytest.approx(row["sensor_motor_mi_bits"], rel=1e-12)
    assert reported["mi_estimator"] == "ross"
