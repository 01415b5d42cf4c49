"""Sweeps run by the service: each one a `voxplore sweep` child process, so the service stays
responsive and its sessions keep their cores.

    sweeps = SweepManager(settings)
    record = sweeps.create(spec_toml)        # validated; starts at once
    sweeps.status(record.id)                 # progress (progress.json) and the table's rows
    sweeps.stop(record.id)                   # the cells in flight end, the rest wait
    sweeps.close()                           # at shutdown: stop and end every child

A sweep lives in DATA_DIR/sweeps/ID/ (the layout of `experiment.sweep`, plus `sweep.log`, the
child's output). Its child runs on `settings.sweep_cpus` CPUs (default: all cores but one, left
to the service and its sessions) with `settings.sweep_backend`, at a lower priority
(`settings.worker_nice`), so a session's steps come first. The service sweeps built-in robots
and morphology generators only; a VoxCAD file is for the command line.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
import signal
import subprocess
import sys
import threading
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from experiment.sweep import PROGRESS_FILE, SPEC_FILE, read_table
from experiment.sweep_spec import SweepSpecError, expand, parse_spec
from server.errors import InvalidInput, NotFound, WrongState
from server.settings import Settings
from sim.robots import ROBOT_NAMES

SWEEPS_DIR = "sweeps"
LOG_FILE = "sweep.log"
PID_FILE = "sweep.pid"
"""The child's process id, so that any reader (the viewer too) tells a running sweep."""
STOP_WAIT_S = 5.0
"""How long `close` waits for a child after each signal before the next (TERM, TERM, KILL)."""


@dataclass(frozen=True)
class SweepRecord:
    """A sweep of the service.

    Attributes:
        id: its id (the name of its folder).
        name: the spec's name.
        folder: its folder.
        cells: its cell count.
    """

    id: str
    name: str
    folder: Path
    cells: int


