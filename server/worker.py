"""The session worker: one thread per running session, owning its body and controller.

Only queued commands come in (`Run`, `Hold`, `Stop`, `Shutdown`, `SetParameters`) and only
immutable frames and committed rows go out. Before each step the worker applies every queued
command; after it, the step and the controller state are committed to storage (before the next
step starts), then a `Frame` is published. The numba kernels release the GIL, so the API's
threads stay responsive while a step runs.

`Stop` and `Shutdown` also raise the worker's abandon flag, which a simulated body asks between
its chunks of substeps: the step in flight is dropped within one chunk (it is not recorded; the
recorded steps stay). The thread is started only when its session gets a running slot, and it
closes its storage connection as it ends.

A rig session's worker holds the rig's lease: its body is a `RigBody` on the shared driver. A rig
fault (unplugged cable, garbled link, device reset, e-stop) ends it as `failed` with the fault in
the message; every step committed before stays, and the body is closed (vented) before the lease
is given back.
"""

from __future__ import annotations

import logging
import os
import queue
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from analysis.posture import FallWatch
from exploration.builder import build_exploration, rig_body, simulated_exploration
from exploration.loop import Exploration, StepRecord
from exploration.parameters import BODY_FIELDS, ExplorationParameters
from hardware.errors import RigError
from server.controller_matrices import matrices_of
from server.frames import Frame, FrameBus
from server.records import SessionRecord, StoredStep
from server.rig import RigLease
from server.session_analysis import accelerometer_columns
from server.states import SessionState
from server.storage import Storage
from sim.description import RobotDescription
from sim.errors import SimulationDiverged, SimulationStopped

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Run:
    """Take steps (the session holds a running slot)."""


@dataclass(frozen=True)
class Hold:
    """Stop taking steps until the next `Run` (paused, or queued for a slot)."""


@dataclass(frozen=True)
class Stop:
    """End the session for good."""


@dataclass(frozen=True)
class Shutdown:
    """The server is going down: end so the session can be resumed later."""


@dataclass(frozen=True)
class SetParameters:
    """Use these parameters from the next step on."""

    parameters: ExplorationParameters


Command = Run | Hold | Stop | Shutdown | SetParameters
Outcome = tuple[SessionState, str]
"""(final state, message) a worker ends with."""

ENDINGS: dict[type[Command], Outcome] = {
    Stop: (SessionState.STOPPED, "stopped on request; the recorded steps are kept"),
    Shutdown: (SessionState.INTERRUPTED, "the server shut down; resume to continue"),
}
"""The commands that end a worker, and how."""


def plain(value: Any) -> Any:
    """A controller state with numpy values turned into JSON values (exact for float64)."""
    if isinstance(value, dict):
        return {key: plain(item) for key, item in value.items()}
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    return value


def _lower_priority(nice: int) -> None:
    """Make the calling thread nicer (Linux applies the niceness of a thread id to that thread
    alone); elsewhere, or if refused, leave it as it is."""
    if nice <= 0 or not sys.platform.startswith("linux"):
        return
    thread = threading.get_native_id()
    try:
        os.setpriority(os.PRIO_PROCESS, thread, os.getpriority(os.PRIO_PROCESS, thread) + nice)
    except OSError:
        logger.info("could not lower the priority of worker thread %s", thread)


