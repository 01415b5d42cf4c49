"""The viewer's sweep table: the service's sweeps, their cells, and a cell's run on view.

A "Sweeps" tab lists the sweeps of the data folder (`server.sweeps`, the same reading as
`GET /sweeps/{id}`) with their progress and a table of cells; "open run" of a cell creates a
session with the cell's robot, exploration parameters and seed (what `POST /sessions` would be
sent) and shows it: press start to watch that exploration run. Reading is on demand ("refresh"),
so the tab costs nothing while nobody looks.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import viser

from server.schemas import ExplorationParameters, SessionCreate
from server.sweeps import SweepManager

MAX_CELL_ROWS = 40
"""Cells shown in the table (the REST API has them all)."""
NO_SWEEP = "(no sweep)"
NO_CELL = "(no cell)"


def cells_markdown(cells: list[dict[str, Any]]) -> str:
    """A sweep's cells as a Markdown table: key, axes, status, patterns, travel, MI."""
    if not cells:
        return "No cell has ended yet."
    axes = sorted({axis for cell in cells for axis in json.loads(cell.get("axes_json") or "{}")})
    lines = [
        "| cell | " + " | ".join(axes) + " | status | patterns | net travel mm | MI bits |",
        "|" + " --- |" * (len(axes) + 5),
    ]
    for cell in cells[:MAX_CELL_ROWS]:
        values = json.loads(cell.get("axes_json") or "{}")
        lines.append(
            f"| {cell['key'][:8]} | "
            + " | ".join(str(values.get(axis, "")) for axis in axes)
            + f" | {cell['status']} | {_shown(cell.get('patterns'))} | "
            f"{_shown(cell.get('net_travel_mm'))} | {_shown(cell.get('mi_bits_mean'))} |"
        )
    if len(cells) > MAX_CELL_ROWS:
        lines.append(f"\n… and {len(cells) - MAX_CELL_ROWS} more (GET /sweeps/ID has them all).")
    return "\n".join(lines)


def session_request(cell: dict[str, Any]) -> SessionCreate:
    """The session of a cell's run: its robot, parameters and seed."""
    parameters = {name: cell[name] for name in ExplorationParameters.model_fields if name in cell}
    return SessionCreate.model_validate(
        {"robot": cell["robot"], "parameters": parameters, "seed": cell["seed"]}
    )


class SweepPanel:
    """The "Sweeps" tab: pick a sweep, read its cells, open a cell's run."""

    def __init__(
        self,
        gui: viser.GuiApi,
        sweeps: SweepManager,
        open_session: Callable[[SessionCreate], None],
        allowed: Callable[[viser.GuiEvent], bool],
    ) -> None:
        self._sweeps = sweeps
        self._open_session = open_session
        self._allowed = allowed
        self._cells: dict[str, dict[str, Any]] = {}
        self.picker = gui.add_dropdown("sweep", (NO_SWEEP,), initial_value=NO_SWEEP)
        self.picker.on_update(lambda _: self.refresh())
        refresh = gui.add_button("refresh", icon=viser.Icon.REFRESH)
        refresh.on_click(lambda _: self.refresh())
        self.status = gui.add_markdown("Sweeps started with POST /sweeps appear here.")
        self.table = gui.add_markdown("")
        self.cell = gui.add_dropdown("cell", (NO_CELL,), initial_value=NO_CELL)
        self.open_button = gui.add_button(
            "open run",
            icon=viser.Icon.PLAYER_PLAY,
            hint="a session with the cell's robot, "
            "parameters and seed; press start on the Session tab to watch it",
        )
        self.open_button.on_click(self._open)

    def refresh(self) -> None:
        """Read the sweeps and the picked sweep's cells again."""
        ids = self._sweeps.list_ids()
        options = tuple(ids) or (NO_SWEEP,)
        self.picker.options = options
        if self.picker.value not in options:
            self.picker.value = options[0]  # type: ignore[misc]  # its setter syncs
        if self.picker.value == NO_SWEEP:
            return
        sweep = self._sweeps.status(self.picker.value)
        p = sweep["progress"]
        self.status.content = (
            f"**{sweep['name']}**: {sweep['state']}, {p.get('done', 0)} done, "
            f"{p.get('running', 0)} running, {p.get('failed', 0)} failed, "
            f"{p.get('diverged', 0)} diverged of {p.get('total', '?')} cells"
            + (f"; about {p['eta_s']:.0f} s left" if p.get("eta_s") else "")
        )
        self.table.content = cells_markdown(sweep["cells"])
        self._cells = {
            f"{cell['key'][:8]} {cell.get('axes_json', '')}": cell
            for cell in sweep["cells"]
            if cell["status"] == "done"
        }
        cell_options = tuple(self._cells) or (NO_CELL,)
        self.cell.options = cell_options
        if self.cell.value not in cell_options:
            self.cell.value = cell_options[0]  # type: ignore[misc]

    def _open(self, event: viser.GuiEvent) -> None:
        cell = self._cells.get(self.cell.value)
        if cell is None or not self._allowed(event):
            return
        self._open_session(session_request(cell))


def _shown(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.2f}" if isinstance(value, float) else str(value)