class SweepManager:
    """Starts, lists, reads and stops the service's sweeps."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.root = settings.data_dir / SWEEPS_DIR
        self._children: dict[str, subprocess.Popen[bytes]] = {}
        self._lock = threading.Lock()

    def create(self, spec_toml: str) -> SweepRecord:
        """Validate a spec (TOML text) and start it; `InvalidInput` says what is wrong."""
        try:
            data = tomllib.loads(spec_toml)
        except tomllib.TOMLDecodeError as error:
            raise InvalidInput(f"the spec is not valid TOML: {error}", ("body", "spec")) from None
        sweep_id = secrets.token_hex(6)
        folder = self.root / sweep_id
        try:
            spec = parse_spec(data, name=f"sweep-{sweep_id}", base_dir=folder)
            _built_in_robots_only(spec.settings, spec.grid, spec.cells)
            cells = expand(spec, folder / "robots")
        except SweepSpecError as error:
            raise InvalidInput(str(error), ("body", "spec")) from None
        limit = self.settings.max_steps
        for index, cell in enumerate(cells, start=1):
            if cell.settings.steps > limit:  # the limit of a session holds for a sweep's cells
                raise InvalidInput(
                    f"cell {index} asks for {cell.settings.steps} steps; this server allows at "
                    f"most {limit} (VOXPLORE_MAX_STEPS)",
                    ("body", "spec"),
                )
        folder.mkdir(parents=True)
        (folder / SPEC_FILE).write_text(spec_toml)
        self._start(sweep_id, folder)
        return SweepRecord(sweep_id, spec.name, folder, len(cells))

    def _start(self, sweep_id: str, folder: Path) -> None:
        settings = self.settings
        command = [
            sys.executable,
            "-c",
            f"import os, sys; os.nice({settings.worker_nice}); from server.cli import main; "
            "sys.exit(main(sys.argv[1:]))",
            "sweep",
            str(folder / SPEC_FILE),
            "--out",
            str(folder),
            "--backend",
            settings.sweep_backend,
            "--cpus",
            str(settings.sweep_cpus),
            "--quiet",
        ]
        with (folder / LOG_FILE).open("ab") as log, self._lock:
            child = subprocess.Popen(
                command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
            self._children[sweep_id] = child
        (folder / PID_FILE).write_text(f"{child.pid}\n")

    def list_ids(self) -> list[str]:
        """Ids of every sweep in the data folder, newest first."""
        if not self.root.is_dir():
            return []
        folders = [p for p in self.root.iterdir() if (p / SPEC_FILE).is_file()]
        return [p.name for p in sorted(folders, key=lambda p: p.stat().st_mtime, reverse=True)]

    def status(self, sweep_id: str, with_cells: bool = True) -> dict[str, Any]:
        """A sweep's name, state, progress and (with `with_cells`) its table's rows."""
        folder = self._folder(sweep_id)
        progress = _read_json(folder / PROGRESS_FILE) or {}
        state = progress.get("state", "starting")
        if state in ("starting", "running") and not self._alive(sweep_id, folder):
            state = "interrupted"  # its process ended (or a previous service's did) mid-sweep
        try:
            name = str(tomllib.loads((folder / SPEC_FILE).read_text()).get("name", sweep_id))
        except (OSError, tomllib.TOMLDecodeError):
            name = sweep_id
        status: dict[str, Any] = {
            "id": sweep_id,
            "name": name,
            "state": state,
            "progress": progress,
        }
        if with_cells:
            status["cells"] = [_plain(row) for row in read_table(folder)]
        return status

    def stop(self, sweep_id: str) -> dict[str, Any]:
        """Ask a running sweep to end after its cells in flight."""
        self._folder(sweep_id)
        child = self._children.get(sweep_id)
        if child is None or child.poll() is not None:
            raise WrongState(f"sweep {sweep_id} is not running")
        child.send_signal(signal.SIGTERM)
        return self.status(sweep_id, with_cells=False)

    def cell_folder(self, sweep_id: str, key: str) -> Path:
        """The folder of one cell's output."""
        folder = self._folder(sweep_id) / "cells" / key
        if not key.isalnum() or not folder.is_dir():
            raise NotFound(f"sweep {sweep_id} has no cell {key!r}")
        return folder

    def _alive(self, sweep_id: str, folder: Path) -> bool:
        child = self._children.get(sweep_id)
        if child is not None:
            return child.poll() is None  # (and reaps it once it ended)
        try:
            os.kill(int((folder / PID_FILE).read_text()), 0)  # another manager's child
        except (OSError, ValueError):
            return False
        return True

    def close(self) -> None:
        """End every child: a stop, then an abort, then a kill."""
        with self._lock:
            children = list(self._children.values())
        for signum in (signal.SIGTERM, signal.SIGTERM, signal.SIGKILL):
            alive = [child for child in children if child.poll() is None]
            for child in alive:
                _signal_group(child, signum)
            for child in alive:
                try:
                    child.wait(STOP_WAIT_S)
                except subprocess.TimeoutExpired:
                    continue

    def _folder(self, sweep_id: str) -> Path:
        folder = self.root / sweep_id
        if not sweep_id.isalnum() or not (folder / SPEC_FILE).is_file():
            raise NotFound(f"no sweep {sweep_id!r}; GET /sweeps lists them")
        return folder


def _built_in_robots_only(*tables: Any) -> None:
    values: list[Any] = []
    for table in tables:
        for item in table if isinstance(table, list) else [table]:
            robot = item.get("robot")
            values += robot if isinstance(robot, list) else [robot]
    for robot in values:
        if isinstance(robot, str) and robot not in ROBOT_NAMES:
            raise SweepSpecError(
                f"robot {robot!r}: the service sweeps the built-in robots "
                f"({', '.join(ROBOT_NAMES)}) and morphology generators; sweep a VoxCAD file "
                "with `voxplore sweep` on the command line"
            )


def _signal_group(child: subprocess.Popen[bytes], signum: int) -> None:
    with contextlib.suppress(ProcessLookupError):  # it ended meanwhile
        if signum == signal.SIGKILL:
            os.killpg(child.pid, signum)  # with whatever it started (its pool, its Ray)
        else:
            child.send_signal(signum)


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _plain(value: Any) -> Any:
    """JSON-safe: NaN and infinities as None."""
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_plain(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
