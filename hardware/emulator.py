"""The rig emulator: a `RigDevice` served on a pseudo-terminal, with fault injection.

`EmulatedRig` runs the device model of `hardware.device_model` in a thread behind a pty, so the
driver opens a real serial device path, and injects link and device faults: garbled, split and
dropped bytes or lines, stalls, device reset (with a boot delay, like an Uno's bootloader), unplug
and replug (under a new device name), lost replies, a stuck sensor, and foreign firmware.

Run ``python -m hardware.emulator`` to start one and print its device path; its options, fault
injection included, are in `hardware.emulator_cli` (``--help``).
"""

from __future__ import annotations

import os
import pty
import select
import threading
import time
import tty
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hardware.device_model import FIRMWARE_VERSION, DeviceSnapshot, RigDevice, RigPhysics
from hardware.errors import FrameError
from hardware.protocol import (
    FIRMWARE_NAME,
    PROTOCOL_VERSION,
    DeviceMessage,
    LineFramer,
    Sample,
    decode,
    encode,
)


@dataclass
class LinkFaults:
    """Faults applied to the device's outgoing bytes (probabilities per line or byte)."""

    garble_line_probability: float = 0.0  # flip one byte of a line
    drop_sample_probability: float = 0.0  # lose a whole S line (counted in `samples_dropped`)
    drop_byte_probability: float = 0.0
    split_writes: bool = False  # write pending bytes in random small chunks
    drop_replies: Counter[str] = field(default_factory=Counter)  # TYPE -> how many to drop


FIRMATA_CHATTER = bytes([0xF9, 0x02, 0x05, 0xE0, 0x10, 0x03, 0xE1, 0x7F, 0x01])
_LOOP_WAIT_S = 0.002
_MAX_PENDING_BYTES = 8192  # beyond this the device's TX buffer overflows and bytes are lost


