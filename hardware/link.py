"""The rig link's state machine: handshake, heartbeat, STOP re-send, requests, recovery.

`RigLink` runs the protocol's liveness rules over a `RigPort` for the driver's I/O thread:

* handshake: HELLO every `hello_interval_s` until a HI with the same nonce (an Uno resets when
  the port opens and stays in its bootloader for 1–2 s), version and firmware check, CFG, then
  the device's first sample (the link is READY only with the device's e-stop state known);
* heartbeat PING every `heartbeat_s` (the device vents after `watchdog_s` of host silence);
* while the host e-stop is latched, STOP every `reply_timeout_s` until a sample shows the
  device's e-stop flag;
* requests (CFG, ARM, CMD) resent with the same seq until acknowledged (a late reply to an
  earlier attempt counts: the device re-ACKs a resend); a CMD never acknowledged latches the
  host e-stop and sends STOP;
* recovery: a re-handshake on the same port, or after a serial error close, back off, find the
  device again (`locate`) and reopen. Every recovery increments `link_epoch` and leaves the
  device disarmed (HELLO vents it); one that cannot succeed latches and fails the link.

What the device sends is handled by its `LinkReceiver`. All shared state is in `LinkFacts` and
`DriverLog`, read and written under the driver's lock; the bookkeeping kept here (nonce, ping and
STOP timing) is the I/O thread's own, except where noted.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable

from hardware.driver_log import DriverLog
from hardware.driver_types import HostEvent, LinkState, RigConfig
from hardware.errors import (
    CommandNotAcknowledgedError,
    FirmwareMismatchError,
    HandshakeError,
    RigConfigError,
    RigDisconnectedError,
    RigError,
    StepInterruptedError,
)
from hardware.link_facts import LinkFacts
from hardware.link_receiver import LinkReceiver, ReplyKey
from hardware.protocol import (
    PROTOCOL_VERSION,
    Ack,
    Command,
    DeviceFlag,
    Hello,
    Hi,
    Message,
    Nak,
    Ping,
    Ref,
    Stop,
)
from hardware.serial_port import RigPort, SerialErrors


class RigLink:
    """The link to one rig over `port`, on the driver's `lock`, `facts` and `log`.

    `closing` is set by the driver to end every wait here. `locate`, if given, is asked for the
    device's current path before every reopen (the node may come back under a new name).
    """

    def __init__(
        self,
        config: RigConfig,
        lock: threading.Condition,
        port: RigPort,
        facts: LinkFacts,
        log: DriverLog,
        closing: threading.Event,
        locate: Callable[[], str | None] | None = None,
    ) -> None:
        self._config = config
        self._lock = lock
        self._port = port
        self._facts = facts
        self._log = log
        self._closing = closing
        self._locate = locate
        self._receiver = LinkReceiver(config, facts, log)
        self._nonce = 0
        self._ping_seq = 0
        self._next_ping_s = 0.0
        # written by estop() from any thread, so read and written under the lock
        self._next_stop_s = 0.0
        self._stop_sent_s = 0.0

    # -- opening and handshake (I/O thread) ------------------------------------------------

    def open(self, path: str) -> None:
        """Open the port at `path` (raises `RigDisconnectedError`); the link shows that path."""
        self._port.open(path)
        with self._lock:
            self._facts.port_path = path

    def handshake(self) -> None:
        """HELLO until a matching HI, check it, CFG, then wait for the first sample."""
        # no input flush here: opening the port flushed it, and on a re-handshake the bytes
        # waiting may be the device's events (EV WDOG_VENT after a stall) that must be seen
        with self._lock:
            bytes_before = self._facts.counters.bytes_received
            self._nonce = (self._nonce + 1) & 0xFFFF
            nonce = self._nonce
        hi = self._await_hi(nonce, bytes_before)
        self._check_identity(hi)
        with self._lock:
            samples_before = self._log.sample_total  # the device streams only after CFG
        # the handshake runs in the I/O thread: nobody else reads, so it pumps for the reply
        reply = self.request(self._config.configure_message(), Ref.CFG, 0, None, pump=True)
        if isinstance(reply, Nak):
            raise RigConfigError(
                f"device refused CFG ({reply.code}): lower chamber_max_pressure_kpa or check "
                "the number of chambers"
            )
        with self._lock:
            self._receiver.restart_locked(time.monotonic())
        self._await_first_sample(samples_before)

    def _await_first_sample(self, samples_before: int) -> None:
        """Pump until the device's first sample after CFG. The link is READY only then: the
        device keeps its e-stop latch across hosts (and its ARM would clear it), and that
        sample's flags are what the host latch mirrors, so status() and arm() see it at once."""
        deadline_s = time.monotonic() + self._config.handshake_timeout_s
        while not self._closing.is_set() and time.monotonic() < deadline_s:
            try:
                self.pump()
            except SerialErrors as error:
                raise RigDisconnectedError(f"port failed during the handshake: {error}") from error
            with self._lock:
                if self._log.sample_total > samples_before:
                    return
        raise HandshakeError(
            f"the device answered CFG but sent no sample within {self._config.handshake_timeout_s}"
            " s: check the firmware's streaming"
        )

    def _await_hi(self, nonce: int, bytes_before: int) -> Hi:
        config = self._config
        deadline_s = time.monotonic() + config.handshake_timeout_s
        next_hello_s = 0.0
        while not self._closing.is_set():
            now_s = time.monotonic()
            if now_s >= deadline_s:
                break
            if now_s >= next_hello_s:
                self._port.send(Hello(PROTOCOL_VERSION, nonce))
                next_hello_s = now_s + config.hello_interval_s
                with self._lock:
                    self._facts.counters.hellos_sent += 1
            try:
                self.pump()
            except SerialErrors as error:
                raise RigDisconnectedError(f"port failed during the handshake: {error}") from error
            with self._lock:
                hi = self._receiver.take_hi_locked(nonce)
            if hi is not None:
                return hi
        with self._lock:
            foreign = self._facts.counters.bytes_received - bytes_before
        # port_path is only written by this (the I/O) thread, so it is read here without the lock
        path = self._facts.port_path
        if foreign:
            raise HandshakeError(
                f"no HI from {path} within {config.handshake_timeout_s} s, but "
                f"{foreign} bytes of other traffic: another sketch (e.g. Firmata) may be flashed; "
                "flash hardware/firmware/voxplore_rig"
            )
        raise HandshakeError(
            f"{path} stayed silent for {config.handshake_timeout_s} s: check "
            "the port name, the cable and that the board runs hardware/firmware/voxplore_rig"
        )

    def _check_identity(self, hi: Hi) -> None:
        config = self._config
        if hi.protocol_version != PROTOCOL_VERSION or hi.firmware_name != config.firmware_name:
            raise FirmwareMismatchError(
                f"device runs {hi.firmware_name} (protocol v{hi.protocol_version}); this driver "
                f"needs {config.firmware_name} protocol v{PROTOCOL_VERSION}: flash "
                "hardware/firmware/voxplore_rig onto the board"
            )
        if hi.n_chambers != config.n_chambers:
            raise FirmwareMismatchError(
                f"device has {hi.n_chambers} chambers, the configuration "
                f"{config.n_chambers}: set chamber_max_pressure_kpa with one limit per chamber"
            )
        with self._lock:
            facts = self._facts
            if facts.boot_id is not None and hi.boot_id != facts.boot_id:
                facts.counters.device_resets += 1
                self._log_host_event_locked(
                    HostEvent.DEVICE_RESET, 0, f"boot id {facts.boot_id} -> {hi.boot_id}"
                )
            facts.boot_id = hi.boot_id
            facts.hi = hi

    # -- serving (I/O thread) --------------------------------------------------------------

    def pump(self) -> None:
        """Read what is there (waiting at most `read_timeout_s`) and dispatch complete lines.

        Raises `RigDisconnectedError` if the port is closed, and pyserial's `SerialErrors`.
        """
        data = self._port.read()
        if not data:
            return
        now_s = time.monotonic()
        lines = self._port.framer.feed(data)
        with self._lock:
            self._facts.counters.bytes_received += len(data)
            for line in lines:
                self._receiver.on_line_locked(line, now_s)
            self._lock.notify_all()

    def heartbeat(self, now_s: float) -> None:
        """PING if `heartbeat_s` has passed since the last one."""
        if now_s < self._next_ping_s:
            return
        self._next_ping_s = now_s + self._config.heartbeat_s
        with self._lock:
            self._ping_seq = (self._ping_seq + 1) & 0xFFFF
            seq = self._ping_seq
            self._receiver.expect_pong_locked(seq, now_s)
        self._port.send(Ping(seq))

    def resend_stop(self, now_s: float) -> None:
        """Re-send STOP while the host latch is set and no sample since the last STOP shows it."""
        with self._lock:
            facts = self._facts
            latest = self._log.latest_sample_locked()
            confirmed = (
                latest is not None
                and latest.host_time_s > self._stop_sent_s
                and latest.sample.flags & DeviceFlag.ESTOP
            )
            due = (
                facts.estop_latched
                and not facts.clearing_estop
                and not confirmed
                and now_s >= self._next_stop_s
            )
        if due:
            self._send_stop()

    def link_problem(self, now_s: float) -> HostEvent | None:
        """Why the link needs recovery now (device reset, silence, error rate), or None."""
        with self._lock:
            return self._receiver.link_problem_locked(now_s)

    # -- e-stop (any thread) ---------------------------------------------------------------

    def estop(self) -> None:
        """Latch the host e-stop, send STOP now and have `resend_stop` repeat it (never blocks)."""
        with self._lock:
            self._facts.latch("e-stop requested by the host")
            self._log_host_event_locked(HostEvent.ESTOP_REQUESTED, 0, "e-stop requested")
            self._next_stop_s = 0.0
        # if this fails, the I/O thread re-sends it once the link is back; the device vents anyway
        with contextlib.suppress(RigError):
            self._send_stop()

    def _send_stop(self) -> None:
        now_s = time.monotonic()
        with self._lock:
            self._stop_sent_s = now_s
            self._next_stop_s = now_s + self._config.reply_timeout_s
        self._port.send(Stop())

    # -- requests (any thread) -------------------------------------------------------------

    def request(
        self, message: Message, ref: Ref, seq: int, epoch: int | None, *, pump: bool
    ) -> Ack | Nak:
        """Send, wait `reply_timeout_s` for the ACK/NAK, resend the same message; give up.

        `epoch` is the link epoch the request belongs to: a recovery meanwhile raises
        `StepInterruptedError` (None: never), and nothing is resent into the new link. `pump`
        says the caller is the I/O thread, which must read the reply itself; other threads wait
        for the I/O thread to read it.
        """
        key = (ref, seq)
        with self._lock:
            self._check_epoch_locked(epoch)
            self._receiver.await_reply_locked(key)
        try:
            reply = self._send_until_answered(message, key, epoch, pump)
        finally:
            with self._lock:
                self._receiver.end_await_locked(key)
        if reply is not None:
            return reply
        attempts = self._config.command_attempts
        text = f"{message.TYPE} seq {seq} unacknowledged after {attempts} tries"
        if not isinstance(message, Command):
            raise CommandNotAcknowledgedError(f"{text}; check the link (status().frames_bad)")
        with self._lock:
            self._facts.latch(f"gave up: {text}")
            self._log_host_event_locked(HostEvent.GAVE_UP, seq, text)
        # if this fails, the per-command deadline and the watchdog vent the rig
        with contextlib.suppress(RigError):
            self._send_stop()
        raise CommandNotAcknowledgedError(
            f"{text}; the rig was sent STOP. Check the link (status().frames_bad), then "
            "arm(clear_estop=True)"
        )

    def _send_until_answered(
        self, message: Message, key: ReplyKey, epoch: int | None, pump: bool
    ) -> Ack | Nak | None:
        """Send `message` up to `command_attempts` times until a reply; None if none came.

        The device treats a resend (same seq) as idempotent and re-ACKs it, so a reply to any
        attempt answers them all: one that came after an attempt's deadline is taken before the
        resend (no resend then), during a later wait, or after the last attempt.
        """
        for attempt in range(self._config.command_attempts):
            if attempt:
                with self._lock:
                    reply = self._late_reply_locked(key, epoch)
                    if reply is not None:
                        return reply
                    self._facts.counters.command_resends += 1
            self._port.send(message)
            deadline_s = time.monotonic() + self._config.reply_timeout_s
            reply = self._await_reply(key, deadline_s, epoch, pump)
            if reply is not None:
                return reply
        with self._lock:
            return self._late_reply_locked(key, epoch)

    def _late_reply_locked(self, key: ReplyKey, epoch: int | None) -> Ack | Nak | None:
        """A reply stored after the last wait for it ended (the I/O thread got the lock first)."""
        self._check_epoch_locked(epoch)
        return self._receiver.take_reply_locked(key)

    def _await_reply(
        self, key: ReplyKey, deadline_s: float, epoch: int | None, pump: bool
    ) -> Ack | Nak | None:
        if pump:  # the I/O thread itself: no recovery can start meanwhile
            while time.monotonic() < deadline_s and not self._closing.is_set():
                try:
                    self.pump()
                except SerialErrors as error:
                    raise RigDisconnectedError(f"port failed: {error}") from error
                with self._lock:
                    reply = self._receiver.take_reply_locked(key)
                if reply is not None:
                    return reply
            return None
        with self._lock:
            while True:
                # the epoch first: a reply that came after a recovery answers the old link,
                # whose command the recovery's HELLO vented
                self._check_epoch_locked(epoch)
                reply = self._receiver.take_reply_locked(key)
                if reply is not None:
                    return reply
                remaining_s = deadline_s - time.monotonic()
                if remaining_s <= 0:
                    return None
                self._lock.wait(remaining_s)

    def _check_epoch_locked(self, epoch: int | None) -> None:
        """Raise `StepInterruptedError` if the link was re-established since `epoch`."""
        if epoch is not None and self._facts.link_epoch != epoch:
            raise StepInterruptedError(
                f"the link was re-established while waiting ({self._facts.last_fault}); "
                "call arm() (RigBody.reset()) before the next command",
                "INTERRUPTED",
            )

    # -- recovery (I/O thread) -------------------------------------------------------------

    def recover(self, reason: HostEvent) -> bool:
        """Re-handshake (same port) or reopen (after a serial error) with back-off.

        Returns True once the link is READY again, False if it failed or the driver is closing.
        """
        with self._lock:
            facts = self._facts
            facts.link_epoch += 1
            facts.armed = False
            facts.state = LinkState.RECONNECTING
            facts.counters.reconnects += 1
            self._log_host_event_locked(reason, 0, f"link recovery: {reason.value}")
            facts.last_fault = f"link recovery after {reason.value}"
        if reason is HostEvent.LINK_LOST:
            self._port.close()
        config = self._config
        delay_s = config.reconnect_initial_delay_s
        give_up_s = time.monotonic() + config.reconnect_timeout_s
        while not self._closing.is_set():
            try:
                if not self._port.is_open:
                    self.open(self._current_path())
                self.handshake()
            except FirmwareMismatchError as error:
                return self.fail(str(error))
            except (RigError, *SerialErrors) as error:  # a failed attempt: back off, retry
                self._port.close()
                if time.monotonic() + delay_s > give_up_s:
                    return self.fail(f"gave up reconnecting after {reason.value}: {error}")
                self._closing.wait(delay_s)
                delay_s = min(2 * delay_s, config.reconnect_max_delay_s)
                continue
            with self._lock:
                self._log_host_event_locked(HostEvent.RECONNECTED, 0, "link re-established")
            self.set_state(LinkState.READY)
            return True
        return False

    def fail(self, reason: str) -> bool:
        """Give up: close the port, latch the e-stop, log why and mark the link FAILED."""
        self._port.close()
        with self._lock:
            self._facts.latch(reason)
            self._log_host_event_locked(HostEvent.GAVE_UP, 0, reason)
            self._facts.state = LinkState.FAILED
            self._lock.notify_all()
        return False

    def set_state(self, state: LinkState) -> None:
        """Move the link to `state` and wake whoever waits for it."""
        with self._lock:
            self._facts.state = state
            self._lock.notify_all()

    def _current_path(self) -> str:
        """Where the device is now: `locate()` (it may come back under a new name) or the last."""
        found = self._locate() if self._locate is not None else None
        return found or self._facts.port_path

    def _log_host_event_locked(self, code: str, detail: int, text: str) -> None:
        self._log.add_event_locked(code, detail, "host", text, self._facts.link_epoch)
