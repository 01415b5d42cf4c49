"""The viewer's controller views: TiPI's matrices as heatmaps, a channel plot, and a legend.

* **Heatmaps** (like lpzrobots' matrixviz) of the controller matrix C (motors × sensors) and the
  model matrix A (sensors × motors) of the session on view, after any recorded step (a step
  slider; "latest step" follows a running session). Each is an HTML table: rows and columns
  labelled with the session's channel names, each cell coloured by `diverging_rgb` over a
  symmetric range ±limit stated under it with a colour bar, and its value written in it. HTML,
  not an image or a plotly figure: a few kB per update, exact colours, real text. Redrawn at most
  `HEATMAP_PERIOD_S` apart (≤ 5 updates/s), from the matrices the worker stored with the step.
* **Channel plot** (like lpzrobots' guilogger): any one sensor, motor, ‖C‖, ‖A‖ (Frobenius) or
  the TiPI estimate over the last 100 / 300 / 1000 / all steps, read from the recorded steps.
* **Legend**: what a pattern key, the MI figures and the TiPI curve are, one line each.

The dashboard calls `show_session`, `add_frame` and `tick` from the viewer's thread; the step
slider's callback runs on viser's pool. One lock guards what both touch.
"""

from __future__ import annotations

import html
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser
import viser.uplot

from server.controller_matrices import ControllerMatrices
from server.errors import NotFound
from server.frames import Frame
from server.records import SessionRecord
from server.sessions import SessionManager

HEATMAP_PERIOD_S = 0.2
"""Shortest time between two heatmap updates (≤ 5 updates/s, whatever the step rate)."""
NEGATIVE_RGB = (33, 102, 172)
"""Colour of −limit (ColorBrewer RdBu's blue, #2166ac)."""
ZERO_RGB = (247, 247, 247)
"""Colour of 0 (#f7f7f7)."""
POSITIVE_RGB = (178, 24, 43)
"""Colour of +limit (ColorBrewer RdBu's red, #b2182b)."""
NAN_RGB = (160, 160, 160)
NICE_LIMITS = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0)
"""The automatic colour range is the smallest of these at least max |entry| of the matrix."""
COLOUR_RANGES = ("auto", "±0.5", "±1", "±2", "±5", "±10")
WINDOWS = ("100", "300", "1000", "all")
"""Window lengths of the channel plot, in control steps."""
DEFAULT_WINDOW = "300"
MAX_PLOT_POINTS = 2000
"""A window longer than this is drawn with every k-th step (said in the plot's title)."""
LOAD_CHUNK_STEPS = 5000
"""Recorded steps read per tick (a long finished session fills the history over a few ticks)."""
PLOT_COLOUR = "#1971c2"
MAX_WRITTEN_COLUMNS = 10
"""Wider heatmaps leave the values out of their cells (too narrow; the tooltip still has it)."""
ROW_HEADER_WIDTH = "96px"
"""Width of a heatmap's row names (the cells share the rest of the panel's width)."""

LEGEND = "\n".join(
    (
        "**Legend**",
        "- **Pattern key** `1-5-4-6-2-3`: one symbol per control step, the motors' signs as a "
        "binary number (first motor the most significant bit; 1 = command > 0, inflate; "
        "0 = deflate), so `5` = 101: motors 1 and 3 inflate, motor 2 deflates. A key is one "
        "cycle (period = its length, 3–11 steps, repeated ≥ 2× exactly), written from its "
        "lexicographically smallest rotation.",
        "- **MI** in the patterns table: sensor-motor mutual information in **bits** (Gaussian, "
        "bias-corrected; the analysis computes nats, 1 bit = ln 2 nats).",
        "- **TiPI** curve: the controller's online estimate in **nats**, ½ ln det Σ − ½ ln det D "
        "over its last max(50, 4n) steps (Σ: propagated prediction errors, D: one-step errors); "
        "none until it holds 4n samples.",
        "- **C** (motors × sensors): how strongly each scaled sensor drives each motor; "
        "**A** (sensors × motors): the model's predicted effect of each motor on each sensor. "
        "Both after the step shown (they choose the next step's motors); red > 0, blue < 0.",
    )
)


def diverging_rgb(value: float, limit: float) -> tuple[int, int, int]:
    """The colour of `value` on the symmetric range ±`limit`: linear in sRGB from
    `NEGATIVE_RGB` (−limit and below) through `ZERO_RGB` (0) to `POSITIVE_RGB` (+limit and
    above); `NAN_RGB` for a non-finite value."""
    if not math.isfinite(value):
        return NAN_RGB
    fraction = max(-1.0, min(1.0, value / limit))
    end = POSITIVE_RGB if fraction >= 0 else NEGATIVE_RGB
    weight = abs(fraction)
    return tuple(  # type: ignore[return-value]
        round(zero + weight * (far - zero)) for zero, far in zip(ZERO_RGB, end, strict=True)
    )


