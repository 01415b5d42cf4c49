"""The session manager: the state machine of every session and the commands to its worker.

The states and the transitions a caller may ask for are `server.states`. All transitions
happen here, under one lock, and are stored before the call returns; workers only receive queued
commands and report how they ended. At most `max_running_sessions` workers take steps at once;
the others wait in `queued`, first come first served, in the manager's queue, without a thread: a
worker starts when its session first gets a running slot (and stays while it is paused). What a
session may ask for (robot, steps, the work of a step) is `server.admission`.

A `backend: rig` session leases the server's one rig (`RigManager`) when it starts and gives it
back when its worker ends: starting a second one, or one while the rig is not connected, is a
409. It cannot resume after a restart (the rig's state is gone with the server).
"""

from __future__ import annotations

import logging
import secrets
import threading
import time
from collections import deque
from typing import Any

from pydantic import ValidationError

from exploration.builder import check_parameters, rig_channel_tables
from exploration.parameters import ExplorationParameters
from exploration.recording import PoseFrames
from server import recording, session_analysis, states
from server.admission import check_session_work, check_steps, known_robot
from server.catalog import RobotCatalog
from server.controller_matrices import ControllerMatrices
from server.errors import InvalidInput, NotFound, WrongState
from server.frames import FrameBus
from server.records import SessionRecord, StoredStep
from server.rig import RigLease, RigManager
from server.schemas import Backend, ParametersUpdate, PatternPublic, SessionCreate
from server.settings import Settings
from server.states import ALLOWED_FROM, LIVE, TERMINAL, Action, SessionState, hint
from server.storage import Storage, now_utc
from server.worker import Hold, Run, SessionWorker, SetParameters, Shutdown, Stop

logger = logging.getLogger(__name__)


