"""The lab rig inside the service: one shared driver, its link, its e-stop and who may drive it.

`RigManager` owns the single `RigDriver` of the server. The API connects and disconnects it,
reads its status and e-stops it; a `backend: rig` session leases it for the whole time its
worker runs (`acquire` → `RigLease.release`), so at most one session drives the rig at a time.

Safety, in the order it acts:

* the firmware vents every chamber on host silence (`rig_watchdog_s`), at the end of every
  command's duration and on power loss, whatever the host does;
* `estop()` never blocks and is always allowed: the driver latches on the host and re-sends
  STOP until the device confirms; the session stepping fails at once with an e-stop error;
  nothing moves again until someone calls `clear_estop()` (an explicit human decision);
* a rig session whose worker ends (finished, stopped, failed) vents the rig before it lets go
  of the lease, and `close()` (server shutdown) vents and disconnects in every case.

Only the driver's frozen `RigStatus` and events leave this module towards the API threads.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

from hardware.driver import RigDriver, usb_locator
from hardware.driver_types import LinkState, RigEvent, RigStatus
from hardware.errors import RigError
from server.errors import InvalidInput, WrongState
from server.settings import Settings

RECENT_EVENTS = 20
"""How many of the driver's latest events the status shows."""

_IDLE = (LinkState.DISCONNECTED, LinkState.FAILED)
"""Link states in which the driver may be replaced by one on another port."""


@dataclass(frozen=True)
class RigSnapshot:
    """The rig as the API shows it: the driver's status plus who holds the rig and why it failed.

    Attributes:
        status: the driver's snapshot, or None before the first `POST /rig/connect`.
        session_id: the session that leases the rig now, if any.
        session_fault: how the last rig session that failed ended (a rig fault, an e-stop).
        events: the driver's latest events, oldest first.
    """

    status: RigStatus | None
    session_id: str | None
    session_fault: str | None
    events: tuple[RigEvent, ...] = field(default_factory=tuple)

    @property
    def connected(self) -> bool:
        """Whether the link is up (handshaken and configured)."""
        return self.status is not None and self.status.state is LinkState.READY

    @property
    def estop_latched(self) -> bool:
        """The e-stop is latched on the host or on the device (its latch survives a reconnect)."""
        return self.status is not None and (
            self.status.estop_latched or "ESTOP" in self.status.device_flags
        )


@dataclass(frozen=True)
class RigLease:
    """Exclusive use of the rig by one session, until `release()` (called by its worker)."""

    session_id: str
    driver: RigDriver
    manager: RigManager

    @property
    def settings(self) -> Settings:
        """The server's settings (the rig body's settle time and command margin)."""
        return self.manager.settings

    def release(self, fault: str | None = None) -> None:
        """Give the rig back; `fault` is why the session failed, if it did (shown by `/rig`)."""
        self.manager.release(self.session_id, fault)


