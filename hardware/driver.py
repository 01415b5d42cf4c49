"""The pyserial driver of the rig: its public API and its one I/O thread.

`RigDriver` owns the serial port. Its I/O thread reads every byte (so no caller ever blocks on
reading), answers the protocol's liveness rules and recovers the link (`hardware.link`):

* handshake: HELLO every `hello_interval_s` until a HI with the same nonce (an Uno resets when
  the port opens and stays in its bootloader for 1–2 s), version and firmware check, CFG, and
  the first sample;
* heartbeat PING every `heartbeat_s` (the device vents after `watchdog_s` of host silence);
* bad frames are counted; a sustained error rate, an EV BOOT / new boot id (device reset), or a
  silent device make it re-handshake on the same port; a serial error (unplug) makes it close,
  back off, find the device again (`locate`, e.g. by USB id) and reopen;
* every recovery increments `link_epoch` and leaves the device **disarmed** (HELLO vents it), so
  the control step in flight is interrupted and nothing inflates until someone calls `arm()`.

Callers in other threads use `command`, `arm`, `estop`, `status` and the sample and event logs
(`hardware.driver_log`). `estop()` never blocks: it latches on the host and the I/O thread
re-sends STOP until the device reports its e-stop flag. When the driver gives up (a command never
acknowledged, the link lost beyond `reconnect_timeout_s`) it latches too and sends STOP if it can;
the device's watchdog and per-command deadline vent the rig anyway, so no chamber is left
inflating.

One lock (a `threading.Condition`) guards all shared state (`LinkFacts`, `DriverLog`) for the
API threads and the I/O thread alike; the port has its own write lock.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Sequence

from serial.tools import list_ports

from hardware.driver_log import DriverLog, build_status_locked
from hardware.driver_types import (
    HostEvent,
    LinkState,
    ReceivedSample,
    RigConfig,
    RigEvent,
    RigStatus,
)
from hardware.errors import (
    EStopActiveError,
    RigDisconnectedError,
    RigError,
    RigFaultError,
)
from hardware.link import RigLink
from hardware.link_facts import LinkFacts
from hardware.protocol import Action, Arm, Command, Nak, NakCode, Ref
from hardware.serial_port import RigPort, SerialErrors


def usb_locator(vid: int, pid: int, serial_number: str | None = None) -> Callable[[], str | None]:
    """A `locate` callable that finds the rig's port by USB vendor/product id (and serial)."""

    def locate() -> str | None:
        for port in list_ports.comports():
            same_serial = serial_number is None or port.serial_number == serial_number
            if port.vid == vid and port.pid == pid and same_serial:
                return port.device
        return None

    return locate


