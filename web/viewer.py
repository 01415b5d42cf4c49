"""The browser viewer: a Viser server in the service's process, fed from the frame bus.

    viewer = Viewer(manager, manager.bus, host="127.0.0.1", port=8080).start()
    print(viewer.url)          # viser's own port: it moves up silently when 8080 is taken
    ...
    viewer.stop()

One thread of its own reads the bus (latest frame wins) and renders at `fps`; workers only
publish to the bus, so a slow browser, or none, never makes a simulation wait. The scene shows
one session at a time (picked in the GUI, or the newest live one): its voxels as one batched
box mesh, interpolated between frames, the floor, a centre-of-mass trail, and the cameras of
every browser follow the robot. With no browser connected the viewer still takes frames (into
bounded buffers) but sends no scene updates.
"""

from __future__ import annotations

import contextlib
import io
import logging
import socket
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
import viser

from server.errors import InvalidInput, NotFound
from server.frames import Frame, FrameBus
from server.records import SessionRecord
from server.schemas import PatternPublic
from server.sessions import SessionManager
from server.states import LIVE
from web.access import ViewerAccess, guard_handshakes
from web.dashboard import Dashboard
from web.playback import Playback, Pose
from web.plots import PLOT_STEPS
from web.scene import RobotLook, SessionScene, add_floor, robot_look

logger = logging.getLogger(__name__)

START_TIMEOUT_S = 30.0
"""The longest viser may take to start listening."""
SYNC_PERIOD_S = 0.5
"""How often the GUI re-reads the sessions (states, parameters changed over REST)."""
PATTERN_PERIOD_S = 5.0
"""How often the patterns of a running session are found again."""
LISTED_SESSIONS = 50
CAMERA_OFFSET_M = np.array([0.05, -0.13, 0.08])
"""Where a new camera sits relative to the robot's centre of mass."""
FOLLOW_THRESHOLD_M = 0.0005
"""The cameras move with the robot once it has moved this far (fewer camera messages)."""


class ViewerError(RuntimeError):
    """The viewer was used out of order (e.g. `port` before `start`)."""


class SessionView:
    """What the viewer holds for the session on view: its scene and its playback."""

    def __init__(self, server: viser.ViserServer, record: SessionRecord, look: RobotLook) -> None:
        self.session_id = record.id
        self.look = look
        self.scene = SessionScene(server, look)
        self.playback = Playback()
        self.shown_time_s: float | None = None
        self.patterns_at_step = -1
        self.patterns_at = -np.inf
        self.pattern_search: Future[list[PatternPublic]] | None = None


