"""Bytes per step of TiPI's stored matrices (the `controller_steps` table).

Run: ``uv run python bench/bench_controller_store.py [--steps 2000]``. Appends `--steps` steps
with random C, A, h, b to a fresh database for the inchworm's size (6 sensors, 3 motors) and a
bigger body (10 sensors, 7 motors), then prints the payload (8·(2nm + n + m) bytes) and what the
table and its key index take in SQLite's pages (`dbstat`): bytes used, and whole pages.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from server.controller_matrices import ControllerMatrices, stored_bytes
from server.records import SessionRecord, StoredStep
from server.states import SessionState
from server.storage import Storage


def measure(n_sensors: int, n_motors: int, steps: int) -> tuple[float, float]:
    """(bytes used, bytes of pages) per step of the table."""
    with tempfile.TemporaryDirectory() as folder:
        storage = Storage(Path(folder) / "bench.sqlite")
        storage.add_session(
            SessionRecord(
                id="s",
                robot="r",
                backend="sim",
                controller="tipi",
                state=SessionState.CREATED,
                message="",
                parameters={},
                seed=1,
                steps_done=0,
                created_at="",
                updated_at="",
                replay_of=None,
                pattern=None,
                sensor_channels=[],
                motor_channels=[],
            )
        )
        rng = np.random.default_rng(0)
        for step in range(1, steps + 1):
            stored = StoredStep(
                step,
                0.1 * step,
                rng.normal(size=n_motors),
                rng.normal(size=n_sensors),
                rng.normal(size=n_sensors),
                {},
                np.zeros(3),
            )
            matrices = ControllerMatrices.of(
                rng.normal(size=(n_motors, n_sensors)),
                rng.normal(size=(n_sensors, n_motors)),
                rng.normal(size=n_motors),
                rng.normal(size=n_sensors),
            )
            storage.append_step("s", stored, {}, matrices=matrices)
        connection = storage._connection()
        connection.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        used, pages = connection.execute(
            "SELECT SUM(pgsize - unused), SUM(pgsize) FROM dbstat WHERE name IN "
            "(SELECT name FROM sqlite_master WHERE tbl_name = 'controller_steps')"
        ).fetchone()
        storage.close()
    return used / steps, pages / steps


def main() -> None:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    for name, n_sensors, n_motors in (("inchworm", 6, 3), ("10 × 7", 10, 7)):
        used, pages = measure(n_sensors, n_motors, args.steps)
        print(
            f"{name}: payload {stored_bytes(n_sensors, n_motors)} B/step, "
            f"{used:.0f} B/step used in the table, {pages:.0f} B/step of pages"
        )


if __name__ == "__main__":
    main()
