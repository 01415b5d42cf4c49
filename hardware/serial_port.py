"""The serial port the rig driver owns: opened exclusively, written a whole line at a time.

`RigPort` holds at most one open `serial.Serial` and the `LineFramer` of its byte stream. Any
thread may `send` (callers' commands, the I/O thread's pings and STOPs); only the I/O thread reads
and opens or closes. The port object is swapped under the write lock, so a writer sees either the
old port, the new one or none, never a half-closed one.
"""

from __future__ import annotations

import contextlib
import threading

import serial

from hardware.errors import RigDisconnectedError
from hardware.protocol import LineFramer, Message, encode

# what pyserial raises when the port is gone (unplugged) or cannot be used
SerialErrors = (serial.SerialException, OSError)
WRITE_TIMEOUT_S = 1.0


class RigPort:
    """The rig's serial port, closed until `open`; reopened (maybe under a new path) on recovery."""

    def __init__(self, baudrate: int, read_timeout_s: float) -> None:
        self._baudrate = baudrate
        self._read_timeout_s = read_timeout_s
        self._write_lock = threading.Lock()
        self._serial: serial.Serial | None = None
        self.framer = LineFramer()

    @property
    def is_open(self) -> bool:
        """Whether a port is open (it may still have failed underneath: reads and writes say so)."""
        return self._serial is not None

    def open(self, path: str) -> None:
        """Open `path`; raise `RigDisconnectedError` saying what to check if it cannot be."""
        try:
            port = serial.Serial(
                port=path,
                baudrate=self._baudrate,
                timeout=self._read_timeout_s,
                write_timeout=WRITE_TIMEOUT_S,
                exclusive=True,  # flock: a second process must not steal our bytes
            )
        except SerialErrors as error:
            raise RigDisconnectedError(
                f"cannot open {path}: {error}; check the cable, the port name, that no other "
                "program holds it, and that you may use it (dialout group)"
            ) from error
        self.framer.reset()
        with self._write_lock:
            self._serial = port

    def close(self) -> None:
        """Close the port if open (idempotent; a port already gone is fine)."""
        with self._write_lock:
            port, self._serial = self._serial, None
        if port is not None:
            with contextlib.suppress(*SerialErrors):  # already gone (unplugged)
                port.close()

    def send(self, message: Message) -> None:
        """Write one encoded line; raise `RigDisconnectedError` if closed or the write fails."""
        data = encode(message)
        with self._write_lock:
            port = self._serial
            if port is None:
                raise RigDisconnectedError("the rig is not connected; call connect()")
            try:
                port.write(data)
            except SerialErrors as error:
                raise RigDisconnectedError(f"writing to the rig failed: {error}") from error

    def read(self) -> bytes:
        """What has arrived, waiting at most the read timeout (maybe nothing).

        Raises `RigDisconnectedError` if closed, and lets pyserial's errors (`SerialErrors`) through
        so the I/O thread can tell a lost port from a closed one.
        """
        port = self._serial
        if port is None:
            raise RigDisconnectedError("port closed")
        return port.read(max(1, port.in_waiting))
