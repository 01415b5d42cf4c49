"""The pyserial driver of the rig: one I/O thread, handshake, heartbeat, recovery, faults.

`RigDriver` owns the serial port. Its I/O thread reads every byte (so no caller ever blocks on
reading), answers the protocol's liveness rules and recovers the link:

* handshake: HELLO every `hello_interval_s` until a HI with the same nonce (an Uno resets when
  the port opens and stays in its bootloader for 1–2 s), version and firmware check, CFG;
* heartbeat PING every `heartbeat_s` (the device vents after `watchdog_s` of host silence);
* bad frames are counted; a sustained error rate, an EV BOOT / new boot id (device reset), or a
  silent device make it re-handshake on the same port; a serial error (unplug) makes it close,
  back off, find the device again (`locate`, e.g. by USB id) and reopen;
* every recovery increments `link_epoch` and leaves the device **disarmed** (HELLO vents it), so
  the control step in flight is interrupted and nothing inflates until someone calls `arm()`.

Callers in other threads use `command`, `arm`, `estop`, `status` and the sample and event logs.
`estop()` never blocks: it latches on the host and the I/O thread re-sends STOP until the device
reports its e-stop flag. When the driver gives up (a command never acknowledged, the link lost
beyond `reconnect_timeout_s`) it latches too and sends STOP if it can; the device's watchdog and
per-command deadline vent the rig anyway, so no chamber is left inflating.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Literal, TypeVar

import serial
from serial.tools import list_ports

from hardware.driver_types import (
    HostEvent,
    LinkState,
    ReceivedSample,
    RigConfig,
    RigEvent,
    RigStatus,
)
from hardware.errors import (
    CommandNotAcknowledgedError,
    EStopActiveError,
    FirmwareMismatchError,
    FrameError,
    FrameReject,
    HandshakeError,
    RigConfigError,
    RigDisconnectedError,
    RigError,
    RigFaultError,
    StepInterruptedError,
)
from hardware.protocol import (
    PROTOCOL_VERSION,
    Ack,
    Action,
    Arm,
    Command,
    DeviceFlag,
    Event,
    EventCode,
    Hello,
    Hi,
    LineFramer,
    Message,
    Nak,
    NakCode,
    Ping,
    Pong,
    Ref,
    Sample,
    Stop,
    decode,
    encode,
)

SerialErrors = (serial.SerialException, OSError)
T = TypeVar("T")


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
        self._port_path = port
        self._locate = locate
        self._lock = threading.Condition()
        self._write_lock = threading.Lock()
        self._closing = threading.Event()
        self._thread: threading.Thread | None = None
        self._serial: serial.Serial | None = None
        self._framer = LineFramer()
        self._state = LinkState.DISCONNECTED
        self._connect_error: RigError | None = None
        self._hi: Hi | None = None
        self._boot_id: int | None = None
        self._epoch = 0
        self._armed = False
        self._estop_latched = False
        self._latched_reason: str | None = None
        # True while an arm(clear_estop=True) is in flight: its ACK clears the host latch at once
        # (in the I/O thread, under the lock), and no STOP is re-sent meanwhile.
        self._clearing_estop = False
        self._last_fault: str | None = None
        self._replies: dict[tuple[Ref, int], Ack | Nak] = {}
        self._pending_hi: dict[int, Hi] = {}
        self._samples: deque[ReceivedSample] = deque(maxlen=self.config.history_samples)
        self._sample_total = 0
        self._events: deque[RigEvent] = deque(maxlen=1024)
        self._event_total = 0
        self._nonce = 0
        self._command_seq = 0
        self._ping_seq = 0
        self._ping_sent_s: dict[int, float] = {}
        self._round_trip_s: float | None = None
        self._last_seq: int | None = None
        self._last_device_ms: int | None = None
        self._last_frame_s = 0.0
        self._next_ping_s = 0.0
        self._next_stop_s = 0.0
        self._stop_sent_s = 0.0
        self._reset_suspected = False
        self._frame_window: deque[tuple[float, bool]] = deque()
        self._counters = dict.fromkeys(
            (
                "samples_lost",
                "stream_gap_warnings",
                "frames_bad",
                "noise_lines",
                "bytes_received",
                "command_resends",
                "reconnects",
                "device_resets",
                "hellos_sent",
            ),
            0,
        )

    # -- connection ----------------------------------------------------------------------------

    def connect(self) -> RigStatus:
        """Open the port, handshake and configure (blocking); the device stays disarmed.

        Raises `HandshakeError`, `FirmwareMismatchError` (nothing was driven) or
        `RigDisconnectedError` (the port cannot be opened).
        """
        with self._lock:
            if self._state is LinkState.READY:
                return self._status_locked()
            if self._thread is not None and self._thread.is_alive():
                raise RigDisconnectedError(
                    f"the driver is {self._state}; wait for it or call disconnect() first"
                )
            self._closing.clear()
            self._connect_error = None
            self._state = LinkState.CONNECTING
        self._thread = threading.Thread(target=self._run, name="rig-driver-io", daemon=True)
        self._thread.start()
        with self._lock:
            self._lock.wait_for(lambda: self._state is not LinkState.CONNECTING)
            if self._connect_error is not None:
                raise self._connect_error
            return self._status_locked()

    def disconnect(self) -> None:
        """Vent the rig if armed, stop the I/O thread and close the port (idempotent)."""
        with self._lock:
            vent = self._state is LinkState.READY and self._armed
            seq = self._next_command_seq() if vent else 0
        if vent:
            # if this fails, the device's watchdog vents it within watchdog_s of our silence
            with contextlib.suppress(RigError):
                self._send(Command(seq, (Action.DEFLATE,) * self.config.n_chambers, 1000))
        self._closing.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=10)
        self._close_port()
        with self._lock:
            self._state = LinkState.DISCONNECTED
            self._armed = False
            self._lock.notify_all()

    close = disconnect

    def wait_until_ready(self, timeout_s: float) -> RigStatus:
        """Block until the link is READY again (after a recovery); raise if it failed."""
        with self._lock:
            self._lock.wait_for(
                lambda: self._state in (LinkState.READY, LinkState.FAILED, LinkState.DISCONNECTED),
                timeout_s,
            )
            if self._state is not LinkState.READY:
                raise RigDisconnectedError(
                    f"the rig link is {self._state} ({self._last_fault or 'no fault recorded'}); "
                    "check cable and power, then disconnect() and connect()"
                )
            return self._status_locked()

    # -- commands --------------------------------------------------------------------------

    def arm(self, *, clear_estop: bool = False) -> None:
        """Arm the device so that it accepts commands; clears latched device faults.

        A latched e-stop is only cleared with ``clear_estop=True`` (an explicit human decision).
        """
        with self._lock:
            if self._estop_latched and not clear_estop:
                raise EStopActiveError(
                    f"e-stop latched ({self._latched_reason}); check the rig, then call "
                    "arm(clear_estop=True)",
                    "ESTOP",
                )
            epoch = self._require_ready()
            self._clearing_estop = clear_estop
        try:
            reply = self._request(Arm(), Ref.ARM, 0, epoch)
        finally:
            with self._lock:
                self._clearing_estop = False
        if isinstance(reply, Nak):
            raise _nak_error(reply)
        with self._lock:
            self._estop_latched = False
            self._latched_reason = None
            self._armed = True

    def command(self, actions: Sequence[Action], duration_s: float) -> int:
        """Send one CMD (resent with the same seq until acknowledged); return its seq.

        The device keeps `actions` for at most `duration_s`, then vents.
        """
        if len(actions) != self.config.n_chambers:
            raise ValueError(f"{len(actions)} actions for {self.config.n_chambers} chambers")
        with self._lock:
            if self._estop_latched:
                raise EStopActiveError(f"e-stop latched ({self._latched_reason})", "ESTOP")
            epoch = self._require_ready()
            if not self._armed:
                raise RigFaultError("the rig is not armed; call arm() first", "NOTARMED")
            seq = self._next_command_seq()
        message = Command(seq, tuple(actions), max(1, round(duration_s * 1000)))
        reply = self._request(message, Ref.CMD, seq, epoch)
        if isinstance(reply, Nak):
            with self._lock:
                self._armed = False
            raise _nak_error(reply)
        return seq

    def estop(self) -> None:
        """Soft e-stop from any thread, without blocking: latch, send STOP, keep re-sending it."""
        with self._lock:
            self._latch("e-stop requested by the host")
            self._add_event(HostEvent.ESTOP_REQUESTED, 0, "host", "e-stop requested")
            self._next_stop_s = 0.0
        # if this fails, the I/O thread re-sends it once the link is back; the device vents anyway
        with contextlib.suppress(RigError):
            self._send_stop()

    # -- observation -----------------------------------------------------------------------

    def status(self) -> RigStatus:
        """A consistent snapshot, safe to call from any thread."""
        with self._lock:
            return self._status_locked()

    @property
    def sample_count(self) -> int:
        """How many samples were received so far (the index of the next one)."""
        with self._lock:
            return self._sample_total

    @property
    def event_count(self) -> int:
        with self._lock:
            return self._event_total

    def samples_after(self, index: int) -> list[ReceivedSample]:
        """Samples with index >= `index` still in the history."""
        with self._lock:
            return self._tail(self._samples, self._sample_total - index)

    def events_after(self, index: int) -> list[RigEvent]:
        """Events with index >= `index` still in the log."""
        with self._lock:
            return self._tail(self._events, self._event_total - index)

    def wait_for_events(self, index: int, timeout_s: float) -> list[RigEvent]:
        """Wait up to `timeout_s` for events with index >= `index`; return them (maybe none)."""
        with self._lock:
            self._lock.wait_for(lambda: self._event_total > index, max(0.0, timeout_s))
            return self._tail(self._events, self._event_total - index)

    def wait_for_sample(self, index: int, timeout_s: float) -> bool:
        """Wait until a sample with index >= `index` arrived."""
        with self._lock:
            return self._lock.wait_for(lambda: self._sample_total > index, max(0.0, timeout_s))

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
            self._fail(f"driver I/O thread crashed: {error!r}")
            raise

    def _run_link(self) -> None:
        try:
            self._open(self._port_path)
            self._handshake()
        except RigError as error:
            self._close_port()
            with self._lock:
                self._connect_error = error
                self._last_fault = str(error)
                self._state = LinkState.DISCONNECTED
                self._lock.notify_all()
            return
        self._set_state(LinkState.READY)
        while not self._closing.is_set():
            reason = self._serve()
            if self._closing.is_set() or not self._recover(reason):
                break
        self._close_port()

    def _serve(self) -> HostEvent:
        """Read, heartbeat and watch the link until it needs recovery; return why."""
        while not self._closing.is_set():
            try:
                self._pump()
                now_s = time.monotonic()
                self._heartbeat(now_s)
                self._resend_stop(now_s)
            except SerialErrors:
                return HostEvent.LINK_LOST
            except RigDisconnectedError:
                return HostEvent.LINK_LOST
            problem = self._link_problem(time.monotonic())
            if problem is not None:
                return problem
        return HostEvent.LINK_LOST

    def _link_problem(self, now_s: float) -> HostEvent | None:
        with self._lock:
            if self._reset_suspected:
                return HostEvent.DEVICE_RESET
            if now_s - self._last_frame_s > self.config.silence_timeout_s:
                return HostEvent.DEVICE_SILENT
            while (
                self._frame_window and self._frame_window[0][0] < now_s - self.config.error_window_s
            ):
                self._frame_window.popleft()
            total = len(self._frame_window)
            bad = sum(1 for _, ok in self._frame_window if not ok)
            if total >= self.config.error_min_frames and bad > self.config.error_rate_limit * total:
                return HostEvent.ERROR_RATE
        return None

    def _recover(self, reason: HostEvent) -> bool:
        """Re-handshake (same port) or reopen (after a serial error) with back-off."""
        with self._lock:
            self._epoch += 1
            self._armed = False
            self._state = LinkState.RECONNECTING
            self._counters["reconnects"] += 1
            self._add_event(reason, 0, "host", f"link recovery: {reason.value}")
            self._last_fault = f"link recovery after {reason.value}"
        if reason is HostEvent.LINK_LOST:
            self._close_port()
        delay_s = self.config.reconnect_initial_delay_s
        give_up_s = time.monotonic() + self.config.reconnect_timeout_s
        while not self._closing.is_set():
            try:
                if self._serial is None:
                    self._open(self._current_path())
                self._handshake()
            except FirmwareMismatchError as error:
                return self._fail(str(error))
            except (RigError, *SerialErrors) as error:  # a failed attempt: back off, retry
                self._close_port()
                if time.monotonic() + delay_s > give_up_s:
                    return self._fail(f"gave up reconnecting after {reason.value}: {error}")
                self._closing.wait(delay_s)
                delay_s = min(2 * delay_s, self.config.reconnect_max_delay_s)
                continue
            with self._lock:
                self._add_event(HostEvent.RECONNECTED, 0, "host", "link re-established")
            self._set_state(LinkState.READY)
            return True
        return False

    def _fail(self, reason: str) -> bool:
        self._close_port()
        with self._lock:
            self._latch(reason)
            self._add_event(HostEvent.GAVE_UP, 0, "host", reason)
            self._state = LinkState.FAILED
            self._lock.notify_all()
        return False

    def _open(self, path: str) -> None:
        try:
            port = serial.Serial(
                port=path,
                baudrate=self.config.baudrate,
                timeout=self.config.read_timeout_s,
                write_timeout=1.0,
                exclusive=True,  # flock: a second process must not steal our bytes
            )
        except SerialErrors as error:
            raise RigDisconnectedError(
                f"cannot open {path}: {error}; check the cable, the port name, that no other "
                "program holds it, and that you may use it (dialout group)"
            ) from error
        self._framer.reset()
        with self._write_lock:
            self._serial = port
        with self._lock:
            self._port_path = path

    def _current_path(self) -> str:
        """Where the device is now: `locate()` (it may come back under a new name) or the last."""
        found = self._locate() if self._locate is not None else None
        return found or self._port_path

    def _close_port(self) -> None:
        with self._write_lock:
            port, self._serial = self._serial, None
        if port is not None:
            with contextlib.suppress(*SerialErrors):  # already gone (unplugged)
                port.close()

    def _handshake(self) -> None:
        """HELLO until a matching HI, check it, then CFG. Runs in the I/O thread."""
        # no input flush here: opening the port flushed it, and on a re-handshake the bytes
        # waiting may be the device's events (EV WDOG_VENT after a stall) that must be seen
        with self._lock:
            bytes_before = self._counters["bytes_received"]
            self._nonce = (self._nonce + 1) & 0xFFFF
            nonce = self._nonce
        hi = self._await_hi(nonce, bytes_before)
        self._check_identity(hi)
        with self._lock:
            samples_before = self._sample_total  # the device streams only after CFG
        reply = self._request(self.config.configure_message(), Ref.CFG, 0, None)
        if isinstance(reply, Nak):
            raise RigConfigError(
                f"device refused CFG ({reply.code}): lower chamber_max_pressure_kpa or check "
                "the number of chambers"
            )
        with self._lock:
            self._last_seq = self._last_device_ms = None
            self._reset_suspected = False
            self._frame_window.clear()
            self._last_frame_s = time.monotonic()
        self._await_first_sample(samples_before)

    def _await_first_sample(self, samples_before: int) -> None:
        """Pump until the device's first sample after CFG. The link is READY only then: the
        device keeps its e-stop latch across hosts (and its ARM would clear it), and that
        sample's flags are what the host latch mirrors, so status() and arm() see it at once."""
        deadline_s = time.monotonic() + self.config.handshake_timeout_s
        while not self._closing.is_set() and time.monotonic() < deadline_s:
            try:
                self._pump()
            except SerialErrors as error:
                raise RigDisconnectedError(f"port failed during the handshake: {error}") from error
            with self._lock:
                if self._sample_total > samples_before:
                    return
        raise HandshakeError(
            f"the device answered CFG but sent no sample within {self.config.handshake_timeout_s}"
            " s: check the firmware's streaming"
        )

    def _await_hi(self, nonce: int, bytes_before: int) -> Hi:
        deadline_s = time.monotonic() + self.config.handshake_timeout_s
        next_hello_s = 0.0
        while not self._closing.is_set():
            now_s = time.monotonic()
            if now_s >= deadline_s:
                break
            if now_s >= next_hello_s:
                self._send(Hello(PROTOCOL_VERSION, nonce))
                next_hello_s = now_s + self.config.hello_interval_s
                with self._lock:
                    self._counters["hellos_sent"] += 1
            try:
                self._pump()
            except SerialErrors as error:
                raise RigDisconnectedError(f"port failed during the handshake: {error}") from error
            with self._lock:
                hi = self._pending_hi.pop(nonce, None)
            if hi is not None:
                return hi
        with self._lock:
            foreign = self._counters["bytes_received"] - bytes_before
        if foreign:
            raise HandshakeError(
                f"no HI from {self._port_path} within {self.config.handshake_timeout_s} s, but "
                f"{foreign} bytes of other traffic: another sketch (e.g. Firmata) may be flashed; "
                "flash hardware/firmware/voxplore_rig"
            )
        raise HandshakeError(
            f"{self._port_path} stayed silent for {self.config.handshake_timeout_s} s: check "
            "the port name, the cable and that the board runs hardware/firmware/voxplore_rig"
        )

    def _check_identity(self, hi: Hi) -> None:
        if hi.protocol_version != PROTOCOL_VERSION or hi.firmware_name != self.config.firmware_name:
            raise FirmwareMismatchError(
                f"device runs {hi.firmware_name} (protocol v{hi.protocol_version}); this driver "
                f"needs {self.config.firmware_name} protocol v{PROTOCOL_VERSION}: flash "
                "hardware/firmware/voxplore_rig onto the board"
            )
        if hi.n_chambers != self.config.n_chambers:
            raise FirmwareMismatchError(
                f"device has {hi.n_chambers} chambers, the configuration "
                f"{self.config.n_chambers}: set chamber_max_pressure_kpa with one limit per chamber"
            )
        with self._lock:
            if self._boot_id is not None and hi.boot_id != self._boot_id:
                self._counters["device_resets"] += 1
                self._add_event(
                    HostEvent.DEVICE_RESET, 0, "host", f"boot id {self._boot_id} -> {hi.boot_id}"
                )
            self._boot_id = hi.boot_id
            self._hi = hi

    def _pump(self) -> None:
        """Read what is there (waiting at most `read_timeout_s`) and dispatch complete lines."""
        port = self._serial
        if port is None:
            raise RigDisconnectedError("port closed")
        data = port.read(max(1, port.in_waiting))
        if not data:
            return
        now_s = time.monotonic()
        lines = self._framer.feed(data)
        with self._lock:
            self._counters["bytes_received"] += len(data)
            for line in lines:
                self._on_line(line, now_s)
            self._lock.notify_all()

    def _heartbeat(self, now_s: float) -> None:
        if now_s < self._next_ping_s:
            return
        self._next_ping_s = now_s + self.config.heartbeat_s
        with self._lock:
            self._ping_seq = (self._ping_seq + 1) & 0xFFFF
            seq = self._ping_seq
            self._ping_sent_s = {seq: now_s}
        self._send(Ping(seq))

    def _resend_stop(self, now_s: float) -> None:
        with self._lock:
            latest = self._samples[-1] if self._samples else None
            confirmed = (
                latest is not None
                and latest.host_time_s > self._stop_sent_s
                and latest.sample.flags & DeviceFlag.ESTOP
            )
            due = (
                self._estop_latched
                and not self._clearing_estop
                and not confirmed
                and now_s >= self._next_stop_s
            )
        if due:
            self._send_stop()

    def _send_stop(self) -> None:
        now_s = time.monotonic()
        with self._lock:
            self._stop_sent_s = now_s
            self._next_stop_s = now_s + self.config.reply_timeout_s
        self._send(Stop())

    # -- dispatch (under the lock) ---------------------------------------------------------

    def _on_line(self, line: bytes, now_s: float) -> None:
        try:
            message = decode(line)
        except FrameError as error:
            if error.reason is FrameReject.NOT_FRAME:
                self._counters["noise_lines"] += 1
            else:
                self._counters["frames_bad"] += 1
                self._frame_window.append((now_s, False))
            return
        self._frame_window.append((now_s, True))
        self._last_frame_s = now_s
        self._dispatch(message, now_s)

    def _dispatch(self, message: Message, now_s: float) -> None:
        match message:
            case Sample():
                self._on_sample(message, now_s)
            case Event():
                self._on_device_event(message, now_s)
            case Ack() | Nak():
                self._replies[(message.ref, message.seq)] = message
                if isinstance(message, Ack) and message.ref is Ref.ARM and self._clearing_estop:
                    # The device has cleared its latch: so does the host, before any later
                    # sample or STOP re-send is looked at.
                    self._estop_latched = False
                    self._latched_reason = None
            case Hi():
                self._pending_hi[message.nonce] = message
            case Pong(seq=seq) if seq in self._ping_sent_s:
                self._round_trip_s = now_s - self._ping_sent_s.pop(seq)
            case _:
                self._counters["frames_bad"] += 1  # a host message coming back: echo?

    def _on_sample(self, sample: Sample, now_s: float) -> None:
        if self._last_device_ms is not None and sample.device_time_ms + 1000 < self._last_device_ms:
            self._reset_suspected = True  # the device clock jumped back: it rebooted
        elif self._last_seq is not None:
            self._counters["samples_lost"] += (sample.seq - self._last_seq - 1) & 0xFFFF
        if self._samples and now_s - self._samples[-1].host_time_s > 3 / self.config.stream_rate_hz:
            self._counters["stream_gap_warnings"] += 1
        self._last_seq, self._last_device_ms = sample.seq, sample.device_time_ms
        self._samples.append(ReceivedSample(sample, now_s, self._boot_id or 0, self._epoch))
        self._sample_total += 1
        if sample.flags & DeviceFlag.ESTOP and not (self._estop_latched or self._clearing_estop):
            # The device is latched, perhaps since before we connected (another host, the
            # button): mirror it, or our next arm() would silently clear it.
            self._latch("the device reports its e-stop latched")

    def _on_device_event(self, event: Event, now_s: float) -> None:
        self._add_event(event.code, event.detail, "device", _event_message(event))
        if event.code is EventCode.BOOT:
            self._reset_suspected = True
        elif event.code is EventCode.ESTOP:
            self._latch("the device reported an e-stop")
        if event.code is not EventCode.BOOT:
            self._last_fault = _event_message(event)

    def _add_event(
        self, code: str, detail: int, source: Literal["device", "host"], text: str
    ) -> None:
        self._events.append(
            RigEvent(self._event_total, code, detail, source, time.monotonic(), self._epoch, text)
        )
        self._event_total += 1
        self._lock.notify_all()

    def _latch(self, reason: str) -> None:
        if not self._estop_latched:
            self._latched_reason = reason
        self._estop_latched = True
        self._armed = False
        self._last_fault = reason

    # -- helpers ---------------------------------------------------------------------------

    def _send(self, message: Message) -> None:
        data = encode(message)
        with self._write_lock:
            port = self._serial
            if port is None:
                raise RigDisconnectedError("the rig is not connected; call connect()")
            try:
                port.write(data)
            except SerialErrors as error:
                raise RigDisconnectedError(f"writing to the rig failed: {error}") from error

    def _request(self, message: Message, ref: Ref, seq: int, epoch: int | None) -> Ack | Nak:
        """Send, wait `reply_timeout_s` for the ACK/NAK, resend the same message; give up."""
        key = (ref, seq)
        for attempt in range(self.config.command_attempts):
            with self._lock:
                self._replies.pop(key, None)
                if attempt:
                    self._counters["command_resends"] += 1
            self._send(message)
            reply = self._await_reply(key, time.monotonic() + self.config.reply_timeout_s, epoch)
            if reply is not None:
                return reply
        text = f"{message.TYPE} seq {seq} unacknowledged after {self.config.command_attempts} tries"
        if not isinstance(message, Command):
            raise CommandNotAcknowledgedError(f"{text}; check the link (status().frames_bad)")
        with self._lock:
            self._latch(f"gave up: {text}")
            self._add_event(HostEvent.GAVE_UP, seq, "host", text)
        # if this fails, the per-command deadline and the watchdog vent the rig
        with contextlib.suppress(RigError):
            self._send_stop()
        raise CommandNotAcknowledgedError(
            f"{text}; the rig was sent STOP. Check the link (status().frames_bad), then "
            "arm(clear_estop=True)"
        )

    def _await_reply(
        self, key: tuple[Ref, int], deadline_s: float, epoch: int | None
    ) -> Ack | Nak | None:
        if threading.current_thread() is self._thread:  # nobody else reads: pump ourselves
            while time.monotonic() < deadline_s and not self._closing.is_set():
                try:
                    self._pump()
                except SerialErrors as error:
                    raise RigDisconnectedError(f"port failed: {error}") from error
                with self._lock:
                    if key in self._replies:
                        return self._replies.pop(key)
            return None
        with self._lock:
            while key not in self._replies:
                if epoch is not None and self._epoch != epoch:
                    raise StepInterruptedError(
                        f"the link was re-established while waiting ({self._last_fault}); "
                        "call arm() (RigBody.reset()) before the next command",
                        "INTERRUPTED",
                    )
                remaining_s = deadline_s - time.monotonic()
                if remaining_s <= 0:
                    return None
                self._lock.wait(remaining_s)
            return self._replies.pop(key)

    def _require_ready(self) -> int:
        if self._state is not LinkState.READY:
            raise RigDisconnectedError(
                f"the rig link is {self._state} ({self._last_fault or 'not connected'}); "
                "connect() or wait_until_ready()"
            )
        return self._epoch

    def _next_command_seq(self) -> int:
        self._command_seq = (self._command_seq + 1) & 0xFFFF
        return self._command_seq

    def _set_state(self, state: LinkState) -> None:
        with self._lock:
            self._state = state
            self._lock.notify_all()

    @staticmethod
    def _tail(items: deque[T], count: int) -> list[T]:
        if count <= 0:
            return []
        return list(items)[-count:]

    def _status_locked(self) -> RigStatus:
        now_s = time.monotonic()
        latest = self._samples[-1] if self._samples else None
        sample = latest.sample if latest else None
        age_s = now_s - latest.host_time_s if latest else None
        fresh = latest is not None and latest.link_epoch == self._epoch
        counters = self._counters
        return RigStatus(
            state=self._state,
            port=self._port_path,
            firmware_name=self._hi.firmware_name if self._hi else None,
            firmware_version=self._hi.firmware_version if self._hi else None,
            boot_id=self._boot_id,
            n_chambers=self.config.n_chambers,
            link_epoch=self._epoch,
            armed=self._armed,
            estop_latched=self._estop_latched,
            latched_reason=self._latched_reason,
            last_fault=self._last_fault,
            sensors_stale=not fresh or age_s is None or age_s > self.config.stale_after_s,
            last_sample_age_s=age_s,
            pressure_kpa=tuple(p / 10 for p in sample.pressure_dkpa) if sample else None,
            accel_g=_accel_g(sample.accel_mg) if sample else None,
            bend_adc=sample.bend_adc if sample else None,
            device_flags=_flag_names(sample.flags) if sample else (),
            samples_received=self._sample_total,
            samples_lost=counters["samples_lost"],
            stream_gap_warnings=counters["stream_gap_warnings"],
            frames_bad=counters["frames_bad"],
            noise_lines=counters["noise_lines"],
            overlong_lines=self._framer.overlong_dropped,
            command_resends=counters["command_resends"],
            reconnects=counters["reconnects"],
            device_resets=counters["device_resets"],
            round_trip_s=self._round_trip_s,
        )

    @property
    def hellos_sent(self) -> int:
        """HELLO messages sent so far (the handshake retries until the bootloader is done)."""
        with self._lock:
            return self._counters["hellos_sent"]


def _accel_g(accel_mg: tuple[int, int, int]) -> tuple[float, float, float]:
    x, y, z = accel_mg
    return (x / 1000, y / 1000, z / 1000)


def _flag_names(flags: int) -> tuple[str, ...]:
    return tuple(flag.name or "" for flag in DeviceFlag if flags & flag)


def _event_message(event: Event) -> str:
    chamber = f" (chamber {event.detail})" if event.detail else ""
    texts = {
        EventCode.BOOT: "device booted (reset)",
        EventCode.WDOG_VENT: "device vented: it heard nothing from the host within watchdog_s",
        EventCode.OVERP: "chamber vented: pressure above its limit",
        EventCode.ESTOP: "device e-stop: vented and latched",
        EventCode.DUR_EXPIRED: "device vented: command duration expired before the next one",
        EventCode.SENSOR_FAULT: "sensor implausible (stuck at 0 or 1023): vented; check wiring",
    }
    return texts[event.code] + chamber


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
