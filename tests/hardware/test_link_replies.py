"""A request's reply that comes late (rig.md §A.4.8): taken before the resend, while waiting, or
after the last attempt, never from another request or an earlier link epoch.

The firmware treats a resent CMD (same seq) as idempotent and re-ACKs it, so an ACK to any
attempt of a request answers the request. These tests drive `RigLink.request` against the
device model (`RigDevice`) behind a scripted port: the device answers every send at once on its
own clock, and the test says when each answer reaches the host. Where the race is between two
threads (a caller waiting with ``pump=False``, the I/O thread storing the reply), `IoThreadRace`
gives the I/O thread the lock at the worst moment, deterministically: right after the waiter's
deadline passed, before it resends. No test depends on how fast a thread gets the CPU.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable

import pytest

from hardware.device_model import RigDevice
from hardware.driver_log import DriverLog
from hardware.driver_types import RigConfig
from hardware.errors import CommandNotAcknowledgedError, StepInterruptedError
from hardware.link import RigLink
from hardware.link_facts import LinkFacts
from hardware.protocol import Ack, Action, Arm, Command, Message, Nak, Ref, Stop, encode
from hardware.serial_port import RigPort
from tests.hardware.conftest import FAST_CONFIG

CONFIG = dataclasses.replace(FAST_CONFIG, reply_timeout_s=0.05, command_attempts=3)
INFLATE = (Action.INFLATE,) * 3
DEVICE_STEP_S = 0.001  # the device clock advances this much per message it receives


class HeldRepliesPort(RigPort):
    """The port to a configured, armed `RigDevice` whose replies the test lets through.

    Every send reaches the device at once; its ACK/NAK is held until `release(n)` for that
    (1-based) send number, then the next `read` returns it. `on_send(n)` runs after send `n`.
    """

    def __init__(self, config: RigConfig) -> None:
        super().__init__(config.baudrate, config.read_timeout_s)
        self.device = RigDevice(n_chambers=config.n_chambers)
        self._device_s = 0.0
        self.device.boot(self._device_s)
        for setup in (config.configure_message(), Arm()):
            self._deliver_to_device(setup)
        self.sent: list[Message] = []
        self.held: list[bytes] = []
        self.on_send: Callable[[int], None] = lambda number: None
        self._readable = bytearray()
        self._arrived = threading.Event()

    @property
    def is_open(self) -> bool:
        return True

    def send(self, message: Message) -> None:
        self.sent.append(message)
        self.held.append(self._deliver_to_device(message))
        self.on_send(len(self.sent))

    def release(self, send_number: int) -> None:
        """The device's answer to send `send_number` reaches the host now."""
        self._readable += self.held[send_number - 1]
        self._arrived.set()

    def read(self) -> bytes:
        if not self._readable:  # like pyserial: wait up to the read timeout for bytes
            self._arrived.wait(CONFIG.read_timeout_s)
        self._arrived.clear()
        data = bytes(self._readable)
        self._readable.clear()
        return data

    def _deliver_to_device(self, message: Message) -> bytes:
        self._device_s += DEVICE_STEP_S
        replies = self.device.receive(message, self._device_s)
        return b"".join(encode(reply) for reply in replies if isinstance(reply, Ack | Nak))


class IoThreadRace(threading.Condition):
    """The driver's lock, with the I/O thread winning it at the worst moment.

    Once a wait has timed out and `now()` holds, the next release of the lock runs `io_thread`
    before anyone else takes the lock again: as if the I/O thread, blocked on the lock with a
    reply just read, got it the instant the waiter let go after its deadline.
    """

    def __init__(self) -> None:
        super().__init__()
        self.io_thread: Callable[[], None] | None = None
        self.now: Callable[[], bool] = lambda: True
        self._timed_out = False

    def wait(self, timeout: float | None = None) -> bool:
        notified = super().wait(timeout)
        self._timed_out |= not notified
        return notified

    def __exit__(self, *exc_info: object) -> None:
        super().__exit__(*exc_info)
        if self._timed_out and self.io_thread is not None and self.now():
            io_thread, self.io_thread = self.io_thread, None
            io_thread()


@dataclasses.dataclass
class Link:
    link: RigLink
    port: HeldRepliesPort
    lock: IoThreadRace
    facts: LinkFacts

    def commands_sent(self) -> int:
        return sum(isinstance(message, Command) for message in self.port.sent)

    def stops_sent(self) -> int:
        return sum(isinstance(message, Stop) for message in self.port.sent)


@pytest.fixture
def rig_link() -> Link:
    lock = IoThreadRace()
    port = HeldRepliesPort(CONFIG)
    facts = LinkFacts(port_path="held-replies")
    log = DriverLog(lock, CONFIG.history_samples)
    link = RigLink(CONFIG, lock, port, facts, log, threading.Event())
    return Link(link, port, lock, facts)


def command(seq: int) -> Command:
    return Command(seq, INFLATE, 2500)