class EmulatedRig:
    """A `RigDevice` behind a pseudo-terminal, in its own thread, with fault injection.

    Use as a context manager, or `start()` / `stop()`. `port` is the device path to open;
    `locate()` returns it (or None while unplugged), the way a USB-id lookup would.
    All public methods are thread-safe.
    """

    def __init__(
        self,
        *,
        n_chambers: int = 3,
        physics: RigPhysics | None = None,
        seed: int = 0,
        boot_delay_s: float = 0.0,
        firmware_name: str = FIRMWARE_NAME,
        firmware_version: int = FIRMWARE_VERSION,
        protocol_version: int = PROTOCOL_VERSION,
        firmata: bool = False,
    ) -> None:
        self.device = RigDevice(
            n_chambers=n_chambers,
            physics=physics,
            seed=seed,
            firmware_name=firmware_name,
            firmware_version=firmware_version,
            protocol_version=protocol_version,
        )
        self.boot_delay_s = boot_delay_s
        self.firmata = firmata
        self.faults = LinkFaults()
        self.samples_dropped = 0
        self._rng = np.random.default_rng(seed + 1)
        self._lock = threading.Condition()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._master_fd: int | None = None
        self._slave_fd: int | None = None
        self._port: str | None = None
        self._framer = LineFramer()
        self._pending = bytearray()
        self._boot_at_s: float | None = None
        self._stall_until_s = 0.0
        self._next_chatter_s = 0.0

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> EmulatedRig:
        """Open the pty, power the device on (after `boot_delay_s`) and start serving."""
        with self._lock:
            self._plug_in()
        self._thread = threading.Thread(target=self._serve, name="rig-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the pty (idempotent)."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        with self._lock:
            self._close_pty()

    def __enter__(self) -> EmulatedRig:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    @property
    def port(self) -> str:
        """The current device path (changes on every replug)."""
        with self._lock:
            if self._port is None:
                raise RuntimeError("the emulated rig is unplugged; call replug()")
            return self._port

    def locate(self) -> str | None:
        """The device path if plugged in, else None (what a USB VID/PID lookup returns)."""
        with self._lock:
            return self._port

    # -- fault injection ---------------------------------------------------------------------

    def set_link_faults(self, **changes: Any) -> None:
        """Change `LinkFaults` fields, e.g. ``set_link_faults(garble_line_probability=0.1)``."""
        with self._lock:
            self.faults = replace(self.faults, **changes)

    def drop_replies(self, message_type: str, count: int = 1) -> None:
        """Lose the next `count` outgoing messages of `message_type` (e.g. "ACK")."""
        with self._lock:
            self.faults.drop_replies[message_type] += count

    def stall(self, duration_s: float) -> None:
        """Freeze the link both ways for `duration_s`; the device keeps running."""
        with self._lock:
            self._stall_until_s = time.monotonic() + duration_s

    def reset(self, boot_delay_s: float | None = None) -> None:
        """Reset the device (brown-out): vented, silent for the boot delay, then a new boot id."""
        with self._lock:
            now_s = time.monotonic()
            self.device.power_off(now_s)
            delay_s = self.boot_delay_s if boot_delay_s is None else boot_delay_s
            self._boot_at_s = now_s + delay_s

    def unplug(self) -> None:
        """Pull the USB cable: the host's port fails, the device loses power (vents)."""
        with self._lock:
            self.device.power_off(time.monotonic())
            self._boot_at_s = None
            self._close_pty()

    def replug(self) -> str:
        """Plug back in under a new device path; the device boots again. Returns the path."""
        with self._lock:
            self._plug_in()
            return self._port or ""

    def stick_pressure_sensor(self, chamber: int, adc: int | None) -> None:
        """Force chamber `chamber`'s (0-based) pressure ADC to `adc`, or release it with None."""
        with self._lock:
            if adc is None:
                self.device.stuck_pressure_adc.pop(chamber, None)
            else:
                self.device.stuck_pressure_adc[chamber] = adc

    # -- observation -------------------------------------------------------------------------

    def snapshot(self) -> DeviceSnapshot:
        """The device state now."""
        with self._lock:
            self.device.advance(time.monotonic())
            return self.device.snapshot()

    def wait_for(self, predicate: Callable[[DeviceSnapshot], bool], timeout_s: float) -> bool:
        """Wait until `predicate(snapshot)` holds (checked every loop), or the timeout passes."""
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while not predicate(self.device.snapshot()):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._lock.wait(remaining)
            return True

    # -- serving -----------------------------------------------------------------------------

    def _plug_in(self) -> None:
        self._close_pty()
        master_fd, slave_fd = pty.openpty()
        tty.setraw(slave_fd)  # no echo, no CR/LF translation
        os.set_blocking(master_fd, False)
        self._master_fd, self._slave_fd = master_fd, slave_fd
        self._port = os.ttyname(slave_fd)
        self._framer.reset()
        self._pending.clear()
        self._boot_at_s = time.monotonic() + self.boot_delay_s

    def _close_pty(self) -> None:
        for fd in (self._master_fd, self._slave_fd):
            if fd is not None:
                os.close(fd)
        self._master_fd = self._slave_fd = None
        self._port = None

    def _serve(self) -> None:
        while not self._stopping.is_set():
            master_fd = self._master_fd
            if master_fd is None:
                self._stopping.wait(_LOOP_WAIT_S)
                with self._lock:
                    self.device.advance(time.monotonic())
                    self._lock.notify_all()
                continue
            try:
                select.select([master_fd], [], [], _LOOP_WAIT_S)
            except (OSError, ValueError):
                continue  # unplugged between the check and the select
            with self._lock:
                if self._master_fd == master_fd:
                    self._serve_once(time.monotonic())
                self._lock.notify_all()

    def _serve_once(self, now_s: float) -> None:
        if self._boot_at_s is not None and now_s >= self._boot_at_s:
            self._boot_at_s = None
            self._queue_bytes(b"voxplore-rig booting\r\n")  # boot noise: not a frame
            self._queue(self.device.boot(now_s))
        stalled = now_s < self._stall_until_s
        if not stalled:
            self._handle_input(self._read_available(), now_s)
        self._queue(self.device.advance(now_s))
        if self.firmata and now_s >= self._next_chatter_s:
            self._next_chatter_s = now_s + 0.02
            self._pending += FIRMATA_CHATTER
        if not stalled:
            self._flush()

    def _read_available(self) -> bytes:
        try:
            return os.read(self._master_fd or -1, 4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            return b""  # EIO: no host has the port open

    def _handle_input(self, data: bytes, now_s: float) -> None:
        if not data or not self.device.powered or self.firmata:
            return
        for line in self._framer.feed(data):
            try:
                message = decode(line)
            except FrameError:
                self._queue(self.device.reject_frame(now_s))
                continue
            self._queue(self.device.receive(message, now_s))

    def _queue(self, messages: list[DeviceMessage]) -> None:
        for message in messages:
            if self.faults.drop_replies[message.TYPE] > 0:
                self.faults.drop_replies[message.TYPE] -= 1
                continue
            if isinstance(message, Sample) and self._chance(self.faults.drop_sample_probability):
                self.samples_dropped += 1
                continue
            line = bytearray(encode(message))
            if self._chance(self.faults.garble_line_probability):
                position = int(self._rng.integers(1, len(line) - 1))
                line[position] ^= 1 << int(self._rng.integers(0, 7))
            self._queue_bytes(bytes(line))

    def _queue_bytes(self, data: bytes) -> None:
        if self.faults.drop_byte_probability > 0:
            keep = self._rng.random(len(data)) >= self.faults.drop_byte_probability
            data = bytes(np.frombuffer(data, dtype=np.uint8)[keep])
        self._pending += data
        if len(self._pending) > _MAX_PENDING_BYTES:
            del self._pending[: len(self._pending) - _MAX_PENDING_BYTES]

    def _flush(self) -> None:
        if not self._pending or self._master_fd is None:
            return
        count = len(self._pending)
        if self.faults.split_writes:
            count = min(count, int(self._rng.integers(1, 48)))
        try:
            written = os.write(self._master_fd, bytes(self._pending[:count]))
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            written = count  # nobody reads the port: the bytes are lost, as on the wire
        del self._pending[:written]

    def _chance(self, probability: float) -> bool:
        return probability > 0 and bool(self._rng.random() < probability)


def main(argv: list[str] | None = None) -> int:
    """Serve an emulated rig on a pty until interrupted; print the device path first (the
    options, fault injection included, are `hardware.emulator_cli`'s)."""
    from hardware.emulator_cli import main as emulator_main

    return emulator_main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
