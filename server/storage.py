"""Durable storage of sessions, their recorded steps and uploaded robots: SQLite in WAL mode.

Each thread gets its own connection (WAL lets readers go on while a worker writes); a thread
that ends closes its own (`close_thread_connection`: every session worker does), and the
connections of threads that ended without closing theirs are closed when the next one opens, so
the open files stay as many as the live threads that use the storage. A step, the controller
state after it and TiPI's matrices after it (`controller_steps`) are committed in one
transaction before the worker starts the next step (`synchronous=FULL`), so a crash loses at
most the step in flight, and a restarted server can resume from the last committed step.

A simulated session's voxel poses (`exploration.recording`) go into `pose_frames`, one blob per
control step in the step's transaction (step 0: the rest pose after reset); a rig session has
none. A database made before that table gets it on open.
"""

from __future__ import annotations

import json
import sqlite3
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import fields
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from exploration.parameters import as_recorded
from exploration.recording import PoseFrames, decode_frames, encode_frames, join_encoded
from server.controller_matrices import ControllerMatrices
from server.records import SessionRecord, StepArrays, StoredStep
from server.states import SessionState

SCHEMA = """
CREATE TABLE IF NOT EXISTS sessions (
    id TEXT PRIMARY KEY,
    robot TEXT NOT NULL,
    backend TEXT NOT NULL,
    controller TEXT NOT NULL,
    state TEXT NOT NULL,
    message TEXT NOT NULL,
    parameters TEXT NOT NULL,
    seed INTEGER NOT NULL,
    steps_done INTEGER NOT NULL DEFAULT 0,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL,
    replay_of TEXT,
    pattern TEXT,
    sensor_channels TEXT NOT NULL,
    motor_channels TEXT NOT NULL,
    start_com_m TEXT,
    controller_state TEXT,
    sensor_scale TEXT,
    fell_over_step INTEGER
);
CREATE TABLE IF NOT EXISTS steps (
    session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    step INTEGER NOT NULL,
    time_s REAL NOT NULL,
    motors BLOB NOT NULL,
    sensors BLOB NOT NULL,
    controller_input BLOB NOT NULL,
    stats TEXT NOT NULL,
    com_x_m REAL,
    com_y_m REAL,
    com_z_m REAL,
    body_params TEXT NOT NULL,
    PRIMARY KEY (session_id, step)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS pose_frames (
    session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    step INTEGER NOT NULL,
    blob BLOB NOT NULL,
    PRIMARY KEY (session_id, step)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS robots (
    name TEXT PRIMARY KEY,
    filename TEXT NOT NULL,
    data BLOB NOT NULL,
    created_at TEXT NOT NULL
);
"""

COM_COLUMNS = ("com_x_m", "com_y_m", "com_z_m")
JSON_COLUMNS = {"parameters", "replay_of", "pattern", "sensor_channels", "motor_channels"}
JSON_COLUMNS |= {"start_com_m", "controller_state", "sensor_scale"}

CONTROLLER_SCHEMA = """
CREATE TABLE IF NOT EXISTS controller_steps (
    session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    step INTEGER NOT NULL,
    n_sensors INTEGER NOT NULL,
    n_motors INTEGER NOT NULL,
    c BLOB NOT NULL,
    a BLOB NOT NULL,
    h BLOB NOT NULL,
    b BLOB NOT NULL,
    PRIMARY KEY (session_id, step)
);
"""
"""TiPI's C, A, h, b after each step (float64 blobs), for the controller views: a table of its
own, so a database made before it gets it on open (sessions without TiPI have no rows). A rowid
table: WITHOUT ROWID spills rows over about 1 kB (a 10 × 7 body's) into overflow pages."""

ADDED_SESSION_COLUMNS = {"sensor_scale": "TEXT", "fell_over_step": "INTEGER"}
"""Session columns added after the first schema: a database made before gets them on open."""


def now_utc() -> str:
    """The current time as ISO 8601 (UTC, seconds)."""
    return datetime.now(UTC).isoformat(timespec="seconds")


SESSION_COLUMNS = tuple(item.name for item in fields(SessionRecord))


def _encode(column: str, value: Any) -> Any:
    if column in JSON_COLUMNS and value is not None:
        return json.dumps(value)
    return value


def _session(row: sqlite3.Row) -> SessionRecord:
    values = {
        name: json.loads(row[name]) if name in JSON_COLUMNS and row[name] is not None else row[name]
        for name in SESSION_COLUMNS
    }
    values["state"] = SessionState(values["state"])
    values["parameters"] = as_recorded(values["parameters"])
    return SessionRecord(**values)


def _blob(array: np.ndarray) -> bytes:
    return np.ascontiguousarray(array, dtype=np.float64).tobytes()