def colour_limit(matrix: np.ndarray, choice: str) -> float:
    """The half-width of the colour range: a fixed choice ("±2"), or for "auto" the smallest
    of `NICE_LIMITS` at least the matrix's largest |entry| (the largest of them beyond)."""
    if choice != "auto":
        return float(choice.removeprefix("±"))
    finite = np.abs(matrix[np.isfinite(matrix)])
    largest = float(finite.max()) if finite.size else 0.0
    return next((limit for limit in NICE_LIMITS if limit >= largest), NICE_LIMITS[-1])


def _css(rgb: tuple[int, int, int]) -> str:
    return f"rgb({rgb[0]}, {rgb[1]}, {rgb[2]})"


def heatmap_html(
    title: str, matrix: np.ndarray, row_names: list[str], column_names: list[str], limit: float
) -> str:
    """A labelled heatmap of `matrix` as an HTML table, with its colour bar and range.

    Cell (i, j) has the attributes `data-row="i"` and `data-col="j"`, the background
    `diverging_rgb(matrix[i, j], limit)`, and the value written in it (up to
    `MAX_WRITTEN_COLUMNS` columns; its tooltip: the full value). Names are escaped (they come
    from robot files)."""
    cell = "padding:3px 2px;text-align:center;font-size:11px;border:1px solid #fff;"
    head = "padding:1px 2px;font-size:10px;font-weight:normal;color:#444;"
    header = "".join(
        f'<th style="{head}writing-mode:vertical-rl;transform:rotate(180deg);'
        f'text-align:left">{html.escape(name)}</th>'
        for name in column_names
    )
    written = len(column_names) <= MAX_WRITTEN_COLUMNS
    rows = []
    for i, name in enumerate(row_names):
        cells = []
        for j in range(len(column_names)):
            value = float(matrix[i, j])
            rgb = diverging_rgb(value, limit)
            ink = "#fff" if abs(value) > 0.6 * limit else "#111"
            text = f"{value:.2f}".replace("-0.00", "0.00") if written else ""
            cells.append(
                f'<td data-row="{i}" data-col="{j}" title="{value:.6g}" '
                f'style="{cell}background:{_css(rgb)};color:{ink}">{text}</td>'
            )
        rows.append(
            f'<tr><th style="{head}text-align:right;white-space:nowrap;overflow:hidden">'
            f"{html.escape(name)}</th>{''.join(cells)}</tr>"
        )
    gradient = ", ".join(_css(rgb) for rgb in (NEGATIVE_RGB, ZERO_RGB, POSITIVE_RGB))
    bar = (
        f'<div style="margin:2px 0 0 0;height:8px;background:linear-gradient(to right, '
        f'{gradient});border:1px solid #ccc"></div>'
        f'<div style="display:flex;justify-content:space-between;font-size:10px;color:#444">'
        f"<span>−{limit:g}</span><span>0</span><span>+{limit:g}</span></div>"
    )
    return (
        f'<div style="font-size:11px;margin:4px 0">'
        f'<div style="font-weight:600">{html.escape(title)}</div>'
        '<table style="border-collapse:collapse;width:100%;table-layout:fixed">'
        f'<colgroup><col style="width:{ROW_HEADER_WIDTH}"></colgroup>'
        f"<tr><th></th>{header}</tr>{''.join(rows)}"
        f"</table>{bar}</div>"
    )


@dataclass(frozen=True)
class Channel:
    """One curve the channel plot can show: its label and how to read it from the history."""

    label: str
    kind: str  # "tipi", "c_norm", "a_norm", "sensor", "motor"
    index: int = 0


def channels_of(record: SessionRecord) -> list[Channel]:
    """The channels of a session the plot offers: TiPI, ‖C‖, ‖A‖, each sensor, each motor."""
    channels = [
        Channel("TiPI (nats)", "tipi"),
        Channel("‖C‖ (Frobenius)", "c_norm"),
        Channel("‖A‖ (Frobenius)", "a_norm"),
    ]
    for i, row in enumerate(record.sensor_channels):
        unit = "" if row[1] in ("1", "") else f" ({row[1]})"
        channels.append(Channel(f"sensor: {row[0]}{unit}", "sensor", i))
    channels += [
        Channel(f"motor: {row[0]}", "motor", i) for i, row in enumerate(record.motor_channels)
    ]
    return channels


