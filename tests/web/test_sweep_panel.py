"""The viewer's sweep table: it lists a sweep's cells as GET /sweeps/{id} reads them, and "open
run" makes a session of the cell's robot, parameters and seed and puts it on view."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

from experiment.sweep import PROGRESS_FILE, SPEC_FILE, write_table
from experiment.sweep_cell import identity_row
from experiment.sweep_spec import expand
from server.sessions import SessionManager
from server.sweeps import SWEEPS_DIR
from tests.experiment.sweep_checks import quick_spec
from tests.web.browser import wait_for
from web.viewer import Viewer

TIMEOUT_S = 15.0


def finished_sweep(data_dir: Path) -> dict:
    """A sweep folder as a finished one-cell sweep leaves it; its row."""
    folder = data_dir / SWEEPS_DIR / "a1b2c3"
    folder.mkdir(parents=True)
    (folder / SPEC_FILE).write_text('name = "tiny"\n[grid]\nseed = [7]\n')
    (cell,) = expand(quick_spec({"seed": [7], "eps_c": [3.5]}), folder / "robots")
    row = identity_row(cell) | {"status": "done", "patterns": 2, "net_travel_mm": 1.25}
    write_table(folder, [row])
    progress = {"total": 1, "done": 1, "running": 0, "failed": 0, "diverged": 0}
    (folder / PROGRESS_FILE).write_text(json.dumps(progress | {"state": "finished"}))
    return row


def test_the_sweep_tab_lists_the_cells_and_opens_a_cell_s_run(
    manager: SessionManager, tmp_path: Path
) -> None:
    row = finished_sweep(tmp_path)
    viewer = Viewer(manager, manager.bus, port=0).start()
    try:
        panel = viewer._dashboard.sweeps
        panel.refresh()
        assert panel.picker.value == "a1b2c3"
        assert "**tiny**: finished, 1 done" in panel.status.content
        assert f"| {row['key'][:8]} | 3.5 | 7 | done | 2 | 1.25 | – |" in panel.table.content
        event = SimpleNamespace(client_id=1, client=None)
        panel._open(event)  # type: ignore[arg-type]
        opened = wait_for(lambda: viewer._requested, TIMEOUT_S, "the cell's session")
        record = manager.get(opened)
        assert record.seed == 7 and record.robot == "inchworm"
        assert record.parameters["eps_c"] == 3.5 and record.parameters["steps"] == 20
        assert record.parameters["control_interval_s"] == 0.2
        wait_for(lambda: viewer.session_id == opened, TIMEOUT_S, "the cell's run on view")
    finally:
        viewer.stop()