class SessionManager:
    """Creates sessions, moves them through their states and talks to their workers."""

    def __init__(
        self,
        storage: Storage,
        bus: FrameBus,
        settings: Settings,
        rig: RigManager | None = None,
        catalog: RobotCatalog | None = None,
    ) -> None:
        self.storage = storage
        self.bus = bus
        self.settings = settings
        self.rig = rig or RigManager(settings)
        self.catalog = catalog or RobotCatalog(storage)
        self._lock = threading.RLock()
        self._workers: dict[str, SessionWorker] = {}  # sessions whose thread has started
        self._running: set[str] = set()
        self._waiting: deque[str] = deque()
        self._leases: dict[str, RigLease] = {}  # rig sessions' leases until their worker starts
        self._ending: set[threading.Thread] = set()  # stopped workers dropping a step in flight
        self._closed = False

    # --- lifecycle of the manager -----------------------------------------------------------

    def start(self) -> None:
        """Mark the sessions a previous server left live as `interrupted`."""
        self._interrupt_live()

    def close(self) -> None:
        """Tell every worker to end, wait for the steps in flight, mark them interrupted."""
        with self._lock:
            for worker in self._workers.values():
                worker.send(Shutdown())
            threads = [*self._workers.values(), *self._ending]
        deadline = time.monotonic() + self.settings.shutdown_timeout_s
        for thread in threads:
            thread.join(max(0.0, deadline - time.monotonic()))
        with self._lock:
            self._closed = True
            self._interrupt_live()
            for lease in self._leases.values():
                lease.release()
            self._workers.clear()
            self._running.clear()
            self._waiting.clear()
            self._leases.clear()

    # --- sessions ---------------------------------------------------------------------------

    def create(self, request: SessionCreate) -> SessionRecord:
        """Store a new session in state `created`."""
        check_parameters(request.parameters, on_rig=request.backend == "rig")
        check_steps(self.settings, request.parameters.steps)
        robot = known_robot(self.catalog, request.robot, request.backend)
        check_session_work(self.catalog, self.settings, robot, request.backend, request.parameters)
        return self._add(
            robot,
            request.controller,
            request.parameters,
            request.seed,
            message="created; POST /sessions/{id}/start runs it",
            backend=request.backend,
        )

    def create_replay(
        self, source_id: str, key: str, pattern: list[list[float]], cycles: int, seed: int | None
    ) -> SessionRecord:
        """A new session that plays `pattern` open-loop `cycles` times on the source's robot."""
        source = self.get(source_id)
        parameters = ExplorationParameters.model_validate(source.parameters).model_copy(
            update={"steps": min(len(pattern) * cycles, self.settings.max_steps)}
        )
        check_session_work(self.catalog, self.settings, source.robot, source.backend, parameters)
        return self._add(
            source.robot,
            "pattern",
            parameters,
            source.seed if seed is None else seed,
            message=f"replay of pattern {key} of session {source_id}; start it to play it",
            replay_of={"session_id": source_id, "pattern_key": key},
            pattern=pattern,
            backend=source.backend,  # type: ignore[arg-type]
        )

    def _add(
        self,
        robot: str,
        controller: str,
        parameters: ExplorationParameters,
        seed: int | None,
        message: str,
        replay_of: dict[str, str] | None = None,
        pattern: list[list[float]] | None = None,
        backend: Backend = "sim",
    ) -> SessionRecord:
        if backend == "rig":
            sensors, motors = _rows(*rig_channel_tables(self.rig.config))
        else:
            entry = self.catalog.get(robot)
            sensors, motors = _rows(entry.sensor_channels, entry.motor_channels)
        created = now_utc()
        session_id = secrets.token_hex(6)
        record = SessionRecord(
            id=session_id,
            robot=robot,
            backend=backend,
            controller=controller,
            state=SessionState.CREATED,
            message=message.replace("{id}", session_id),
            parameters=parameters.model_dump(),
            seed=secrets.randbelow(2**32) if seed is None else seed,
            steps_done=0,
            created_at=created,
            updated_at=created,
            replay_of=replay_of,
            pattern=pattern,
            sensor_channels=sensors,
            motor_channels=motors,
        )
        self.storage.add_session(record)
        return record

    def get(self, session_id: str) -> SessionRecord:
        """A session, or `NotFound`."""
        record = self.storage.session(session_id)
        if record is None:
            raise NotFound(f"no session {session_id!r}; GET /sessions lists the sessions")
        return record

    def list_sessions(self, offset: int, limit: int) -> tuple[list[SessionRecord], int]:
        """A page of sessions, newest first, and the total count."""
        return self.storage.sessions(offset, limit)

    def patterns(self, session_id: str) -> list[PatternPublic]:
        """The periodic motor patterns of a session's recorded steps (the one row builder)."""
        record = self.get(session_id)
        steps = self.storage.step_arrays(session_id)
        return session_analysis.pattern_rows(steps, record.start_com_m)

    def recent_steps(self, session_id: str, count: int) -> list[StoredStep]:
        """The last `count` recorded steps of a session, in order."""
        total = self.storage.step_count(session_id)
        return self.storage.steps(session_id, offset=max(0, total - count))

    def recording(
        self, session_id: str, from_step: int = 0, to_step: int | None = None
    ) -> PoseFrames | None:
        """The recorded voxel poses of steps `from_step`..`to_step` of a simulated session
        (`server.recording`; None while none are recorded in the range); `NotFound` for an
        unknown or a rig session, `InvalidInput` for a bad range."""
        record = self.get(session_id)
        return recording.session_pose_frames(self.storage, record, from_step, to_step)

    def recording_blob(
        self, session_id: str, from_step: int = 0, to_step: int | None = None
    ) -> bytes | None:
        """`recording` as the stored `exploration.recording` blob (an npz)."""
        record = self.get(session_id)
        return recording.session_pose_blob(self.storage, record, from_step, to_step)

    def steps(self, session_id: str, offset: int, limit: int) -> list[StoredStep]:
        """Recorded steps of a session in order, `limit` of them from the `offset`-th."""
        return self.storage.steps(session_id, offset, limit)

    def controller_step_range(self, session_id: str) -> tuple[int, int] | None:
        """The first and last step with TiPI's matrices stored, or None if there are none."""
        return self.storage.controller_step_range(session_id)

    def controller_steps(
        self, session_id: str, first: int | None = None, last: int | None = None
    ) -> list[tuple[int, ControllerMatrices]]:
        """TiPI's matrices after the steps `first` to `last` (inclusive; both None: the last
        recorded step), or `NotFound` for a session without them or a range outside them."""
        record = self.get(session_id)
        stored = self.controller_step_range(session_id)
        if stored is None:
            raise NotFound(
                f"session {session_id} has no controller matrices: only TiPI sessions store C "
                f"and A per step (this one runs {record.controller!r}, or has no step yet)"
            )
        low, high = stored
        first = high if first is None and last is None else (low if first is None else first)
        last = high if last is None else last
        found = self.storage.controller_steps(session_id, first, last)
        if not found:
            raise NotFound(
                f"no controller matrices for steps {first}–{last} of session {session_id}; "
                f"it has them for steps {low}–{high}"
            )
        return found

    def delete(self, session_id: str) -> None:
        """Remove a session that has no live worker, with its steps."""
        with self._lock:
            record = self.get(session_id)
            if record.state in LIVE:
                raise WrongState(
                    f"session {session_id} is {record.state}; stop it first "
                    f"(POST /sessions/{session_id}/stop), then delete it"
                )
            self.storage.delete_session(session_id)
            self.bus.forget(session_id)

    # --- transitions ------------------------------------------------------------------------

    def start_session(self, session_id: str) -> SessionRecord:
        """created → running (or queued while all running slots are taken)."""
        with self._lock:
            record = self._expect(session_id, Action.START)
            self._check_record_work(record)
            if (lease := self._lease(record)) is not None:
                self._leases[session_id] = lease  # handed to its worker when that starts
            try:
                return self._schedule(session_id)
            except BaseException:
                self._give_back(session_id)
                raise

    def pause(self, session_id: str) -> SessionRecord:
        """running / queued → paused, after the step in flight."""
        with self._lock:
            self._expect(session_id, Action.PAUSE)
            worker = self._workers.get(session_id)
            if worker is not None:  # a queued session that never ran has none
                worker.send(Hold())
            self._release(session_id)
            self._set_state(
                session_id, SessionState.PAUSED, "paused; POST /sessions/{id}/resume continues"
            )
            self._promote()
            return self.get(session_id)

    def resume(self, session_id: str) -> SessionRecord:
        """paused / interrupted → running (or queued)."""
        with self._lock:
            record = self._expect(session_id, Action.RESUME)
            if record.state == SessionState.INTERRUPTED and record.backend == "rig":
                raise WrongState(
                    f"session {session_id} ran on the rig and cannot continue after a "
                    "restart (the rig is not reproducible); its steps are kept. Create a "
                    f"new rig session, or stop this one (POST /sessions/{session_id}/stop)"
                )
            self._check_record_work(record)
            return self._schedule(session_id)

    def stop(self, session_id: str) -> SessionRecord:
        """Any non-final state → stopped, after the step in flight; the steps are kept."""
        with self._lock:
            self._expect(session_id, Action.STOP)
            worker = self._workers.pop(session_id, None)
            if worker is not None:
                worker.send(Stop())
                self._ending.add(worker)
            self._give_back(session_id)
            self._release(session_id)
            self._set_state(
                session_id, SessionState.STOPPED, "stopped on request; the steps are kept"
            )
            self._promote()
            return self.get(session_id)

    def update_parameters(self, session_id: str, changes: dict[str, Any]) -> SessionRecord:
        """Change parameters of a session; a running one uses them from its next step.

        The one path for every live change (REST `PATCH`, the viewer's sliders).
        """
        with self._lock:
            record = self.get(session_id)
            if record.state in TERMINAL:
                raise WrongState(
                    f"session {session_id} is {record.state}; parameters of an ended session "
                    "cannot change. Replay a pattern or create a new session instead"
                )
            current = ParametersUpdate.model_validate(changes).changes()
            try:
                parameters = ExplorationParameters.model_validate({**record.parameters, **current})
            except ValidationError as error:
                raise InvalidInput(str(error), ("body",)) from None
            check_parameters(parameters, on_rig=record.backend == "rig")
            check_steps(self.settings, parameters.steps)
            location = ("body", "control_interval_s")
            check_session_work(
                self.catalog, self.settings, record.robot, record.backend, parameters, location
            )
            self.storage.update_session(session_id, parameters=parameters.model_dump())
            worker = self._workers.get(session_id)
            if worker is not None:
                worker.send(SetParameters(parameters))
            return self.get(session_id)

    # --- worker bookkeeping -----------------------------------------------------------------

    def _lease(self, record: SessionRecord) -> RigLease | None:
        """The rig for a rig session (or `WrongState` saying what to do); None for the sim."""
        return self.rig.acquire(record.id) if record.backend == "rig" else None

    def _spawn(self, session_id: str) -> SessionWorker:
        """Start the worker of a session that has none (with its current record and lease)."""
        record = self.get(session_id)
        rig = self._leases.get(session_id)
        worker = SessionWorker(
            record,
            self.storage,
            self.bus,
            self._worker_ended,
            None if rig else self.catalog.get(record.robot).description,
            # the rig paces itself in real time: simulations must not delay its steps
            nice=0 if rig else self.settings.worker_nice,
            rig=rig,
        )
        worker.start()
        self._leases.pop(session_id, None)  # the worker gives it back as it ends
        self._workers[session_id] = worker
        return worker

    def _run(self, session_id: str) -> None:
        """Give a session a running slot: start its worker if it has none, and let it run."""
        worker = self._workers.get(session_id) or self._spawn(session_id)
        self._running.add(session_id)
        self._set_state(session_id, SessionState.RUNNING, "running")
        worker.send(Run())

    def _schedule(self, session_id: str) -> SessionRecord:
        if len(self._running) < self.settings.max_running_sessions:
            self._run(session_id)
        else:
            self._waiting.append(session_id)
            self._set_state(
                session_id,
                SessionState.QUEUED,
                f"waiting for a free slot ({self.settings.max_running_sessions} sessions run at "
                "once; VOXPLORE_MAX_RUNNING_SESSIONS sets it)",
            )
        return self.get(session_id)

    def _release(self, session_id: str) -> None:
        self._running.discard(session_id)
        if session_id in self._waiting:
            self._waiting.remove(session_id)

    def _promote(self) -> None:
        while self._waiting and len(self._running) < self.settings.max_running_sessions:
            session_id = self._waiting.popleft()
            try:
                self._run(session_id)
            except Exception as error:  # e.g. no thread to be had: that session fails alone
                logger.exception("session %s could not start", session_id)
                self._give_back(session_id)
                message = f"its worker could not start ({type(error).__name__}: {error})"
                self._set_state(session_id, SessionState.FAILED, message)

    def _worker_ended(self, session_id: str, state: SessionState, message: str) -> None:
        """Called by a worker thread, once, when its loop is over."""
        with self._lock:
            self._ending.discard(threading.current_thread())
            if self._closed or self._workers.get(session_id) is None:
                return  # stopped (already recorded) or the server is closing
            if self._workers[session_id] is not threading.current_thread():
                return  # a worker of an earlier run of this session
            del self._workers[session_id]
            self._release(session_id)
            self._set_state(session_id, state, message)
            self._promote()

    # --- helpers ----------------------------------------------------------------------------

    def _expect(self, session_id: str, action: Action) -> SessionRecord:
        record = self.get(session_id)
        allowed, rule = ALLOWED_FROM[action]
        if record.state not in allowed:
            raise WrongState(
                f"cannot {action} session {session_id}: it is {record.state}, and {rule}; "
                f"{hint(record.state, session_id)}"
            )
        return record

    def _set_state(self, session_id: str, state: SessionState, message: str) -> None:
        self.storage.update_session(
            session_id, state=state, message=message.replace("{id}", session_id)
        )

    def _check_record_work(self, record: SessionRecord) -> None:
        """The step-work check again as a session starts (the settings may have changed)."""
        parameters = ExplorationParameters.model_validate(record.parameters)
        check_session_work(self.catalog, self.settings, record.robot, record.backend, parameters)

    def _interrupt_live(self) -> None:
        for session_id in self.storage.session_ids_in(LIVE):
            message = states.interrupted_message(self.get(session_id).backend)
            self._set_state(session_id, SessionState.INTERRUPTED, message)

    def _give_back(self, session_id: str) -> None:
        """Release the rig lease a session holds while it has no worker (if any)."""
        lease = self._leases.pop(session_id, None)
        if lease is not None:
            lease.release()


def _rows(
    sensors: tuple[tuple[Any, ...], ...], motors: tuple[tuple[Any, ...], ...]
) -> tuple[list[list[Any]], list[list[Any]]]:
    """Channel tables as stored (lists of rows)."""
    return [list(row) for row in sensors], [list(row) for row in motors]
