"""Protocol: CRC against its check value and an independent bitwise CRC, round trips, rejections."""

from __future__ import annotations

import contextlib
import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hardware.errors import FrameError, FrameReject
from hardware.protocol import (
    MAX_LINE_BYTES,
    Ack,
    Action,
    Arm,
    Command,
    Configure,
    Event,
    EventCode,
    Hello,
    Hi,
    LineFramer,
    Nak,
    NakCode,
    Ping,
    Pong,
    Ref,
    Sample,
    Stop,
    actions_from_valve_bits,
    crc16_ccitt_false,
    decode,
    encode,
    valve_bits,
)


def reference_crc(data: bytes) -> int:
    """CRC-16/CCITT-FALSE bit by bit, straight from its definition (poly 0x1021, init 0xFFFF)."""
    register = 0xFFFF
    for byte in data:
        for bit in range(7, -1, -1):
            feedback = ((register >> 15) & 1) ^ ((byte >> bit) & 1)
            register = (register << 1) & 0xFFFF
            if feedback:
                register ^= 0x1021
    return register


def frame(body: str) -> bytes:
    """A line with a correct CRC around an arbitrary body (to test field validation)."""
    return b"$%s*%04X\n" % (body.encode(), reference_crc(body.encode()))


EXAMPLES = [
    Hello(1, 4242),
    Configure(100, 300, (350, 1, 9999)),
    Command(65535, (Action.INFLATE, Action.HOLD, Action.DEFLATE), 2500),
    Ping(0),
    Stop(),
    Arm(),
    Hi(1, "voxplore-rig", 100, 4294967295, 3, 17),
    Ack(Ref.CMD, 12),
    Ack(Ref.STOP),
    Nak(Ref.CMD, 9, NakCode.NOTARMED),
    Pong(3, 123456),
    Sample(65535, 4294967295, (-16000, 0, 16000), (0, 512, 1023), (-999, 0, 9999), 0b101010, 17),
    Event(EventCode.OVERP, 2),
]


def test_crc_check_value() -> None:
    assert crc16_ccitt_false(b"123456789") == 0x29B1
    assert reference_crc(b"123456789") == 0x29B1


@given(st.binary(max_size=200))
def test_crc_matches_bitwise_reference(data: bytes) -> None:
    assert crc16_ccitt_false(data) == reference_crc(data)


def test_known_wire_line() -> None:
    assert encode(Ping(5)) == frame("PING,5")
    assert encode(Command(7, (Action.INFLATE, Action.DEFLATE, Action.HOLD), 2500)) == frame(
        "CMD,7,IDH,2500"
    )


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda m: m.TYPE)
def test_round_trip(message: object) -> None:
    line = encode(message)  # type: ignore[arg-type]
    assert line.startswith(b"$") and line.endswith(b"\n") and len(line) <= MAX_LINE_BYTES
    assert decode(line) == message
    assert decode(line.rstrip(b"\n") + b"\r\n") == message  # Arduino println ends with CRLF


chambers = st.integers(1, 4)


@given(
    st.integers(0, 65535),
    st.integers(0, 2**32 - 1),
    st.tuples(*[st.integers(-16000, 16000)] * 3),
    chambers.flatmap(
        lambda n: st.tuples(
            st.lists(st.integers(0, 1023), min_size=n, max_size=n),
            st.lists(st.integers(-999, 9999), min_size=n, max_size=n),
        )
    ),
    st.integers(0, 255),
    st.integers(0, 255),
)
def test_sample_round_trip_fits_a_line(seq, time_ms, accel, readings, valves, flags) -> None:
    bends, pressures = readings
    sample = Sample(seq, time_ms, accel, tuple(bends), tuple(pressures), valves, flags)
    line = encode(sample)
    assert len(line) <= MAX_LINE_BYTES
    assert decode(line) == sample


@given(st.lists(st.sampled_from(list(Action)), min_size=1, max_size=4))
def test_valve_bits_round_trip(actions: list[Action]) -> None:
    assert actions_from_valve_bits(valve_bits(actions), len(actions)) == tuple(actions)


def reason(line: bytes) -> FrameReject:
    with pytest.raises(FrameError) as caught:
        decode(line)
    return caught.value.reason


def test_rejects_bad_crc() -> None:
    line = bytearray(encode(Ping(5)))
    line[6] = ord("6")  # PING,5 -> PING,6 with the old CRC
    assert reason(bytes(line)) is FrameReject.BAD_CRC
    good = encode(Ping(5))
    assert reason(good[:-5] + good[-5:-1].lower() + b"\n") in (
        FrameReject.MALFORMED,
        FrameReject.BAD_CRC,
    )


def test_rejects_overlong() -> None:
    body = "S," + ",".join(["1"] * 60)
    assert reason(frame(body)) is FrameReject.OVERLONG


def test_the_line_limit_is_120_bytes_with_the_newline() -> None:
    """PROTOCOL.md: at most 120 bytes including the newline. A 120-byte line gets past the
    length check (to be rejected for its value), a 121-byte one is overlong."""
    longest = frame("PING," + "1" * 108)
    assert len(longest) == 120
    assert reason(longest) is FrameReject.FIELD_VALUE
    too_long = frame("PING," + "1" * 109)
    assert len(too_long) == 121
    assert reason(too_long) is FrameReject.OVERLONG