class RigDriver:
    """The rig over a serial port; see the module docstring for the behaviour.

    `port` is the device path (``/dev/ttyACM0``, a pty from the emulator); `locate`, if given, is
    asked for the current path before every reopen (the node may come back under a new name).
    """

    def __init__(
        self,
        port: str,
        config: RigConfig | None = None,
        *,
        locate: Callable[[], str | None] | None = None,
    ) -> None:
        self.config = config or RigConfig()
        self._lock = threading.Condition()
        self._closing = threading.Event()
        self._thread: threading.Thread | None = None
        self._connect_error: RigError | None = None
        self._command_seq = 0
        self._facts = LinkFacts(port_path=port)
        self._log = DriverLog(self._lock, self.config.history_samples)
        self._port = RigPort(self.config.baudrate, self.config.read_timeout_s)
        self._link = RigLink(
            self.config, self._lock, self._port, self._facts, self._log, self._closing, locate
        )

    # -- connection ----------------------------------------------------------------------------

    def connect(self) -> RigStatus:
        """Open the port, handshake and configure (blocking); the device stays disarmed.

        Raises `HandshakeError`, `FirmwareMismatchError` (nothing was driven) or
        `RigDisconnectedError` (the port cannot be opened).
        """
        with self._lock:
            if self._facts.state is LinkState.READY:
                return self._status_locked()
            if self._thread is not None and self._thread.is_alive():
                raise RigDisconnectedError(
                    f"the driver is {self._facts.state}; wait for it or call disconnect() first"
                )
            self._closing.clear()
            self._connect_error = None
            self._facts.state = LinkState.CONNECTING
        self._thread = threading.Thread(target=self._run, name="rig-driver-io", daemon=True)
        self._thread.start()
        with self._lock:
            self._lock.wait_for(lambda: self._facts.state is not LinkState.CONNECTING)
            if self._connect_error is not None:
                raise self._connect_error
            return self._status_locked()

    def disconnect(self) -> None:
        """Vent the rig if armed, stop the I/O thread and close the port (idempotent)."""
        with self._lock:
            vent = self._facts.state is LinkState.READY and self._facts.armed
            seq = self._next_command_seq_locked() if vent else 0
        if vent:
            # if this fails, the device's watchdog vents it within watchdog_s of our silence
            with contextlib.suppress(RigError):
                self._port.send(Command(seq, (Action.DEFLATE,) * self.config.n_chambers, 1000))
        self._closing.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=10)
        self._port.close()
        with self._lock:
            self._facts.state = LinkState.DISCONNECTED
            self._facts.armed = False
            self._lock.notify_all()

    close = disconnect

    def wait_until_ready(self, timeout_s: float) -> RigStatus:
        """Block until the link is READY again (after a recovery); raise if it failed."""
        facts = self._facts
        with self._lock:
            self._lock.wait_for(
                lambda: facts.state in (LinkState.READY, LinkState.FAILED, LinkState.DISCONNECTED),
                timeout_s,
            )
            if facts.state is not LinkState.READY:
                raise RigDisconnectedError(
                    f"the rig link is {facts.state} ({facts.last_fault or 'no fault recorded'}); "
                    "check cable and power, then disconnect() and connect()"
                )
            return self._status_locked()

    # -- commands --------------------------------------------------------------------------

    def arm(self, *, clear_estop: bool = False) -> None:
        """Arm the device so that it accepts commands; clears latched device faults.

        A latched e-stop is only cleared with ``clear_estop=True`` (an explicit human decision).
        """
        facts = self._facts
        with self._lock:
            if facts.estop_latched and not clear_estop:
                raise EStopActiveError(
                    f"e-stop latched ({facts.latched_reason}); check the rig, then call "
                    "arm(clear_estop=True)",
                    "ESTOP",
                )
            epoch = self._require_ready_locked()
            facts.clearing_estop = clear_estop
        try:
            reply = self._link.request(Arm(), Ref.ARM, 0, epoch, pump=self._on_io_thread())
        finally:
            with self._lock:
                facts.clearing_estop = False
        if isinstance(reply, Nak):
            raise _nak_error(reply)
        with self._lock:
            facts.clear_latch()
            facts.armed = True

    def command(self, actions: Sequence[Action], duration_s: float) -> int:
        """Send one CMD (resent with the same seq until acknowledged); return its seq.

        The device keeps `actions` for at most `duration_s`, then vents.
        """
        if len(actions) != self.config.n_chambers:
            raise ValueError(f"{len(actions)} actions for {self.config.n_chambers} chambers")
        facts = self._facts
        with self._lock:
            if facts.estop_latched:
                raise EStopActiveError(f"e-stop latched ({facts.latched_reason})", "ESTOP")
            epoch = self._require_ready_locked()
            if not facts.armed:
                raise RigFaultError("the rig is not armed; call arm() first", "NOTARMED")
            seq = self._next_command_seq_locked()
        message = Command(seq, tuple(actions), max(1, round(duration_s * 1000)))
        reply = self._link.request(message, Ref.CMD, seq, epoch, pump=self._on_io_thread())
        if isinstance(reply, Nak):
            with self._lock:
                facts.armed = False
            raise _nak_error(reply)
        return seq

    def estop(self) -> None:
        """Soft e-stop from any thread, without blocking: latch, send STOP, keep re-sending it."""
        self._link.estop()

    # -- observation -----------------------------------------------------------------------

    def status(self) -> RigStatus:
        """A consistent snapshot, safe to call from any thread."""
        with self._lock:
            return self._status_locked()

    @property
    def sample_count(self) -> int:
        """How many samples were received so far (the index of the next one)."""
        return self._log.sample_count

    @property
    def event_count(self) -> int:
        """How many events were logged so far (the index of the next one)."""
        return self._log.event_count

    @property
    def hellos_sent(self) -> int:
        """HELLO messages sent so far (the handshake retries until the bootloader is done)."""
        with self._lock:
            return self._facts.counters.hellos_sent

    def samples_after(self, index: int) -> list[ReceivedSample]:
        """Samples with index >= `index` still in the history."""
        return self._log.samples_after(index)

    def events_after(self, index: int) -> list[RigEvent]:
        """Events with index >= `index` still in the log."""
        return self._log.events_after(index)

    def wait_for_events(self, index: int, timeout_s: float) -> list[RigEvent]:
        """Wait up to `timeout_s` for events with index >= `index`; return them (maybe none)."""
        return self._log.wait_for_events(index, timeout_s)

    def wait_for_sample(self, index: int, timeout_s: float) -> bool:
        """Wait until a sample with index >= `index` arrived."""
        return self._log.wait_for_sample(index, timeout_s)

    def __enter__(self) -> RigDriver:
        self.connect()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.disconnect()

    # -- I/O thread ------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._run_link()
        except Exception as error:  # a bug must not leave a silent, dead link behind
            self._link.fail(f"driver I/O thread crashed: {error!r}")
            raise

    def _run_link(self) -> None:
        link = self._link
        try:
            link.open(self._facts.port_path)
            link.handshake()
        except RigError as error:
            self._port.close()
            with self._lock:
                self._connect_error = error
                self._facts.last_fault = str(error)
                self._facts.state = LinkState.DISCONNECTED
                self._lock.notify_all()
            return
        link.set_state(LinkState.READY)
        while not self._closing.is_set():
            reason = self._serve()
            if self._closing.is_set() or not link.recover(reason):
                break
        self._port.close()

    def _serve(self) -> HostEvent:
        """Read, heartbeat and watch the link until it needs recovery; return why."""
        link = self._link
        while not self._closing.is_set():
            try:
                link.pump()
                now_s = time.monotonic()
                link.heartbeat(now_s)
                link.resend_stop(now_s)
            except SerialErrors:
                return HostEvent.LINK_LOST
            except RigDisconnectedError:
                return HostEvent.LINK_LOST
            problem = link.link_problem(time.monotonic())
            if problem is not None:
                return problem
        return HostEvent.LINK_LOST

    # -- helpers ---------------------------------------------------------------------------

    def _on_io_thread(self) -> bool:
        return threading.current_thread() is self._thread

    def _require_ready_locked(self) -> int:
        facts = self._facts
        if facts.state is not LinkState.READY:
            raise RigDisconnectedError(
                f"the rig link is {facts.state} ({facts.last_fault or 'not connected'}); "
                "connect() or wait_until_ready()"
            )
        return facts.link_epoch

    def _next_command_seq_locked(self) -> int:
        self._command_seq = (self._command_seq + 1) & 0xFFFF
        return self._command_seq

    def _status_locked(self) -> RigStatus:
        return build_status_locked(
            self._facts, self._log, self.config, self._port.framer.overlong_dropped
        )


def _nak_error(nak: Nak) -> RigFaultError:
    advice = {
        NakCode.ESTOP: "e-stop latched: check the rig, then arm(clear_estop=True)",
        NakCode.NOTARMED: "the device is disarmed (it was reset or e-stopped): call arm()",
        NakCode.NOCFG: "the device lost its configuration: reconnect",
        NakCode.FAULT: "a sensor reads implausibly (stuck at 0 or 1023): check its wiring",
        NakCode.RANGE: "a value is beyond the firmware's absolute limits",
        NakCode.CHAMBERS: "the number of chambers does not match the device",
    }
    text = f"device refused {nak.ref.value}: {advice[nak.code]}"
    if nak.code is NakCode.ESTOP:
        return EStopActiveError(text, "ESTOP")
    return RigFaultError(text, nak.code.value)
