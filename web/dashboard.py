"""The viewer's GUI: session picker and controls, parameter sliders, live plots, patterns.

Every control goes through the `SessionManager`, the same calls the REST API makes: the sliders
call `update_parameters` (what `PATCH /sessions/{id}/parameters` calls), so a slider and a
`PATCH` always agree, and the viewer shows a change made over REST within `SYNC_PERIOD_S`.

GUI callbacks run on viser's thread pool; they only call the manager and ask the viewer to show
a session. Everything else (plots, status, slider values) is written by the viewer's thread.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import viser
from pydantic import ValidationError

from exploration.errors import validation_message
from server.catalog import StoredUpload
from server.errors import ServiceError
from server.frames import Frame
from server.records import SessionRecord, StoredStep
from server.schemas import PatternPublic, SessionCreate
from server.sessions import SessionManager
from server.states import ALLOWED_FROM, TERMINAL, Action, SessionState
from server.sweeps import SweepManager
from web.access import ViewerAccess
from web.controller_view import ControllerPanel
from web.export import ExportPanel
from web.patterns import MAX_PATTERN_ROWS, patterns_markdown
from web.playback import PLAYBACK_MODES, PlaybackMode
from web.plots import PlotSet
from web.robot_upload import RobotUploadPanel
from web.sweeps import SweepPanel
from web.timeline import Timeline

logger = logging.getLogger(__name__)

ParameterName = Literal["noise", "eps_c", "eps_a", "actuation_amplitude"]
ControllerChoice = Literal["tipi", "sine", "babbling"]
CONTROLLERS: tuple[ControllerChoice, ...] = ("tipi", "sine", "babbling")

RunChoice = Literal["TiPI learning", "learning-off control", "seeded-wave control"]
RUNS: dict[RunChoice, dict[str, Any]] = {
    "TiPI learning": {},
    "learning-off control": {"eps_c": 0.0, "eps_a": 0.0},
    "seeded-wave control": {"start": "seeded_wave", "sensor_scaling": "fixed"},
}
"""The runs the "new session" folder offers: the parameters each sets over the defaults (the
neutral start, C₀ = I, with calibrated sensors). The learning-off control keeps the start and
switches learning off (eps_c = eps_a = 0); the seeded-wave control starts from the hand-made
ring oscillator with the fixed sensor scales."""
RUN_CHOICES: tuple[RunChoice, ...] = tuple(RUNS)

STARTABLE = ALLOWED_FROM[Action.START][0] | ALLOWED_FROM[Action.RESUME][0]
"""States in which the start button starts or resumes the session."""
PAUSABLE = ALLOWED_FROM[Action.PAUSE][0]

SLIDER_QUIET_S = 1.5
"""After a browser moved a slider, the viewer leaves its value alone this long (no flicker)."""
REPLAY_CYCLES = 5
NO_SESSION = "(no session)"


@dataclass(frozen=True)
class SliderSpec:
    """A parameter slider: the `ExplorationParameters` field it sets and its range."""

    field: ParameterName
    label: str
    low: float
    high: float
    step: float
    hint: str


SLIDERS: tuple[SliderSpec, ...] = (
    SliderSpec("noise", "noise", 0.0, 1.0, 0.005, "strength of the sensor noise TiPI explores by"),
    SliderSpec("eps_c", "epsC", 0.0, 20.0, 0.1, "learning rate of the controller matrix C"),
    SliderSpec("actuation_amplitude", "amplitude", 0.0, 0.5, 0.01, "cell size change at |m| = 1"),
)
ADVANCED_SLIDERS: tuple[SliderSpec, ...] = (
    SliderSpec("eps_a", "epsA", 0.0, 1.0, 0.01, "learning rate of the forward model A"),
)


def session_label(record: SessionRecord) -> str:
    """How a session is named in the picker (stable while its state changes)."""
    return f"{record.robot} · {record.controller} · {record.id}"


class Dashboard:
    """The GUI of the viewer. `select` asks the viewer to show a session."""

    def __init__(
        self,
        server: viser.ViserServer,
        manager: SessionManager,
        select: Callable[[str], None],
        access: ViewerAccess,
    ) -> None:
        self._server = server
        self._manager = manager
        self._select = select
        self._access = access
        self._session_id: str | None = None
        self._labels: dict[str, str] = {}
        self._touched_at: dict[str, float] = {}
        self._shown_text: dict[str, str] = {}
        self._patterns_wanted = False
        self._pattern_buttons: list[viser.GuiButtonHandle] = []
        self._pattern_keys: tuple[str, ...] = ()
        self._plots: PlotSet | None = None
        gui = server.gui
        # Above the tabs, so it is there on every tab; shown while a rig is connected.
        self.estop_button = gui.add_button(
            "E-STOP rig",
            color="red",
            icon=viser.Icon.HAND_STOP,
            hint="vent every chamber, fail the rig session, latch until cleared",
            visible=self._rig_in_use(),
        )
        self.estop_button.on_click(self._control(self._estop))
        tabs = gui.add_tab_group()
        with tabs.add_tab("Session"):
            self._build_session_tab(gui)
        self._plots_tab = tabs.add_tab("Plots")
        with self._plots_tab:
            self._plots_note = gui.add_markdown("Plots appear once a session is on view.")
        with tabs.add_tab("Controller"):
            self.controller_panel = ControllerPanel(server, manager)
        with tabs.add_tab("Patterns"):
            self._patterns_text = gui.add_markdown("No patterns yet.")
            find = gui.add_button("find patterns", hint="analyse the recorded motors now")
            find.on_click(lambda _: self._want_patterns())
            self._patterns_folder = gui.add_folder("replay")
        with tabs.add_tab("Sweeps"):
            sweeps = SweepManager(manager.settings)  # reads the sweeps' folders, starts none
            self.sweeps = SweepPanel(gui, sweeps, self._open_cell, self._allowed)

    # --- building ---------------------------------------------------------------------------

    def _build_session_tab(self, gui: viser.GuiApi) -> None:
        self.picker = gui.add_dropdown("session", (NO_SESSION,), initial_value=NO_SESSION)
        self.picker.on_update(self._picked)
        self.status = gui.add_markdown("No session yet: create one below.")
        self.start_button = gui.add_button("start", color="green", icon=viser.Icon.PLAYER_PLAY)
        self.pause_button = gui.add_button("pause", icon=viser.Icon.PLAYER_PAUSE)
        self.stop_button = gui.add_button("stop", color="red", icon=viser.Icon.PLAYER_STOP)
        self.start_button.on_click(self._control(lambda: self._for_session(self._start)))
        self.pause_button.on_click(self._control(lambda: self._for_session(self._manager.pause)))
        self.stop_button.on_click(self._control(lambda: self._for_session(self._manager.stop)))
        self.notice = gui.add_markdown("")
        self.sliders: dict[ParameterName, viser.GuiSliderHandle] = {}
        with gui.add_folder("parameters"):
            for spec in SLIDERS:
                self._add_slider(gui, spec)
            with gui.add_folder("advanced", expand_by_default=False):
                for spec in ADVANCED_SLIDERS:
                    self._add_slider(gui, spec)
        with gui.add_folder("view"):
            self.playback = gui.add_dropdown(
                "live pace",
                PLAYBACK_MODES,
                initial_value="simulator pace",
                hint="how the live frames play: at the simulator's pace, one step behind, or in "
                "the robot's real time",
            )
            self.follow = gui.add_checkbox("follow robot", True)
        with gui.add_folder("timeline"):
            self.timeline = Timeline(gui, self._manager)
        with gui.add_folder("export", expand_by_default=False):
            self.export = ExportPanel(
                gui, self._manager, lambda: self._session_id, self._time_on_view_s
            )
        with gui.add_folder("new session", expand_by_default=False):
            robots = tuple(self._manager.catalog.names())
            self.robot = gui.add_dropdown("robot", robots, initial_value=robots[0])
            self.controller = gui.add_dropdown("controller", CONTROLLERS, initial_value="tipi")
            self.run = gui.add_dropdown(
                "run",
                RUN_CHOICES,
                initial_value=RUN_CHOICES[0],
                hint="TiPI from the neutral start, or one of its controls (learning off; the "
                "hand-made seeded wave)",
            )
            create = gui.add_button("create session", icon=viser.Icon.PLUS)
            create.on_click(self._control(self._create))
            self.upload = RobotUploadPanel(
                self._server,
                self._manager.catalog,
                self._access,
                self._manager.settings.max_upload_bytes,
                self._uploaded,
            )

    def _add_slider(self, gui: viser.GuiApi, spec: SliderSpec) -> None:
        slider = gui.add_slider(
            spec.label, spec.low, spec.high, spec.step, spec.low, hint=spec.hint, disabled=True
        )
        slider.on_update(lambda event: self._slid(event, spec.field))
        self.sliders[spec.field] = slider

    # --- reading the GUI (any thread) -------------------------------------------------------

    @property
    def playback_mode(self) -> PlaybackMode:
        """The playback mode the dropdown asks for."""
        value = self.playback.value
        return value if value in PLAYBACK_MODES else "simulator pace"

    @property
    def following(self) -> bool:
        """Whether the cameras follow the robot."""
        return bool(self.follow.value)

    # --- callbacks (viser's thread pool) ----------------------------------------------------

    def _control(self, action: Callable[[], Any]) -> Callable[[viser.GuiEvent], None]:
        """A button's callback: `action` for a browser allowed to act; a refusal is shown."""

        def callback(event: viser.GuiEvent) -> None:
            if self._allowed(event):
                self._run(action)

        return callback

    def _allowed(self, event: viser.GuiEvent) -> bool:
        """Whether the browser behind `event` may act; tell it why not when it may not."""
        if self._access.may_act(event.client_id):
            return True
        if event.client is not None:
            event.client.add_notification(
                "view-only",
                "This viewer is locked: enter the API token under 'unlock' to control sessions.",
                color="red",
                auto_close_seconds=5.0,
            )
        return False

    def client_connected(self, client: viser.ClientHandle) -> None:
        """A new browser: with a token configured, give it its own unlock field."""
        if not self._access.locked_by_default:
            return
        with client.gui.add_folder("unlock", order=-1.0):
            status = client.gui.add_markdown("🔒 **View-only.** Enter the API token to control.")
            field = client.gui.add_text("API token", "", hint="the service's VOXPLORE_API_TOKEN")
            button = client.gui.add_button("unlock", icon=viser.Icon.LOCK_OPEN)

        def unlock(_: viser.GuiEvent) -> None:
            attempt = field.value
            field.value = ""  # type: ignore[misc]  # viser types it read-only; its setter syncs
            if self._access.unlock(client.client_id, attempt):
                status.content = "🔓 Unlocked for this browser tab."
            else:
                status.content = "🔒 **Wrong token**: still view-only."

        button.on_click(unlock)

    def client_disconnected(self, client: viser.ClientHandle) -> None:
        """A browser left: its unlock ends with it."""
        self._access.forget(client.client_id)

    def _picked(self, event: viser.GuiEvent) -> None:
        if event.client is None or not self._allowed(event):
            return  # the viewer set it, or a locked browser
        session_id = self._labels.get(self.picker.value)
        if session_id is not None:
            self._select(session_id)

    def _slid(self, event: viser.GuiEvent, field: ParameterName) -> None:
        if event.client is None or not self._allowed(event):
            return  # the viewer synced it from the stored parameters, or a locked browser
        session_id = self._session_id
        if session_id is None:
            return
        self._touched_at[field] = time.monotonic()
        value = float(self.sliders[field].value)
        self._run(lambda: self._manager.update_parameters(session_id, {field: value}))

    def _for_session(self, action: Callable[[str], Any]) -> None:
        session_id = self._session_id
        if session_id is not None:
            self._run(lambda: action(session_id))

    def _start(self, session_id: str) -> SessionRecord:
        record = self._manager.get(session_id)
        if record.state == SessionState.CREATED:
            return self._manager.start_session(session_id)
        return self._manager.resume(session_id)

    @property
    def run_choice(self) -> RunChoice:
        """The run the "run" dropdown asks for."""
        value = self.run.value
        return value if value in RUNS else RUN_CHOICES[0]

    def _uploaded(self, stored: StoredUpload) -> None:
        """A robot uploaded in the panel: pick it, and create a session on it."""
        name = stored.robot.name
        self.robot.options = tuple(self._manager.catalog.names())
        self.robot.value = name  # type: ignore[misc]  # viser types it read-only; its setter syncs
        self._run(lambda: self._create(name))

    def _create(self, robot: str | None = None) -> None:
        # The body a POST /sessions would send: the chosen run's parameters over the defaults.
        request = SessionCreate.model_validate(
            {
                "robot": robot or self.robot.value,
                "controller": self.controller.value,
                "parameters": RUNS[self.run_choice],
            }
        )
        record = self._manager.create(request)
        self._select(record.id)

    def _open_cell(self, request: SessionCreate) -> None:
        self._run(lambda: self._select(self._manager.create(request).id))

    def _replay(self, key: str, prototype: list[list[float]]) -> None:
        session_id = self._session_id
        if session_id is None:
            return

        record = self._manager.create_replay(session_id, key, prototype, REPLAY_CYCLES, None)
        self._manager.start_session(record.id)
        self._select(record.id)

    def _replayer(self, pattern: PatternPublic) -> Callable[[viser.GuiEvent], None]:
        return self._control(lambda: self._replay(pattern.key, pattern.motor_prototype))

    def _estop(self) -> str:
        """The viewer's e-stop: the same call as `POST /rig/estop` (vent all, latch)."""
        self._manager.rig.estop()
        return (
            "🛑 Rig e-stopped: vented and latched; clear it with POST /rig/estop/clear once "
            "the rig is checked."
        )

    def _time_on_view_s(self) -> float | None:
        """The recorded time the time slider shows, None while it follows the live step."""
        return None if self.timeline.live else self.timeline.time_s

    def _rig_in_use(self) -> bool:
        snapshot = self._manager.rig.snapshot()
        return snapshot.status is not None and (
            snapshot.connected or snapshot.session_id is not None
        )

    def _want_patterns(self) -> None:
        self._patterns_wanted = True

    def _run(self, action: Callable[[], Any]) -> None:
        """Do what a control asked; a refusal is shown, not raised into viser's pool."""
        try:
            result = action()
        except ServiceError as error:
            self.notice.content = f"⚠ {error.message}"
        except ValidationError as error:  # e.g. a slider value outside a parameter's range
            self.notice.content = f"⚠ {validation_message(error)}"
        else:
            self.notice.content = result if isinstance(result, str) else ""

    # --- the viewer's thread ----------------------------------------------------------------

    def show_session(self, record: SessionRecord | None, recent: list[StoredStep]) -> None:
        """Put a session on view: controls, sliders and plots follow it from now on."""
        self._session_id = record.id if record else None
        self._patterns_wanted = True
        self.controller_panel.show_session(record)
        if self._plots is not None:
            self._plots.remove()
            self._plots = None
        if record is None:
            return
        with self._plots_tab:
            self._plots = PlotSet(self._server.gui, record)
        self._plots_note.visible = False
        for step in recent:
            self._plots.add(step.step, step.stats, step.sensors, step.motors)
        self._plots.draw()

    def add_frame(self, frame: Frame) -> None:
        """A new frame of the session on view: extend the plots."""
        self.controller_panel.add_frame(frame)
        if self._plots is not None and frame.session_id == self._session_id:
            self._plots.add(frame.step, frame.stats, frame.sensors, frame.motors)
            self._plots.draw()

    def sync(self, sessions: list[SessionRecord], current: SessionRecord | None) -> None:
        """Show the sessions and the state and parameters of the one on view."""
        self._labels = {session_label(r): r.id for r in sessions}
        if current is not None and session_label(current) not in self._labels:
            self._labels[session_label(current)] = current.id
        options = tuple(self._labels) or (NO_SESSION,)
        if tuple(self.picker.options) != options:
            self.picker.options = options
        wanted = session_label(current) if current is not None else NO_SESSION
        if self.picker.value != wanted and wanted in options:
            self.picker.value = wanted  # type: ignore[misc]  # viser types it read-only; its setter syncs
        rig_in_use = self._rig_in_use()
        if self.estop_button.visible != rig_in_use:
            self.estop_button.visible = rig_in_use
        self._show_state(current)
        self._sync_sliders(current)
        self.controller_panel.tick()
        robots = tuple(self._manager.catalog.names())
        if tuple(self.robot.options) != robots:
            self.robot.options = robots

    def _show_state(self, record: SessionRecord | None) -> None:
        buttons = (self.start_button, self.pause_button, self.stop_button)
        if record is None:
            self._set_text("status", self.status, "No session yet: create one below.")
            enabled = (False, False, False)
        else:
            steps = record.parameters.get("steps", "?")
            lines = [
                f"**{record.state}** · step {record.steps_done} of {steps} · `{record.id}`",
                record.start_text,
                record.status_message,
            ]
            text = "  \n".join(line for line in lines if line)
            self._set_text("status", self.status, text)
            enabled = (
                record.state in STARTABLE,
                record.state in PAUSABLE,
                record.state not in TERMINAL,
            )
        for button, on in zip(buttons, enabled, strict=True):
            if button.disabled == on:
                button.disabled = not on

    def _sync_sliders(self, record: SessionRecord | None) -> None:
        editable = record is not None and record.state not in TERMINAL
        now = time.monotonic()
        for field, slider in self.sliders.items():
            if slider.disabled == editable:
                slider.disabled = not editable
            if record is None or now - self._touched_at.get(field, -math.inf) < SLIDER_QUIET_S:
                continue
            value = float(record.parameters.get(field, slider.value))
            if not math.isclose(float(slider.value), value, rel_tol=1e-9, abs_tol=1e-12):
                slider.value = value  # type: ignore[misc]  # as above

    def _set_text(self, key: str, handle: viser.GuiMarkdownHandle, text: str) -> None:
        if self._shown_text.get(key) != text:
            self._shown_text[key] = text
            handle.content = text

    @property
    def patterns_wanted(self) -> bool:
        """Whether someone asked for the patterns (or the session on view changed)."""
        return self._patterns_wanted

    def patterns_requested(self) -> None:
        """A search for the patterns has begun (a new request waits for the next one)."""
        self._patterns_wanted = False

    def show_patterns(self, patterns: list[PatternPublic]) -> None:
        """Fill the patterns table, with one replay button per pattern."""
        self._set_text("patterns", self._patterns_text, patterns_markdown(patterns))
        shown = patterns[:MAX_PATTERN_ROWS]
        keys = tuple(p.key for p in shown)
        if keys == self._pattern_keys:
            return
        for button in self._pattern_buttons:
            button.remove()
        self._pattern_keys = keys
        self._pattern_buttons = []
        with self._patterns_folder:
            for pattern in shown:
                button = self._server.gui.add_button(
                    f"replay {pattern.key}", hint=f"play it {REPLAY_CYCLES} cycles open-loop"
                )
                button.on_click(self._replayer(pattern))
                self._pattern_buttons.append(button)