@pytest.mark.parametrize("body", ["PING, 1", "PING,1 ", "HI,1,voxplore rig,1,1,3,0", "PING,+1"])
def test_a_body_outside_its_alphabet_is_malformed(body: str) -> None:
    """The body uses only A-Z a-z 0-9 _ . , - (PROTOCOL.md): a space or a plus is malformed,
    even under a correct CRC."""
    assert reason(frame(body)) in (FrameReject.MALFORMED, FrameReject.FIELD_VALUE)
    if " " in body:
        assert reason(frame(body)) is FrameReject.MALFORMED


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        (b"hello from the bootloader", FrameReject.NOT_FRAME),
        (b"", FrameReject.NOT_FRAME),
        (b"$PING,5", FrameReject.MALFORMED),
        (b"$PING,5*12G4", FrameReject.MALFORMED),
        (b"$PI\xffNG,5*1234", FrameReject.MALFORMED),
        (frame("FOO,1"), FrameReject.UNKNOWN_TYPE),
        (frame("PING"), FrameReject.FIELD_COUNT),
        (frame("PING,1,2"), FrameReject.FIELD_COUNT),
        (frame("S,1,2,3"), FrameReject.FIELD_COUNT),
        (frame("PING,01"), FrameReject.FIELD_VALUE),
        (frame("PING,1.0"), FrameReject.FIELD_VALUE),
        (frame("PING,-1"), FrameReject.FIELD_VALUE),
        (frame("PING,65536"), FrameReject.FIELD_VALUE),
        (frame("CFG,5,300,350"), FrameReject.FIELD_VALUE),
        (frame("CFG,50,100,350"), FrameReject.FIELD_VALUE),
        (frame("CMD,1,IXD,2500"), FrameReject.FIELD_VALUE),
        (frame("CMD,1,IDH,0"), FrameReject.FIELD_VALUE),
        (frame("CMD,1,IDHII,100"), FrameReject.FIELD_VALUE),
        (frame("ACK,FOO,1"), FrameReject.FIELD_VALUE),
        (frame("EV,EXPLODED,0"), FrameReject.FIELD_VALUE),
        (frame("HI,1,bad name!,1,1,3,0"), FrameReject.MALFORMED),
        (frame("HI,1,rig,1,0,3,0"), FrameReject.FIELD_VALUE),
    ],
)
def test_rejects_invalid_lines(line: bytes, expected: FrameReject) -> None:
    assert reason(line) is expected


def test_frame_error_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="unknown message type"):
        decode(frame("FOO"))


def test_encode_refuses_invalid_messages() -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        Configure(5, 300, (350,))
    with pytest.raises(ValueError, match="actions"):
        Command(1, ("I",), 100)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="chambers"):
        Command(1, (Action.HOLD,) * 5, 100)
    with pytest.raises(ValueError, match="seq"):
        Ping(True)  # type: ignore[arg-type]


@given(st.lists(st.binary(max_size=160), max_size=8), st.integers(0, 40))
def test_any_byte_stream_yields_only_messages_or_frame_errors(
    chunks: list[bytes], cut: int
) -> None:
    """Fuzz: whatever arrives, the framer and decoder only return messages or raise FrameError."""
    framer = LineFramer()
    stream = b"\n".join(chunks) + b"\n" + encode(Ping(1))
    lines = framer.feed(stream[:cut]) + framer.feed(stream[cut:])
    for line in lines:
        assert len(line) < MAX_LINE_BYTES
        with contextlib.suppress(FrameError):
            decode(line)
    assert decode(lines[-1]) == Ping(1)  # and the stream resynchronises on the next line


def test_framer_reassembles_split_lines() -> None:
    framer = LineFramer()
    data = encode(Ping(1)) + encode(Pong(1, 99))
    lines = [line for byte in data for line in framer.feed(bytes([byte]))]
    assert [decode(line) for line in lines] == [Ping(1), Pong(1, 99)]


def test_framer_splits_concatenated_lines() -> None:
    framer = LineFramer()
    lines = framer.feed(encode(Ping(1)) + encode(Ping(2)) + encode(Ping(3))[:5])
    assert [decode(line) for line in lines] == [Ping(1), Ping(2)]
    assert [decode(line) for line in framer.feed(encode(Ping(3))[5:])] == [Ping(3)]


def test_framer_drops_overlong_runs_and_resynchronises() -> None:
    framer = LineFramer()
    assert framer.feed(b"\xf9\x02" * 100) == []  # binary chatter without newline
    assert framer.overlong_dropped == 1
    lines = framer.feed(b"more garbage\n" + encode(Ping(4)))
    assert [decode(line) for line in lines] == [Ping(4)]
    longest = b"x" * (MAX_LINE_BYTES - 1)  # 120 bytes with its newline: the limit
    assert framer.feed(longest + b"\n") == [longest]
    assert framer.feed(longest + b"y\n" + b"z\n") == [b"z"]
    assert framer.overlong_dropped == 2


def test_protocol_document_examples_decode() -> None:
    """The example lines in hardware/PROTOCOL.md are valid frames (the page stays in sync)."""
    from tests.conftest import REPO_ROOT

    text = (REPO_ROOT / "hardware" / "PROTOCOL.md").read_text()
    examples = [line for line in text.splitlines() if re.fullmatch(r"\$[A-Z]+,.*\*\w{4}", line)]
    assert len(examples) >= 3
    for line in examples:
        decode(line.encode())
