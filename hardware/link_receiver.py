"""What the device sends, line by line: decode, route, log, mirror its e-stop, watch link health.

`LinkReceiver` is fed every complete line the I/O thread reads, with the driver's lock held
(every method here ends in ``_locked``). It counts bad frames and noise, appends samples and
device events to the `DriverLog`, keeps ACK/NAK replies, HI answers and PONG round trips for
whoever waits on them, and mirrors the device's e-stop into the host latch. From what it saw it
judges whether the link needs recovery (`link_problem_locked`).
"""

from __future__ import annotations

from collections import Counter, deque

from hardware.driver_log import DriverLog
from hardware.driver_types import HostEvent, ReceivedSample, RigConfig
from hardware.errors import FrameError, FrameReject
from hardware.link_facts import LinkFacts
from hardware.protocol import (
    Ack,
    DeviceFlag,
    Event,
    EventCode,
    Hi,
    Message,
    Nak,
    Pong,
    Ref,
    Sample,
    decode,
)

ReplyKey = tuple[Ref, int]
"""Which request a reply answers: its `Ref` and the CMD's seq (0 for the others)."""


class LinkReceiver:
    """The receiving side of the link, on the driver's `facts` and `log` (under its lock)."""

    def __init__(self, config: RigConfig, facts: LinkFacts, log: DriverLog) -> None:
        self._config = config
        self._facts = facts
        self._log = log
        self._replies: dict[ReplyKey, Ack | Nak] = {}
        self._awaited: Counter[ReplyKey] = Counter()  # requests in flight, per key
        self._pending_hi: dict[int, Hi] = {}
        self._ping_sent_s: dict[int, float] = {}
        self._last_seq: int | None = None
        self._last_device_ms: int | None = None
        self._last_frame_s = 0.0
        self._reset_suspected = False
        self._frame_window: deque[tuple[float, bool]] = deque()  # (receive time, decoded)

    # -- what waiters take -----------------------------------------------------------------

    def await_reply_locked(self, key: ReplyKey) -> None:
        """A request for `key` is about to be sent: keep its replies until `end_await_locked`.

        Replies to a key nobody awaits are not kept, so one that comes after its request ended
        (a re-ACK of a resend, an answer after the give-up) never answers a later request.
        """
        self._awaited[key] += 1

    def end_await_locked(self, key: ReplyKey) -> None:
        """The request for `key` is over (answered, given up or interrupted)."""
        self._awaited[key] -= 1
        if self._awaited[key] <= 0:
            del self._awaited[key]
            self._replies.pop(key, None)

    def take_reply_locked(self, key: ReplyKey) -> Ack | Nak | None:
        """The reply to `key` if it arrived since `await_reply_locked` (removed: taken once)."""
        return self._replies.pop(key, None)

    def take_hi_locked(self, nonce: int) -> Hi | None:
        """The HI answering the HELLO with `nonce`, if it arrived."""
        return self._pending_hi.pop(nonce, None)

    def expect_pong_locked(self, seq: int, sent_s: float) -> None:
        """A PING `seq` was sent at `sent_s`: its PONG gives the round trip (older ones don't)."""
        self._ping_sent_s = {seq: sent_s}

    # -- link health -----------------------------------------------------------------------

    def restart_locked(self, now_s: float) -> None:
        """A new session was configured: forget the last one's sequence, clock and error rate."""
        self._last_seq = self._last_device_ms = None
        self._reset_suspected = False
        self._frame_window.clear()
        self._last_frame_s = now_s

    def link_problem_locked(self, now_s: float) -> HostEvent | None:
        """Why the link needs recovery (device reset, silence, error rate), or None."""
        if self._reset_suspected:
            return HostEvent.DEVICE_RESET
        config = self._config
        if now_s - self._last_frame_s > config.silence_timeout_s:
            return HostEvent.DEVICE_SILENT
        window = self._frame_window
        while window and window[0][0] < now_s - config.error_window_s:
            window.popleft()
        total = len(window)
        bad = sum(1 for _, ok in window if not ok)
        if total >= config.error_min_frames and bad > config.error_rate_limit * total:
            return HostEvent.ERROR_RATE
        return None

    # -- dispatch --------------------------------------------------------------------------

    def on_line_locked(self, line: bytes, now_s: float) -> None:
        """Decode one complete line received at `now_s` and act on it."""
        counters = self._facts.counters
        try:
            message = decode(line)
        except FrameError as error:
            if error.reason is FrameReject.NOT_FRAME:
                counters.noise_lines += 1
            else:
                counters.frames_bad += 1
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
                self._on_device_event(message)
            case Ack() | Nak():
                key = (message.ref, message.seq)
                if key in self._awaited:
                    self._replies[key] = message
                if (
                    isinstance(message, Ack)
                    and message.ref is Ref.ARM
                    and self._facts.clearing_estop
                ):
                    # The device has cleared its latch: so does the host, before any later
                    # sample or STOP re-send is looked at.
                    self._facts.clear_latch()
            case Hi():
                self._pending_hi[message.nonce] = message
            case Pong(seq=seq) if seq in self._ping_sent_s:
                self._facts.round_trip_s = now_s - self._ping_sent_s.pop(seq)
            case _:
                self._facts.counters.frames_bad += 1  # a host message coming back: echo?

    def _on_sample(self, sample: Sample, now_s: float) -> None:
        facts, counters = self._facts, self._facts.counters
        if self._last_device_ms is not None and sample.device_time_ms + 1000 < self._last_device_ms:
            self._reset_suspected = True  # the device clock jumped back: it rebooted
        elif self._last_seq is not None:
            counters.samples_lost += (sample.seq - self._last_seq - 1) & 0xFFFF
        latest = self._log.latest_sample_locked()
        if latest is not None and now_s - latest.host_time_s > 3 / self._config.stream_rate_hz:
            counters.stream_gap_warnings += 1
        self._last_seq, self._last_device_ms = sample.seq, sample.device_time_ms
        self._log.add_sample_locked(
            ReceivedSample(sample, now_s, facts.boot_id or 0, facts.link_epoch)
        )
        if sample.flags & DeviceFlag.ESTOP and not (facts.estop_latched or facts.clearing_estop):
            # The device is latched, perhaps since before we connected (another host, the
            # button): mirror it, or our next arm() would silently clear it.
            facts.latch("the device reports its e-stop latched")

    def _on_device_event(self, event: Event) -> None:
        text = device_event_text(event)
        self._log.add_event_locked(event.code, event.detail, "device", text, self._facts.link_epoch)
        if event.code is EventCode.BOOT:
            self._reset_suspected = True
        elif event.code is EventCode.ESTOP:
            self._facts.latch("the device reported an e-stop")
        if event.code is not EventCode.BOOT:
            self._facts.last_fault = text


def device_event_text(event: Event) -> str:
    """What a device event means, for the event log and `RigStatus.last_fault`."""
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