class SessionWorker(threading.Thread):
    """Runs one session's loop on its own thread until it finishes, stops or fails."""

    def __init__(
        self,
        session: SessionRecord,
        storage: Storage,
        bus: FrameBus,
        on_end: Callable[[str, SessionState, str], None],
        robot: RobotDescription | None = None,
        nice: int = 0,
        rig: RigLease | None = None,
    ) -> None:
        super().__init__(name=f"session-{session.id}", daemon=True)
        self.session = session
        self._storage = storage
        self._bus = bus
        self._on_end = on_end
        self._robot = robot
        self._nice = nice
        self._rig = rig
        self._commands: queue.SimpleQueue[Command] = queue.SimpleQueue()
        self._abandon = threading.Event()  # set once a Stop or Shutdown is queued
        self._parameters = ExplorationParameters.model_validate(session.parameters)
        self._exploration: Exploration | None = None
        self._accelerometer = accelerometer_columns([row[1] for row in session.sensor_channels])
        self._fall = FallWatch()
        self._fall.fell_over_step = session.fell_over_step

    def send(self, command: Command) -> None:
        """Queue a command; it is applied before the worker's next step. `Stop` and `Shutdown`
        also abandon the step in flight (queued first, so the worker finds them when it does)."""
        self._commands.put(command)
        if type(command) in ENDINGS:
            self._abandon.set()

    def run(self) -> None:
        """The thread's body: loop, then report the outcome once."""
        outcome: Outcome = (SessionState.FAILED, "the worker ended unexpectedly")
        _lower_priority(self._nice)
        try:
            outcome = self._loop()
        except SimulationDiverged as error:
            outcome = (
                SessionState.DIVERGED,
                f"{error} The recorded steps are kept; try a smaller actuation_amplitude or a "
                "new session with another seed",
            )
        except RigError as error:
            logger.warning("rig session %s failed: %s", self.session.id, error)
            outcome = (SessionState.FAILED, self._rig_fault(error))
        except Exception as error:
            logger.exception("session %s failed", self.session.id)
            outcome = (
                SessionState.FAILED,
                f"{type(error).__name__}: {error}; the recorded steps are kept",
            )
        finally:
            try:
                if self._exploration is not None:
                    self._exploration.body.close()
            finally:
                if self._rig is not None:  # vented above: only now may another session drive it
                    self._rig.release(outcome[1] if outcome[0] == SessionState.FAILED else None)
            try:
                self._on_end(self.session.id, *outcome)
            finally:
                self._storage.close_thread_connection()

    def _rig_fault(self, error: RigError) -> str:
        done = self._exploration.steps_done if self._exploration is not None else 0
        return (
            f"rig fault ({type(error).__name__}) at step {done + 1}: {error}. The rig is vented "
            f"and the {done} steps recorded before are kept; create a new rig session once "
            "GET /rig shows it connected"
        )

    def _loop(self) -> Outcome:
        running = False
        while True:
            for command in self._pending(block=not running):
                match command:
                    case Run():
                        running = True
                    case Hold():
                        running = False
                    case Stop() | Shutdown():
                        return ENDINGS[type(command)]
                    case SetParameters(parameters):
                        self._parameters = parameters
                        if self._exploration is not None:
                            self._exploration.apply(parameters)
            if not running:
                continue
            try:
                if self._exploration is None:
                    self._exploration = self._prepare()
                if self._exploration.steps_done >= self._parameters.steps:
                    return SessionState.FINISHED, f"all {self._exploration.steps_done} steps done"
                record = self._exploration.step()
            except SimulationStopped:
                return self._abandoned()
            self._record(self._exploration, record)

    def _abandoned(self) -> Outcome:
        """The step in flight was dropped for a `Stop` or `Shutdown` (queued before the flag)."""
        while True:
            ending = ENDINGS.get(type(self._commands.get()))
            if ending is not None:
                return ending

    def _pending(self, block: bool) -> list[Command]:
        commands = [self._commands.get()] if block else []
        while True:
            try:
                commands.append(self._commands.get_nowait())
            except queue.Empty:
                return commands

    def _prepare(self) -> Exploration:
        """Build and reset the exploration; after a restart, bring it back to the last step."""
        session = self.session
        exploration = self._build()
        self._exploration = exploration  # closed (the rig vented) even if the reset fails
        exploration.reset(session.seed)
        if session.start_com_m is None:
            com = exploration.start_info.get("com_position_m", np.full(3, np.nan))
            self._storage.update_session(session.id, start_com_m=np.asarray(com).tolist())
        if exploration.rest_poses is not None:
            self._storage.put_pose_frames(session.id, 0, exploration.rest_poses)
        if session.sensor_scale is None:
            scale = exploration.sensor_scale.tolist()
            self._storage.update_session(session.id, sensor_scale=scale)
        saved = self._storage.controller_state(session.id)
        if saved is not None:
            self._fast_forward(exploration, saved)
        return exploration

    def _build(self) -> Exploration:
        session, parameters = self.session, self._parameters
        kind: Any = session.controller
        if self._rig is not None:
            settings = self._rig.settings
            body = rig_body(
                self._rig.driver, parameters, settings.rig_command_margin_s, settings.rig_settle_s
            )
            return build_exploration(body, kind, parameters, session.seed, session.pattern)
        if self._robot is None:
            raise RuntimeError(f"session {session.id} has no robot to simulate")
        return simulated_exploration(
            self._robot, kind, parameters, session.seed, session.pattern, self._abandon.is_set
        )

    def _fast_forward(self, exploration: Exploration, controller_state: dict[str, Any]) -> None:
        for stored in self._storage.steps(self.session.id):
            exploration.apply(self._parameters.model_copy(update=stored.body_params))
            exploration.replay_step(stored.motors)
            self._watch_fall(stored.step, stored.sensors)
        exploration.controller.load_state_dict(controller_state)
        exploration.apply(self._parameters)

    def _record(self, exploration: Exploration, record: StepRecord) -> None:
        stored = StoredStep(
            step=record.step,
            time_s=record.time_s,
            motors=record.motors,
            sensors=record.sensors,
            controller_input=record.controller_input,
            stats=record.stats,
            com_position_m=record.com_position_m,
            body_params={name: getattr(exploration.parameters, name) for name in BODY_FIELDS},
        )
        state = plain(exploration.controller.state_dict())
        matrices = matrices_of(exploration.controller)
        self._storage.append_step(self.session.id, stored, state, record.poses, matrices=matrices)
        fell_before = self._fall.fell_over_step
        fell_over_step = self._watch_fall(record.step, record.sensors)
        if fell_over_step != fell_before:
            self._storage.update_session(self.session.id, fell_over_step=fell_over_step)
        self._bus.publish(
            Frame.of(
                self.session.id,
                record.step,
                record.time_s,
                sensors=record.sensors,
                motors=record.motors,
                stats=record.stats,
                com_position_m=record.com_position_m,
                voxel_position_m=record.info.get("voxel_position_m", np.zeros((0, 3))),
                voxel_orientation=record.info.get("voxel_orientation", np.zeros((0, 4))),
                fell_over_step=fell_over_step,
            )
        )

    def _watch_fall(self, step: int, sensors: np.ndarray) -> int | None:
        """Feed a step's accelerometer reading to the fall watch; the fall's step, or None."""
        if self._accelerometer is None:
            return None
        return self._fall.add(step, np.asarray(sensors)[self._accelerometer])