class RigManager:
    """The server's one rig: connect, disconnect, status, e-stop and the session lease.

    From `settings`: the driver's configuration, the default port (`rig_port`) and the USB id
    that finds the board again after an unplug (`rig_usb_id`). Creating one opens nothing.
    Every method is thread-safe.
    """

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.config = settings.rig_config()
        self.default_port = settings.rig_port
        self._locate = _locator(settings.rig_usb_id)
        self._lock = threading.Lock()
        self._connecting = threading.Lock()
        self._driver: RigDriver | None = None
        self._session_id: str | None = None
        self._session_fault: str | None = None

    # --- link -------------------------------------------------------------------------------

    def connect(self, port: str | None = None) -> RigSnapshot:
        """Open the port and handshake (blocking, up to the handshake timeout); the rig stays
        vented and disarmed. Connecting again to the same port is a no-op."""
        path = port or self.default_port
        if path is None:
            raise InvalidInput(
                'no rig port: send {"port": "/dev/ttyACM0"} or set VOXPLORE_RIG_PORT',
                ("body", "port"),
            )
        # one connect at a time: a second caller waits and then finds the link up
        with self._connecting:
            driver = self._driver_for(path)
            try:
                driver.connect()
            except RigError as error:
                raise WrongState(f"cannot connect to the rig on {path}: {error}") from None
            # the first sample shows the device's flags: an e-stop latched before this link
            driver.wait_for_sample(driver.sample_count, self.config.stale_after_s)
        return self.snapshot()

    def disconnect(self) -> RigSnapshot:
        """Vent and close the link; refused while a session holds the rig."""
        with self._lock:
            if self._session_id is not None:
                raise WrongState(
                    f"session {self._session_id} is driving the rig; stop it first "
                    f"(POST /sessions/{self._session_id}/stop), or POST /rig/estop"
                )
            driver = self._driver
        if driver is not None:
            driver.disconnect()
        return self.snapshot()

    def close(self) -> None:
        """Server shutdown: vent and disconnect whatever holds the rig (idempotent)."""
        with self._lock:
            driver = self._driver
        if driver is not None:
            driver.disconnect()

    # --- safety -----------------------------------------------------------------------------

    def estop(self) -> RigSnapshot:
        """Soft e-stop, always allowed and never blocking: vent all, latch until cleared."""
        with self._lock:
            driver = self._driver
        if driver is not None:
            driver.estop()
        return self.snapshot()

    def clear_estop(self) -> RigSnapshot:
        """Clear a latched e-stop (the rig stays vented until a session commands it)."""
        with self._lock:
            if self._session_id is not None:
                raise WrongState(
                    f"session {self._session_id} still holds the rig; stop it "
                    f"(POST /sessions/{self._session_id}/stop) before clearing the e-stop"
                )
            driver = self._driver
        if driver is None or driver.status().state is not LinkState.READY:
            raise WrongState("the rig is not connected: POST /rig/connect first")
        try:
            driver.arm(clear_estop=True)
        except RigError as error:
            raise WrongState(f"the rig refused to clear its e-stop: {error}") from None
        # the status shows the device's flags of its latest sample: wait for one sent after ARM
        driver.wait_for_sample(driver.sample_count, self.config.stale_after_s)
        return self.snapshot()

    # --- sessions ---------------------------------------------------------------------------

    def acquire(self, session_id: str) -> RigLease:
        """Lease the rig to a session, or `WrongState` saying what to do first.

        Where the newest sample is stale it first waits (up to `stale_after_s`, outside the
        rig's lock: an e-stop never waits) for the next one: on a busy host the samples come in
        late, which is no dead link.
        """
        with self._lock:
            driver = self._driver
        if driver is not None and driver.status().sensors_stale:
            driver.wait_for_sample(driver.sample_count, self.config.stale_after_s)
        with self._lock:
            driver = self._driver
            if self._session_id is not None and self._session_id != session_id:
                raise WrongState(
                    f"the rig is in use by session {self._session_id} (one rig session runs at "
                    f"a time); stop it first (POST /sessions/{self._session_id}/stop), or wait "
                    "for its step in flight to end"
                )
            snapshot = self._snapshot_locked()
            if driver is None or snapshot.status is None:
                raise WrongState("the rig is not connected: POST /rig/connect first")
            if not snapshot.connected:
                raise WrongState(
                    f"the rig is not connected (link {snapshot.status.state}: "
                    f"{snapshot.status.last_fault or 'no fault recorded'}): POST /rig/connect "
                    "first (after POST /rig/disconnect if it failed)"
                )
            if snapshot.status.sensors_stale:
                raise WrongState(
                    "the rig sends no fresh sensor samples (GET /rig shows the link); check its "
                    "cable and power, or POST /rig/disconnect and POST /rig/connect"
                )
            if snapshot.estop_latched:
                reason = snapshot.status.latched_reason or "on the device"
                raise WrongState(
                    f"the rig's e-stop is latched ({reason}); check the rig, then "
                    "POST /rig/estop/clear"
                )
            self._session_id = session_id
            self._session_fault = None
            return RigLease(session_id, driver, self)

    def release(self, session_id: str, fault: str | None = None) -> None:
        """End the lease of `session_id` (a stale release of another session does nothing)."""
        with self._lock:
            if self._session_id != session_id:
                return
            self._session_id = None
            if fault is not None:
                self._session_fault = f"session {session_id} failed: {fault}"

    @property
    def holder(self) -> str | None:
        """The session that leases the rig now, if any."""
        with self._lock:
            return self._session_id

    # --- observation ------------------------------------------------------------------------

    def snapshot(self) -> RigSnapshot:
        """A consistent, immutable view of the rig now."""
        with self._lock:
            return self._snapshot_locked()

    def _snapshot_locked(self) -> RigSnapshot:
        driver = self._driver
        if driver is None:
            return RigSnapshot(None, self._session_id, self._session_fault)
        events = driver.events_after(max(0, driver.event_count - RECENT_EVENTS))
        return RigSnapshot(driver.status(), self._session_id, self._session_fault, tuple(events))

    def _driver_for(self, path: str) -> RigDriver:
        """The driver on `path`: the current one (which keeps its e-stop latch), or a new one
        when the rig moved to another port and no session holds it."""
        with self._lock:
            driver = self._driver
            status = driver.status() if driver is not None else None
            if driver is not None and status is not None and status.port == path:
                return driver
            if status is not None and status.state not in _IDLE:
                raise WrongState(
                    f"the rig is {status.state} on {status.port}; POST /rig/disconnect "
                    f"before connecting to {path}"
                )
            latched = status is not None and status.estop_latched
            self._driver = RigDriver(path, self.config, locate=self._locate)
            if latched:  # a new port is no way around the e-stop
                with contextlib.suppress(RigError):
                    self._driver.estop()
            return self._driver


def _locator(usb_id: str | None) -> Callable[[], str | None] | None:
    """The driver's `locate` for a "VID:PID" (hex) USB id, or None without one."""
    if usb_id is None:
        return None
    vid, pid = (int(part, 16) for part in usb_id.split(":"))
    return usb_locator(vid, pid)