def _array(blob: bytes) -> np.ndarray:
    return np.frombuffer(blob, dtype=np.float64).copy()


def _matrices(row: sqlite3.Row) -> ControllerMatrices:
    n, m = row["n_sensors"], row["n_motors"]
    return ControllerMatrices.of(
        _array(row["c"]).reshape(m, n),
        _array(row["a"]).reshape(n, m),
        _array(row["h"]),
        _array(row["b"]),
    )


class Storage:
    """The service's database; safe to use from any thread."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._local = threading.local()
        self._connections: dict[threading.Thread, sqlite3.Connection] = {}
        self._lock = threading.Lock()
        self._closed = False
        self._connection().executescript(SCHEMA)
        self._connection().executescript(CONTROLLER_SCHEMA)
        self._add_missing_columns()

    def _add_missing_columns(self) -> None:
        connection = self._connection()
        present = {row[1] for row in connection.execute("PRAGMA table_info(sessions)")}
        for name, kind in ADDED_SESSION_COLUMNS.items():
            if name not in present:
                connection.execute(f"ALTER TABLE sessions ADD COLUMN {name} {kind}")

    def _connection(self) -> sqlite3.Connection:
        connection = getattr(self._local, "connection", None)
        if connection is None:
            if self._closed:
                raise RuntimeError("the storage is closed")
            connection = sqlite3.connect(
                self.path, timeout=30.0, isolation_level=None, check_same_thread=False
            )
            connection.row_factory = sqlite3.Row
            connection.execute("PRAGMA journal_mode=WAL")
            # Commits of the API's threads survive a crash of the process (WAL, NORMAL); the
            # workers' step commits also survive power loss (FULL, set in `append_step`), and
            # each of those syncs every earlier commit in the WAL with it.
            connection.execute("PRAGMA synchronous=NORMAL")
            connection.execute("PRAGMA foreign_keys=ON")
            with self._lock:
                if self._closed:
                    connection.close()
                    raise RuntimeError("the storage is closed")
                self._close_orphans_locked()
                self._connections[threading.current_thread()] = connection
            self._local.connection = connection
        return connection

    def _close_orphans_locked(self) -> None:
        """Close the connections of threads that have ended (their thread-local is gone)."""
        for thread in [thread for thread in self._connections if not thread.is_alive()]:
            self._connections.pop(thread).close()

    def close_thread_connection(self) -> None:
        """Close the calling thread's connection, if it has one (a thread calls this as it
        ends); a later call from the same thread opens a new one. Safe after `close`."""
        connection: sqlite3.Connection | None = getattr(self._local, "connection", None)
        if connection is None:
            return
        self._local.connection = None
        self._local.durable = False
        with self._lock:
            if self._connections.get(threading.current_thread()) is connection:
                del self._connections[threading.current_thread()]
        connection.close()

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        connection = self._connection()
        connection.execute("BEGIN IMMEDIATE")
        try:
            yield connection
        except BaseException:
            connection.execute("ROLLBACK")
            raise
        connection.execute("COMMIT")

    def close(self) -> None:
        """Close every connection; later calls raise."""
        with self._lock:
            self._closed = True
            for connection in self._connections.values():
                connection.close()
            self._connections.clear()

    # --- sessions ---------------------------------------------------------------------------

    def add_session(self, record: SessionRecord) -> None:
        """Store a new session."""
        names = ", ".join(SESSION_COLUMNS)
        marks = ", ".join("?" for _ in SESSION_COLUMNS)
        values = [_encode(name, getattr(record, name)) for name in SESSION_COLUMNS]
        with self._transaction() as connection:
            connection.execute(f"INSERT INTO sessions ({names}) VALUES ({marks})", values)

    def session(self, session_id: str) -> SessionRecord | None:
        """A session, or None."""
        columns = ", ".join(SESSION_COLUMNS)
        row = (
            self._connection()
            .execute(f"SELECT {columns} FROM sessions WHERE id = ?", (session_id,))
            .fetchone()
        )
        return None if row is None else _session(row)

    def sessions(self, offset: int = 0, limit: int = 100) -> tuple[list[SessionRecord], int]:
        """A page of sessions, newest first, and the total count."""
        connection = self._connection()
        columns = ", ".join(SESSION_COLUMNS)
        rows = connection.execute(
            f"SELECT {columns} FROM sessions ORDER BY created_at DESC, rowid DESC LIMIT ? OFFSET ?",
            (limit, offset),
        ).fetchall()
        count = connection.execute("SELECT COUNT(*) FROM sessions").fetchone()[0]
        return [_session(row) for row in rows], count

    def session_ids_in(self, states: Iterable[str]) -> list[str]:
        """Ids of the sessions in any of `states`."""
        wanted = tuple(str(state) for state in states)
        marks = ", ".join("?" for _ in wanted)
        rows = self._connection().execute(
            f"SELECT id FROM sessions WHERE state IN ({marks})", wanted
        )
        return [row[0] for row in rows]

    def update_session(self, session_id: str, **values: Any) -> None:
        """Change some columns of a session (and its `updated_at`)."""
        values["updated_at"] = now_utc()
        assignments = ", ".join(f"{name} = ?" for name in values)
        encoded = [_encode(name, value) for name, value in values.items()]
        with self._transaction() as connection:
            connection.execute(
                f"UPDATE sessions SET {assignments} WHERE id = ?", [*encoded, session_id]
            )

    def delete_session(self, session_id: str) -> None:
        """Remove a session and its steps."""
        with self._transaction() as connection:
            connection.execute("DELETE FROM sessions WHERE id = ?", (session_id,))

    def controller_state(self, session_id: str) -> dict[str, Any] | None:
        """The controller state saved with the last committed step, or None."""
        row = (
            self._connection()
            .execute("SELECT controller_state FROM sessions WHERE id = ?", (session_id,))
            .fetchone()
        )
        return None if row is None or row[0] is None else json.loads(row[0])

    # --- steps ------------------------------------------------------------------------------

    def append_step(
        self,
        session_id: str,
        step: StoredStep,
        controller_state: dict[str, Any],
        poses: PoseFrames | None = None,
        *,
        matrices: ControllerMatrices | None = None,
    ) -> None:
        """Commit one step, the controller state after it, the step's pose frames and TiPI's
        matrices after it (each if given), atomically and durably."""
        com = [None if not np.isfinite(v) else float(v) for v in step.com_position_m]
        if not getattr(self._local, "durable", False):
            self._connection().execute("PRAGMA synchronous=FULL")
            self._local.durable = True
        with self._transaction() as connection:
            connection.execute(
                "INSERT INTO steps VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    session_id,
                    step.step,
                    step.time_s,
                    _blob(step.motors),
                    _blob(step.sensors),
                    _blob(step.controller_input),
                    json.dumps(step.stats),
                    *com,
                    json.dumps(step.body_params),
                ),
            )
            connection.execute(
                "UPDATE sessions SET steps_done = ?, controller_state = ?, updated_at = ? "
                "WHERE id = ?",
                (step.step, json.dumps(controller_state), now_utc(), session_id),
            )
            if poses is not None:
                self._insert_poses(connection, session_id, step.step, poses)
            if matrices is not None:
                connection.execute(
                    "INSERT INTO controller_steps VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                    (
                        session_id,
                        step.step,
                        matrices.n_sensors,
                        matrices.n_motors,
                        *(_blob(m) for m in (matrices.C, matrices.A, matrices.h, matrices.b)),
                    ),
                )

    def put_pose_frames(self, session_id: str, step: int, poses: PoseFrames) -> None:
        """Store the pose frames of `step` (0: the rest pose), replacing any stored before (a
        resumed session records its rest pose again, the same)."""
        with self._transaction() as connection:
            self._insert_poses(connection, session_id, step, poses)

    @staticmethod
    def _insert_poses(
        connection: sqlite3.Connection, session_id: str, step: int, poses: PoseFrames
    ) -> None:
        connection.execute(
            "INSERT OR REPLACE INTO pose_frames VALUES (?, ?, ?)",
            (session_id, step, encode_frames(poses)),
        )

    def pose_frames(
        self, session_id: str, from_step: int = 0, to_step: int | None = None
    ) -> PoseFrames | None:
        """The stored pose frames of steps `from_step` .. `to_step` (inclusive; None: to the
        last), in time order; None when the session has none in that range (a rig session, an
        unknown one, or a range past its end). Positions are within
        `exploration.recording.position_error_bound_m` of the simulated ones."""
        parts = [decode_frames(blob) for blob in self._pose_blobs(session_id, from_step, to_step)]
        return PoseFrames.concatenate(parts) if parts else None

    def pose_blob(
        self, session_id: str, from_step: int = 0, to_step: int | None = None
    ) -> bytes | None:
        """The frames of `pose_frames` as one `exploration.recording` blob (the stored codes
        joined, not quantised again), or None."""
        blobs = self._pose_blobs(session_id, from_step, to_step)
        return join_encoded(blobs) if blobs else None

    def _pose_blobs(self, session_id: str, from_step: int, to_step: int | None) -> list[bytes]:
        last = -1 if to_step is None else to_step
        rows = self._connection().execute(
            "SELECT blob FROM pose_frames WHERE session_id = ? AND step >= ? "
            "AND (? < 0 OR step <= ?) ORDER BY step",
            (session_id, from_step, last, last),
        )
        return [bytes(row[0]) for row in rows]

    def pose_steps(self, session_id: str) -> list[int]:
        """The steps that have stored pose frames, in order."""
        rows = self._connection().execute(
            "SELECT step FROM pose_frames WHERE session_id = ? ORDER BY step", (session_id,)
        )
        return [row[0] for row in rows]

    def pose_bytes(self, session_id: str) -> int:
        """Total size of a session's stored pose blobs (bytes)."""
        query = "SELECT COALESCE(SUM(LENGTH(blob)), 0) FROM pose_frames WHERE session_id = ?"
        return int(self._connection().execute(query, (session_id,)).fetchone()[0])

    def step_count(self, session_id: str) -> int:
        """How many steps a session has recorded."""
        query = "SELECT COUNT(*) FROM steps WHERE session_id = ?"
        return self._connection().execute(query, (session_id,)).fetchone()[0]

    def steps(self, session_id: str, offset: int = 0, limit: int = -1) -> list[StoredStep]:
        """Recorded steps in order (`limit` -1: all from `offset`)."""
        rows = self._connection().execute(
            "SELECT * FROM steps WHERE session_id = ? ORDER BY step LIMIT ? OFFSET ?",
            (session_id, limit, offset),
        )
        return [
            StoredStep(
                step=row["step"],
                time_s=row["time_s"],
                motors=_array(row["motors"]),
                sensors=_array(row["sensors"]),
                controller_input=_array(row["controller_input"]),
                stats=json.loads(row["stats"]),
                com_position_m=np.array(
                    [np.nan if row[c] is None else row[c] for c in COM_COLUMNS], dtype=np.float64
                ),
                body_params=json.loads(row["body_params"]),
            )
            for row in rows
        ]

    def step_arrays(self, session_id: str) -> StepArrays:
        """Every recorded step of a session as arrays."""
        steps = self.steps(session_id)

        def stacked(name: str) -> np.ndarray:
            rows = [getattr(step, name) for step in steps]
            return np.array(rows, dtype=np.float64) if rows else np.zeros((0, 0))

        return StepArrays(
            step=np.array([s.step for s in steps], dtype=np.int64),
            time_s=np.array([s.time_s for s in steps], dtype=np.float64),
            motors=stacked("motors"),
            sensors=stacked("sensors"),
            controller_input=stacked("controller_input"),
            com_position_m=stacked("com_position_m").reshape(-1, 3),
            stats=[s.stats for s in steps],
        )

    # --- TiPI's matrices per step ---------------------------------------------------------

    def controller_steps(
        self, session_id: str, first: int = 1, last: int = 2**62
    ) -> list[tuple[int, ControllerMatrices]]:
        """(step, matrices) of the recorded steps `first` to `last` (inclusive), in order."""
        rows = self._connection().execute(
            "SELECT * FROM controller_steps WHERE session_id = ? AND step BETWEEN ? AND ? "
            "ORDER BY step",
            (session_id, first, last),
        )
        return [(row["step"], _matrices(row)) for row in rows]

    def controller_step_range(self, session_id: str) -> tuple[int, int] | None:
        """The first and last step with stored matrices, or None if it has none."""
        query = "SELECT MIN(step), MAX(step) FROM controller_steps WHERE session_id = ?"
        first, last = self._connection().execute(query, (session_id,)).fetchone()
        return None if first is None else (first, last)

    # --- uploaded robots --------------------------------------------------------------------

    def add_robot(self, name: str, filename: str, data: bytes) -> None:
        """Store an uploaded robot file (replacing one of the same name)."""
        with self._transaction() as connection:
            connection.execute(
                "INSERT OR REPLACE INTO robots VALUES (?, ?, ?, ?)",
                (name, filename, data, now_utc()),
            )

    def robot_file(self, name: str) -> bytes | None:
        """The bytes of an uploaded robot, or None."""
        query = "SELECT data FROM robots WHERE name = ?"
        row = self._connection().execute(query, (name,)).fetchone()
        return None if row is None else bytes(row[0])

    def robot_names(self) -> list[str]:
        """Names of the uploaded robots, oldest first."""
        rows = self._connection().execute("SELECT name FROM robots ORDER BY created_at, name")
        return [row[0] for row in rows]

    def delete_robot(self, name: str) -> bool:
        """Remove an uploaded robot; whether there was one of that name."""
        with self._transaction() as connection:
            cursor = connection.execute("DELETE FROM robots WHERE name = ?", (name,))
        return cursor.rowcount > 0
