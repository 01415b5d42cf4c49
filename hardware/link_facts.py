"""What the rig driver knows about its link now: state, identity, arming, e-stop latch, counts.

These two records are the driver's shared mutable state besides its sample and event logs. The
API threads and the I/O thread both read and write them, so every access holds the driver's one
lock (a `threading.Condition`); they hold no lock of their own, so that one lock keeps the whole
state consistent (a status snapshot never mixes two moments).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hardware.driver_types import LinkState
from hardware.protocol import Hi


@dataclass
class LinkCounters:
    """Tallies of the link since the driver was built (never reset by a recovery)."""

    samples_lost: int = 0  # S sequence numbers skipped
    stream_gap_warnings: int = 0  # S lines more than three periods apart
    frames_bad: int = 0  # lines starting with '$' that failed to decode
    noise_lines: int = 0  # lines not starting with '$' (boot noise, debug prints)
    bytes_received: int = 0
    command_resends: int = 0
    reconnects: int = 0
    device_resets: int = 0  # a new boot id at a re-handshake
    hellos_sent: int = 0


@dataclass
class LinkFacts:
    """The link's state, the device's identity, arming and the host's e-stop latch.

    `link_epoch` counts recoveries: a step started in one epoch is interrupted by the next.
    `clearing_estop` is True while an ``arm(clear_estop=True)`` is in flight: its ACK clears the
    host latch at once (in the I/O thread, under the lock), and no STOP is re-sent meanwhile.
    """

    port_path: str
    state: LinkState = LinkState.DISCONNECTED
    hi: Hi | None = None
    boot_id: int | None = None
    link_epoch: int = 0
    armed: bool = False
    estop_latched: bool = False
    latched_reason: str | None = None
    clearing_estop: bool = False
    last_fault: str | None = None
    round_trip_s: float | None = None
    counters: LinkCounters = field(default_factory=LinkCounters)

    def latch(self, reason: str) -> None:
        """Latch the host e-stop and disarm; the first reason is kept until the latch clears."""
        if not self.estop_latched:
            self.latched_reason = reason
        self.estop_latched = True
        self.armed = False
        self.last_fault = reason

    def clear_latch(self) -> None:
        """The device acknowledged ARM: its latch is clear, so is the host's."""
        self.estop_latched = False
        self.latched_reason = None
