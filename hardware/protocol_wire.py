"""The rig protocol's wire format: CRC-checked ASCII lines, strict encode and decode, framing.

One message per line, ``$<TYPE>,<f1>,...,<fn>*<CRC>\\n``: CRC is four upper-case hex digits of
CRC-16/CCITT-FALSE over the bytes strictly between ``$`` and ``*``. At most `MAX_LINE_BYTES`
bytes per line including the newline. `decode` says why a line is invalid with a `FrameError`;
`LineFramer` cuts a byte stream into lines.
"""

from __future__ import annotations

import binascii
import re

from hardware.errors import FrameError, FrameReject
from hardware.protocol_messages import MESSAGE_TYPES, Message

MAX_LINE_BYTES = 120

_BODY_CHARS = re.compile(r"[A-Z][A-Za-z0-9_.,-]*\Z")


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection); check value 0x29B1."""
    return binascii.crc_hqx(data, 0xFFFF)


def encode(message: Message) -> bytes:
    """The wire line of `message`, newline included."""
    body = ",".join([message.TYPE, *message.to_fields()]).encode("ascii")
    line = b"$%s*%04X\n" % (body, crc16_ccitt_false(body))
    if len(line) > MAX_LINE_BYTES:
        raise ValueError(f"{message.TYPE} line is {len(line)} bytes, limit {MAX_LINE_BYTES}")
    return line


def decode(line: bytes) -> Message:
    """Parse one line (with or without its newline); raise `FrameError` saying why it is invalid."""
    if len(line) > MAX_LINE_BYTES:
        raise FrameError(FrameReject.OVERLONG, f"{len(line)} bytes, limit {MAX_LINE_BYTES}")
    line = line.removesuffix(b"\n").removesuffix(b"\r")
    if not line.startswith(b"$"):
        raise FrameError(FrameReject.NOT_FRAME, f"line does not start with '$': {line[:20]!r}")
    try:
        text = line.decode("ascii")
    except UnicodeDecodeError as error:
        raise FrameError(FrameReject.MALFORMED, "non-ASCII byte") from error
    if len(text) < 7 or text[-5] != "*":
        raise FrameError(FrameReject.MALFORMED, "missing '*XXXX' CRC trailer")
    body, crc_text = text[1:-5], text[-4:]
    if not re.fullmatch(r"[0-9A-F]{4}", crc_text) or not _BODY_CHARS.match(body):
        raise FrameError(FrameReject.MALFORMED, f"bad characters in {text!r}")
    if int(crc_text, 16) != crc16_ccitt_false(body.encode("ascii")):
        raise FrameError(FrameReject.BAD_CRC, f"CRC {crc_text} does not match {text!r}")
    type_name, *fields = body.split(",")
    message_type = MESSAGE_TYPES.get(type_name)
    if message_type is None:
        raise FrameError(FrameReject.UNKNOWN_TYPE, f"unknown message type {type_name!r}")
    try:
        return message_type.from_fields(fields)
    except ValueError as error:
        if isinstance(error, FrameError):
            raise
        raise FrameError(FrameReject.FIELD_VALUE, f"{type_name}: {error}") from error


class LineFramer:
    """Splits a byte stream into complete lines; drops lines longer than `MAX_LINE_BYTES`.

    `feed` returns every complete line (newline stripped). Bytes after an overlong run are
    discarded up to the next newline, because the rest of that line cannot be trusted either.
    """

    def __init__(self, max_line_bytes: int = MAX_LINE_BYTES) -> None:
        self.max_line_bytes = max_line_bytes
        self.overlong_dropped = 0
        self._buffer = bytearray()
        self._discarding = False

    def feed(self, data: bytes) -> list[bytes]:
        """Append `data`; return the lines it completed."""
        lines = []
        *complete, tail = data.split(b"\n")
        for chunk in complete:
            self._append(chunk)
            if not self._discarding:
                lines.append(bytes(self._buffer))
            self.reset()
        self._append(tail)
        return lines

    def reset(self) -> None:
        """Forget any partial line (after reopening the port)."""
        self._buffer.clear()
        self._discarding = False

    def _append(self, chunk: bytes) -> None:
        if self._discarding:
            return
        self._buffer += chunk
        if len(self._buffer) >= self.max_line_bytes:  # the newline would make it overlong
            self.overlong_dropped += 1
            self._buffer.clear()
            self._discarding = True