class History:
    """A session's recorded steps as growing columns, read through the manager a chunk at a
    time."""

    def __init__(self, record: SessionRecord) -> None:
        self.session_id = record.id
        self.step: list[float] = []
        self.tipi: list[float] = []
        self.sensors: list[np.ndarray] = []
        self.motors: list[np.ndarray] = []
        self.matrix_step: list[float] = []
        self.c_norm: list[float] = []
        self.a_norm: list[float] = []

    def load(self, manager: SessionManager) -> None:
        """Read the steps (and matrices) recorded since the last call, up to a chunk."""
        try:
            if manager.get(self.session_id).steps_done <= len(self.step):
                return  # nothing new (a finished session is read no more)
        except NotFound:  # deleted while on view: the viewer moves on at its next sync
            return
        for stored in manager.steps(self.session_id, len(self.step), LOAD_CHUNK_STEPS):
            self.step.append(float(stored.step))
            tipi = stored.stats.get("tipi")
            self.tipi.append(math.nan if tipi is None else float(tipi))
            self.sensors.append(stored.sensors)
            self.motors.append(stored.motors)
        after = int(self.matrix_step[-1]) + 1 if self.matrix_step else 1
        kept = manager.controller_step_range(self.session_id)
        if kept is None or kept[1] < after:
            return
        last = after + LOAD_CHUNK_STEPS - 1
        for step, matrices in manager.controller_steps(self.session_id, after, last):
            self.matrix_step.append(float(step))
            self.c_norm.append(matrices.c_norm)
            self.a_norm.append(matrices.a_norm)

    def series(self, channel: Channel) -> tuple[np.ndarray, np.ndarray]:
        """(steps, values) of a channel, every recorded step."""
        if channel.kind in ("c_norm", "a_norm"):
            values = self.c_norm if channel.kind == "c_norm" else self.a_norm
            return np.array(self.matrix_step), np.array(values)
        steps = np.array(self.step)
        if channel.kind == "tipi":
            return steps, np.array(self.tipi)
        rows = self.sensors if channel.kind == "sensor" else self.motors
        return steps, np.array([row[channel.index] for row in rows], dtype=np.float64)


def windowed(
    steps: np.ndarray, values: np.ndarray, window: str
) -> tuple[np.ndarray, np.ndarray, int]:
    """The last `window` steps (or all) with finite values, thinned to at most
    `MAX_PLOT_POINTS` (every k-th step, the last one kept); also k."""
    if window != "all" and steps.size:
        kept = steps > steps[-1] - int(window)
        steps, values = steps[kept], values[kept]
    finite = np.isfinite(values)
    steps, values = steps[finite], values[finite]
    stride = max(1, math.ceil(steps.size / MAX_PLOT_POINTS))
    if stride > 1:
        steps, values = steps[::-1][::stride][::-1], values[::-1][::stride][::-1]
    return steps, values, stride