def test_a_reply_after_the_deadline_but_before_the_resend_is_taken(rig_link: Link) -> None:
    """The waiter's deadline passes, then the I/O thread stores the ACK before the resend: it
    answers the request (no resend, no give-up, no STOP)."""
    rig_link.lock.now = lambda: len(rig_link.port.sent) == 1  # after the first deadline
    rig_link.lock.io_thread = lambda: (rig_link.port.release(1), rig_link.link.pump())
    reply = rig_link.link.request(command(7), Ref.CMD, 7, 0, pump=False)
    assert reply == Ack(Ref.CMD, 7)
    assert rig_link.commands_sent() == 1
    assert rig_link.stops_sent() == 0
    assert not rig_link.facts.estop_latched
    assert rig_link.port.device.commands_applied == 1


def test_a_reply_to_the_last_attempt_after_its_deadline_is_taken(rig_link: Link) -> None:
    """The ACK to the last resend is stored just after the last deadline: still no give-up."""
    last = CONFIG.command_attempts
    rig_link.lock.now = lambda: len(rig_link.port.sent) == last  # after the last deadline
    rig_link.lock.io_thread = lambda: (rig_link.port.release(last), rig_link.link.pump())
    reply = rig_link.link.request(command(8), Ref.CMD, 8, 0, pump=False)
    assert reply == Ack(Ref.CMD, 8)
    assert rig_link.commands_sent() == last
    assert rig_link.stops_sent() == 0
    assert not rig_link.facts.estop_latched
    # the device applied the command once and re-ACKed the resends (rig.md §A.4.8)
    assert rig_link.port.device.commands_applied == 1


@pytest.mark.parametrize("pump", [False, True])
def test_a_late_reply_to_the_first_send_is_taken_while_waiting_after_the_resend(
    rig_link: Link, pump: bool
) -> None:
    """The device's answer to the first send comes only after the resend: that answers it."""
    port = rig_link.port

    def on_send(number: int) -> None:
        if number == 2:
            port.release(1)  # and the answer to the resend is lost
            if not pump:  # the I/O thread reads it (with pump=True the caller itself does)
                rig_link.link.pump()

    port.on_send = on_send
    reply = rig_link.link.request(command(9), Ref.CMD, 9, 0, pump=pump)
    assert reply == Ack(Ref.CMD, 9)
    assert rig_link.commands_sent() == 2
    assert rig_link.stops_sent() == 0
    assert rig_link.facts.counters.command_resends == 1


def test_a_reply_after_a_recovery_is_not_taken_and_nothing_is_resent(rig_link: Link) -> None:
    """A recovery (new link epoch) right after the deadline: the late ACK answers a command of
    the old link, which the recovery vented, so the request is interrupted, and not resent into
    the new link."""

    def recovery_then_reply() -> None:
        with rig_link.lock:
            rig_link.facts.link_epoch += 1  # what RigLink.recover does first
        rig_link.port.release(1)
        rig_link.link.pump()

    rig_link.lock.now = lambda: len(rig_link.port.sent) == 1
    rig_link.lock.io_thread = recovery_then_reply
    with pytest.raises(StepInterruptedError):
        rig_link.link.request(command(10), Ref.CMD, 10, 0, pump=False)
    assert rig_link.commands_sent() == 1


@pytest.mark.parametrize("pump", [False, True])
def test_a_reply_left_from_an_earlier_request_does_not_answer_a_new_one(
    rig_link: Link, pump: bool
) -> None:
    """An ACK,ARM that came before this ARM was sent answers an earlier ARM, not this one."""
    port = rig_link.port
    port.send(Arm())  # an earlier request, answered after it gave up
    port.release(1)
    rig_link.link.pump()
    port.held.clear()
    port.sent.clear()
    port.on_send = lambda number: port.held.__setitem__(number - 1, b"")  # the device is mute
    with pytest.raises(CommandNotAcknowledgedError):
        rig_link.link.request(Arm(), Ref.ARM, 0, 0, pump=pump)
    assert port.sent == [Arm()] * CONFIG.command_attempts


def test_a_late_reply_to_another_command_does_not_answer_this_one(rig_link: Link) -> None:
    """Replies are matched by (ref, seq): CMD 11's ACK, stored late, is no answer to CMD 12."""
    port = rig_link.port
    port.send(command(11))  # the device answers it, late: when CMD 12's first deadline passed
    rig_link.lock.now = lambda: len(port.sent) == 2
    rig_link.lock.io_thread = lambda: (port.release(1), rig_link.link.pump())
    port.on_send = lambda number: port.held.__setitem__(number - 1, b"")  # then it is mute
    with pytest.raises(CommandNotAcknowledgedError, match="STOP"):
        rig_link.link.request(command(12), Ref.CMD, 12, 0, pump=False)
    assert port.sent[1:] == [command(12)] * CONFIG.command_attempts + [Stop()]
    assert rig_link.facts.estop_latched