class Viewer:
    """The Viser viewer and dashboard of a service's sessions.

    Args:
        manager: the service's session manager (every control goes through it).
        bus: the frame bus the workers publish to.
        host: interface to bind (loopback unless you mean to expose it).
        port: port to ask for; 0 picks a free one. Read `port` after `start`.
        fps: render rate of the scene (frames/s).
        render_without_browser: send scene updates even with no browser connected (benchmarks).
    """

    def __init__(
        self,
        manager: SessionManager,
        bus: FrameBus,
        host: str = "127.0.0.1",
        port: int = 8080,
        *,
        fps: float = 30.0,
        render_without_browser: bool = False,
    ) -> None:
        if fps <= 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self._manager = manager
        self._bus = bus
        self._host = host
        self._asked_port = port
        self._period_s = 1.0 / fps
        self._render_without_browser = render_without_browser
        self._server: viser.ViserServer | None = None
        self._dashboard: Dashboard | None = None
        self._thread: threading.Thread | None = None
        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self._requested: str | None = None
        self._view: SessionView | None = None
        self._without_scene: str | None = None  # a session on view whose robot is gone
        self._follow_targets: dict[int, np.ndarray] = {}
        self._analysis: ThreadPoolExecutor | None = None
        self.frames_rendered = 0
        """Scene updates sent so far (for benchmarks and tests)."""

    # --- public surface ---------------------------------------------------------------------

    def start(self) -> Viewer:
        """Start viser and the viewer's thread; returns self."""
        if self._server is not None:
            raise ViewerError("the viewer is already started")
        server = self._start_viser()
        settings = self._manager.settings
        token = settings.api_token.get_secret_value() if settings.api_token else None
        access = ViewerAccess(settings.origin_policy(server.get_port()), token)
        guard_handshakes(server, access.admits)
        server.gui.configure_theme(control_width="large", show_share_button=False)
        server.scene.set_up_direction("+z")
        self._server = server
        self._dashboard = Dashboard(server, self._manager, self.select, access)
        server.on_client_connect(self._dashboard.client_connected)
        server.on_client_disconnect(self._dashboard.client_disconnected)
        self._floor = add_floor(server, height_m=-0.005)
        self._stopping.clear()
        self._analysis = ThreadPoolExecutor(max_workers=1, thread_name_prefix="viewer-patterns")
        self._thread = threading.Thread(target=self._run, name="viewer", daemon=True)
        self._thread.start()
        return self

    def _start_viser(self) -> viser.ViserServer:
        """viser's server, or `ViewerError` at once: viser 1.1.1 waits for good when it cannot
        bind (a foreign address, or every port it tries busy), so the address is tried first
        and the start is given `START_TIMEOUT_S`."""
        try:
            family, kind, proto, _, address = socket.getaddrinfo(
                self._host or None, 0, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
            )[0]
            with socket.socket(family, kind, proto) as probe:
                probe.bind(address)
        except OSError as error:  # socket.gaierror included
            raise ViewerError(
                f"the viewer cannot listen on {self._host}: {error.strerror or error}"
            ) from None
        started: Future[viser.ViserServer] = Future()

        def start() -> None:
            try:
                with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner
                    started.set_result(
                        viser.ViserServer(
                            host=self._host, port=self._asked_port, label="voxplore", verbose=False
                        )
                    )
            except BaseException as error:
                started.set_exception(error)

        threading.Thread(target=start, name="viewer-start", daemon=True).start()
        try:
            return started.result(timeout=START_TIMEOUT_S)
        except TimeoutError:
            raise ViewerError(
                f"the viewer did not start on {self._host} within {START_TIMEOUT_S:.0f} s "
                f"(no free port from {self._asked_port} up?)"
            ) from None

    def stop(self) -> None:
        """Stop the thread and the viser server. Idempotent."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self._analysis is not None:
            # Wait for a pattern search in flight: it reads the storage, which whoever stops
            # the viewer may close next (a query on a closed SQLite connection can crash).
            self._analysis.shutdown(wait=True, cancel_futures=True)
            self._analysis = None
        if self._server is not None:
            with contextlib.redirect_stdout(io.StringIO()):
                self._server.stop()
            self._server = None

    @property
    def port(self) -> int:
        """The port viser actually bound."""
        return self._running_server().get_port()

    @property
    def url(self) -> str:
        """The viewer's address for a browser."""
        host = "127.0.0.1" if self._host in ("0.0.0.0", "") else self._host
        return f"http://{host}:{self.port}/"

    @property
    def server(self) -> viser.ViserServer:
        """The viser server (for tests and tools)."""
        return self._running_server()

    @property
    def session_id(self) -> str | None:
        """The session on view, or None."""
        view = self._view
        return view.session_id if view else None

    def select(self, session_id: str) -> None:
        """Show this session (from the next sync on) instead of the newest live one."""
        with self._lock:
            self._requested = session_id

    def client_count(self) -> int:
        """Browsers connected now."""
        return len(self._running_server().get_clients())

    def _running_server(self) -> viser.ViserServer:
        if self._server is None:
            raise ViewerError("the viewer is not started; call start() first")
        return self._server

    # --- the viewer's thread ----------------------------------------------------------------

    def _run(self) -> None:
        subscription = self._bus.subscribe()
        last_render = next_render = next_sync = time.monotonic()
        while not self._stopping.is_set():
            wait_s = max(0.0, min(next_render, next_sync) - time.monotonic())
            frames = subscription.wait(wait_s)
            self._guarded(self._receive, frames)
            now = time.monotonic()
            if now >= next_sync:
                next_sync = now + SYNC_PERIOD_S
                self._guarded(self._sync)
            if now >= next_render:
                next_render = max(next_render + self._period_s, now)
                self._guarded(self._render, now - last_render)
                last_render = now

    def _guarded(self, work: Callable[..., None], *args: object) -> None:
        # One bad frame or a vanished session must not end the viewer's thread.
        try:
            work(*args)
        except Exception:
            logger.exception("viewer: %s failed", getattr(work, "__name__", work))

    def _receive(self, frames: list[Frame]) -> None:
        view = self._view
        if view is None:
            return
        for frame in frames:
            if frame.session_id == view.session_id:
                view.playback.add(frame)
                self._gui().add_frame(frame)

    def _sync(self) -> None:
        """Follow the session choice, and show the sessions' states and parameters."""
        sessions, _ = self._manager.list_sessions(0, LISTED_SESSIONS)
        record = self._wanted(sessions)
        shown = self._view.session_id if self._view is not None else self._without_scene
        if record is None and shown is not None:
            self._show(None)
        elif record is not None and shown != record.id:
            self._show(record)
        gui = self._gui()
        gui.sync(sessions, record)
        view = self._view
        if view is not None and record is not None:
            gui.timeline.refresh(record)
            self._refresh_patterns(view, record)

    def _wanted(self, sessions: list[SessionRecord]) -> SessionRecord | None:
        with self._lock:
            requested = self._requested
        if requested is not None:
            try:
                return self._manager.get(requested)
            except NotFound:
                with self._lock:
                    if self._requested == requested:
                        self._requested = None
        live = [r for r in sessions if r.state in LIVE]
        shown = live or sessions
        return shown[0] if shown else None

    def _show(self, record: SessionRecord | None) -> None:
        if self._view is not None:
            self._view.scene.remove()
            self._view = None
        self._follow_targets.clear()
        self._without_scene = None
        self._gui().timeline.show_session(record)
        if record is None:
            self._gui().show_session(None, [])
            return
        try:
            robot = self._manager.catalog.get(record.robot)
        except (NotFound, InvalidInput) as error:  # its robot was deleted, or no longer reads
            logger.warning("viewer: session %s shown without its robot: %s", record.id, error)
            self._without_scene = record.id
            self._gui().show_session(record, self._manager.recent_steps(record.id, PLOT_STEPS))
            return
        look = robot_look(robot)
        view = SessionView(self._running_server(), record, look)
        recent = self._manager.recent_steps(record.id, PLOT_STEPS)
        self._gui().show_session(record, recent)
        latest = self._bus.latest(record.id)
        if latest is not None:
            view.playback.add(latest)
        self._view = view
        self._floor.position = (0.0, 0.0, view.look.floor_height_m)
        self._aim_cameras(view)

    def _refresh_patterns(self, view: SessionView, record: SessionRecord) -> None:
        """Find the patterns on a thread of their own (a long run takes a while) and show them
        once found; the rendering goes on meanwhile."""
        gui = self._gui()
        search = view.pattern_search
        if search is not None:
            if not search.done():
                return
            view.pattern_search = None
            gui.show_patterns(search.result())
            gui.timeline.show_patterns(search.result())
        now = time.monotonic()
        new_steps = record.steps_done != view.patterns_at_step
        if gui.patterns_wanted or (new_steps and now - view.patterns_at >= PATTERN_PERIOD_S):
            view.patterns_at_step = record.steps_done
            view.patterns_at = now
            gui.patterns_requested()
            if self._analysis is not None:
                view.pattern_search = self._analysis.submit(self._manager.patterns, record.id)

    def _render(self, wall_dt_s: float) -> None:
        view = self._view
        if view is None:
            return
        pose = view.playback.advance(wall_dt_s, self._gui().playback_mode)
        recorded = self._gui().timeline.pose(wall_dt_s, live_frames=pose is not None)
        if recorded is not None:  # the time slider shows the recording
            pose = recorded
        if pose is None:
            pose = _rest_pose(view.look) if view.shown_time_s is None else None
        if pose is None or pose.time_s == view.shown_time_s:
            return
        server = self._running_server()
        clients = server.get_clients()
        if not clients and not self._render_without_browser:
            return
        view.scene.show(pose)
        view.shown_time_s = pose.time_s
        self.frames_rendered += 1
        if self._gui().following:
            self._follow(clients, pose.com_position_m)

    def _follow(self, clients: dict[int, viser.ClientHandle], com: np.ndarray) -> None:
        """Move each browser's camera with the robot (horizontally; its own view angle kept)."""
        if not np.all(np.isfinite(com)):
            return
        for client_id, client in clients.items():
            target = self._follow_targets.get(client_id)
            if target is None:  # a browser new to this view: aim it at the robot
                self._follow_targets[client_id] = com.copy()
                _aim(client, com)
                continue
            shift = com - target
            shift[2] = 0.0
            if np.linalg.norm(shift) < FOLLOW_THRESHOLD_M:
                continue
            self._follow_targets[client_id] = target + shift
            with contextlib.suppress(AssertionError, ValueError):  # camera not yet reported
                client.camera.position = client.camera.position + shift
        for gone in set(self._follow_targets) - set(clients):
            del self._follow_targets[gone]

    def _aim_cameras(self, view: SessionView) -> None:
        latest = view.playback.latest
        com = latest.com_position_m if latest is not None else _rest_pose(view.look).com_position_m
        if not np.all(np.isfinite(com)):
            return
        server = self._running_server()
        server.initial_camera.look_at = tuple(com)
        server.initial_camera.position = tuple(com + CAMERA_OFFSET_M)
        for client in server.get_clients().values():
            _aim(client, com)

    def _gui(self) -> Dashboard:
        if self._dashboard is None:
            raise ViewerError("the viewer is not started; call start() first")
        return self._dashboard


def _aim(client: viser.ClientHandle, com: np.ndarray) -> None:
    """Put a browser's camera at the standard offset from the robot, looking at it."""
    # AssertionError: viser's camera state before the browser first reported it.
    with contextlib.suppress(AssertionError, ValueError), client.atomic():
        client.camera.position = tuple(com + CAMERA_OFFSET_M)
        client.camera.look_at = tuple(com)


def _rest_pose(look: RobotLook) -> Pose:
    """The robot as built, before its first frame (so a created session shows its robot)."""
    positions = look.voxel_initial_position_m
    orientations = np.tile([1.0, 0.0, 0.0, 0.0], (look.voxel_count, 1))
    return Pose(0.0, 0, positions, orientations, np.zeros(0), positions.mean(axis=0))