class ControllerPanel:
    """The controller tab: the heatmaps of C and A with their step slider, the channel plot
    and the legend. Build it inside the tab it belongs to."""

    def __init__(self, server: viser.ViserServer, manager: SessionManager) -> None:
        self._server = server
        self._manager = manager
        self._lock = threading.Lock()  # the heatmaps' state
        self._plot_lock = threading.Lock()  # the channel plot's history (loaded and read)
        self._record: SessionRecord | None = None
        self._stored: tuple[int, int] | None = None
        self._wanted_step: int | None = None
        self._shown: tuple[str, int, float, float] | None = None  # (session, step, limits)
        self._asked: tuple[str, int | None, str] | None = None  # (session, step, colour range)
        self._drawn_at = -math.inf
        self._history: History | None = None
        self._channels: list[Channel] = []
        self._plotted: tuple[object, ...] = ()
        gui = server.gui
        with gui.add_folder("controller matrices"):
            self.status = gui.add_markdown("No session on view.")
            self.step_slider = gui.add_slider(
                "step", 1, 2, 1, 1, disabled=True, hint="the step after which C and A are shown"
            )
            self.latest = gui.add_checkbox(
                "latest step", True, hint="follow the newest step of the session"
            )
            self.colour_range = gui.add_dropdown(
                "colour range",
                COLOUR_RANGES,
                initial_value="auto",
                hint="half-width of the symmetric colour range; auto: the smallest of "
                "0.1, 0.2, 0.5, 1, 2, 5, … at least max |entry|",
            )
            self.c_map = gui.add_html("")
            self.a_map = gui.add_html("")
        with gui.add_folder("channel plot"):
            self.channel = gui.add_dropdown(
                "channel", ("TiPI (nats)",), initial_value="TiPI (nats)"
            )
            self.window = gui.add_dropdown("window (steps)", WINDOWS, initial_value=DEFAULT_WINDOW)
            self.plot = gui.add_uplot(
                data=(np.zeros(1), np.zeros(1)),
                series=(
                    viser.uplot.Series(label="step"),
                    viser.uplot.Series(label="TiPI (nats)", stroke=PLOT_COLOUR, width=2),
                ),
                title="TiPI (nats)",
                scales={
                    "x": viser.uplot.Scale(time=False, auto=True),
                    "y": viser.uplot.Scale(auto=True),
                },
                aspect=2.0,
            )
        with gui.add_folder("legend", expand_by_default=True):
            self.legend = gui.add_markdown(LEGEND)
        self.step_slider.on_update(self._slid)
        self.latest.on_update(self._from_browser(self._follow_latest))
        self.colour_range.on_update(self._from_browser(self._redraw))
        self.channel.on_update(self._from_browser(self._replot))
        self.window.on_update(self._from_browser(self._replot))

    # --- the viewer's thread ----------------------------------------------------------------

    def show_session(self, record: SessionRecord | None) -> None:
        """Put a session on view (None: none)."""
        with self._lock:
            self._record = record
            self._stored = None
            self._shown = self._asked = None
            self._wanted_step = None
            self._history = History(record) if record is not None else None
            self._channels = channels_of(record) if record is not None else []
            self._plotted = ()
        options = tuple(c.label for c in self._channels) or ("TiPI (nats)",)
        if tuple(self.channel.options) != options:
            self.channel.options = options  # keeps the choice if the new session has it
        self.tick()

    def add_frame(self, frame: Frame) -> None:
        """A new step of the session on view: follow it if "latest step" is on."""
        with self._lock:
            record = self._record
            if record is None or frame.session_id != record.id:
                return
            if self._stored is not None:
                self._stored = (self._stored[0], max(self._stored[1], frame.step))
            else:
                self._stored = (frame.step, frame.step)
            if self.latest.value:
                self._wanted_step = frame.step
        self._draw_heatmaps()

    def tick(self) -> None:
        """Periodic work (the dashboard's sync): the stored step range, a heatmap update held
        back by the rate limit, and the channel plot's new steps."""
        record = self._record
        if record is None:
            self._set_status("No session on view.")
            self._sync_slider(None)
            self._clear_maps()
            self._clear_plot()
            return
        stored = self._manager.controller_step_range(record.id)
        with self._lock:
            if self._record is not record:
                return
            self._stored = stored
            if stored is not None and (self.latest.value or self._wanted_step is None):
                self._wanted_step = stored[1]
        self._sync_slider(stored)
        self._draw_heatmaps()
        history = self._history
        if history is not None:
            with self._plot_lock:
                history.load(self._manager)
            self._draw_plot()

    # --- heatmaps ---------------------------------------------------------------------------

    def _sync_slider(self, stored: tuple[int, int] | None) -> None:
        if stored is None:
            if not self.step_slider.disabled:
                self.step_slider.disabled = True
            return
        low, high = stored
        # viser needs max > min for a slider; a one-step range shows 1..2 with 2 unreachable.
        if (self.step_slider.min, self.step_slider.max) != (low, max(high, low + 1)):
            self.step_slider.min, self.step_slider.max = low, max(high, low + 1)
        if self.step_slider.disabled:
            self.step_slider.disabled = False
        wanted = self._wanted_step
        if self.latest.value and wanted is not None and self.step_slider.value != wanted:
            self.step_slider.value = wanted  # type: ignore[misc]  # viser types it read-only

    def _draw_heatmaps(self, force: bool = False) -> None:
        """Draw the wanted step's matrices, unless drawn less than `HEATMAP_PERIOD_S` ago
        (the next `tick` or frame draws it then)."""
        with self._lock:
            record, wanted = self._record, self._wanted_step
            now = time.monotonic()
            if record is None or (not force and now - self._drawn_at < HEATMAP_PERIOD_S):
                return
            if record.controller != "tipi" or self._stored is None:
                self._no_model(record)
                return
            choice = self.colour_range.value
            asked = (record.id, wanted, choice)
            if wanted is None or (asked == self._asked and not force):
                return  # that step is on view already (a storage read saved)
            self._asked = asked
            try:
                found = self._manager.controller_steps(record.id, wanted, wanted)
            except NotFound as error:
                self._set_status(f"⚠ {error.message}")
                return
            step, matrices = found[0]
            limit_c = colour_limit(matrices.C, choice)
            limit_a = colour_limit(matrices.A, choice)
            if self._shown == (record.id, step, limit_c, limit_a):
                return
            self._shown = (record.id, step, limit_c, limit_a)
            self._drawn_at = now
            self._show_matrices(record, step, matrices, limit_c, limit_a)

    def _show_matrices(
        self,
        record: SessionRecord,
        step: int,
        matrices: ControllerMatrices,
        limit_c: float,
        limit_a: float,
    ) -> None:
        sensors = [str(row[0]) for row in record.sensor_channels]
        motors = [str(row[0]) for row in record.motor_channels]
        low, high = self._stored or (step, step)
        with self._server.atomic():
            self.c_map.content = heatmap_html(
                f"C: controller, motors × sensors (colour ±{limit_c:g})",
                matrices.C,
                motors,
                sensors,
                limit_c,
            )
            self.a_map.content = heatmap_html(
                f"A: model, sensors × motors (colour ±{limit_a:g})",
                matrices.A,
                sensors,
                motors,
                limit_a,
            )
            # The status last: when it names a step, that step's maps are on view.
            self._set_status(
                f"step **{step}** (stored {low}–{high}) · ‖C‖ = {matrices.c_norm:.3f} · "
                f"‖A‖ = {matrices.a_norm:.3f}"
            )

    def _no_model(self, record: SessionRecord) -> None:
        if record.controller != "tipi":
            text = (
                f"No model to show: this session runs the **{record.controller}** controller; "
                "only TiPI has a controller matrix C and a model A."
            )
        else:
            text = (
                "No matrices stored for this session yet: they come with each recorded step "
                "(a session recorded before they were kept has none)."
            )
        self._set_status(text)
        self._clear_maps()

    def _clear_maps(self) -> None:
        self._shown = self._asked = None
        for heatmap in (self.c_map, self.a_map):
            if heatmap.content:
                heatmap.content = ""

    def _set_status(self, text: str) -> None:
        if self.status.content != text:
            self.status.content = text

    # --- callbacks (viser's pool) -----------------------------------------------------------

    def _from_browser(self, action: Callable[[], None]) -> Callable[[viser.GuiEvent], None]:
        def callback(event: viser.GuiEvent) -> None:
            if event.client is not None:  # not an echo of the viewer's own assignment
                action()

        return callback

    def _slid(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        with self._lock:
            self._wanted_step = round(self.step_slider.value)
        if self.latest.value:
            self.latest.value = False  # type: ignore[misc]  # a browser picked a step: stop following
        self._draw_heatmaps()

    def _follow_latest(self) -> None:
        if self.latest.value:
            with self._lock:
                self._wanted_step = self._stored[1] if self._stored else None
            self._draw_heatmaps(force=True)

    def _redraw(self) -> None:
        self._draw_heatmaps(force=True)

    # --- the channel plot -------------------------------------------------------------------

    def _replot(self) -> None:
        with self._plot_lock:
            self._plotted = ()
        self._draw_plot()

    def _chosen_channel(self) -> Channel | None:
        label = self.channel.value
        return next((c for c in self._channels if c.label == label), None)

    def _draw_plot(self) -> None:
        with self._plot_lock:
            self._draw_plot_locked()

    def _draw_plot_locked(self) -> None:
        history, channel = self._history, self._chosen_channel()
        if history is None or channel is None:
            return
        window = self.window.value
        steps, values = history.series(channel)
        key = (history.session_id, channel, window, steps.size)
        if key == self._plotted:
            return
        self._plotted = key
        steps, values, stride = windowed(steps, values, window)
        title = channel.label + (f" · every {stride}th step" if stride > 1 else "")
        if steps.size == 0:
            steps, values = np.zeros(1), np.full(1, np.nan)
        with self._server.atomic():
            if self.plot.title != title:
                self.plot.title = title
                self.plot.series = (
                    viser.uplot.Series(label="step"),
                    viser.uplot.Series(label=channel.label, stroke=PLOT_COLOUR, width=2),
                )
            self.plot.data = (steps, values)

    def _clear_plot(self) -> None:
        with self._plot_lock:
            self._clear_plot_locked()

    def _clear_plot_locked(self) -> None:
        if self._plotted != ("none",):
            self._plotted = ("none",)
            self.plot.data = (np.zeros(1), np.full(1, np.nan))
