"""Thousands of malformed lines in both directions over a real pty, seeded: every one is counted,
none crashes anything, and good commands still work afterwards."""

from __future__ import annotations

import random
import time
from collections import Counter

import serial

from hw.protocol.framing import REASONS, FrameError, LineSplitter, crc16, decode, encode
from hw.serial import FirmwareSim, SerialLink, StepperController, serve_sim, simulated_link

PATIENCE_S = 20.0
"""Upper bound when waiting for something that should happen (a guard against hangs)."""

GOOD_LINES = [
    encode(12, "MOVE", "L", 3),
    encode(65535, "VERGE", -2),
    encode(7, "LIMIT", "R", -16, 16),
    encode(40, "STATUS"),
    encode(3, "ACK", 2, "MOVE"),
    encode(9, "NAK", 8, "limit"),
    encode(41, "TEL", "t=1200", "cpu=41.2", "ssd=38.0", "bat=30.1", "air=29", "rh=41", "v=12.05"),
    encode(5, "EVT", "SHUTDOWN", "cpu"),
]

BAD_BODIES = [
    b"x PING",  # bad_seq
    b"65536 PING",
    b"1 ping",  # bad_type
    b"1 PINGPINGP",
    b"1",
    b"1 MOVE L  3",  # bad_arg
    b"1 MOVE L,3",
    b"1 GOTO aaaaaaaaaaaaaaaaa",
    b"1 TEL" + b" a" * 17,  # too_many_args
]


def malformed(rng: random.Random, count: int) -> bytes:
    """``count`` kinds-mixed bad lines as one stream ending in ``\\n`` (they may split further)."""
    out = bytearray()
    for _ in range(count):
        kind = rng.randrange(6)
        good = rng.choice(GOOD_LINES)
        if kind == 0:  # random bytes
            line = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 120)))
            line = line.replace(b"\n", b"")
        elif kind == 1:  # truncated good line
            line = good[: rng.randrange(1, len(good) - 1)]
        elif kind == 2:  # one flipped bit of a good line (CRC-16 catches every single-bit error)
            body = bytearray(good[:-1])
            body[rng.randrange(len(body))] ^= 1 << rng.randrange(8)
            line = bytes(body)
        elif kind == 3:  # over-long
            line = bytes(rng.randrange(0x20, 0x7F) for _ in range(rng.randrange(160, 400)))
        elif kind == 4:  # a correct CRC over a bad body
            body = rng.choice(BAD_BODIES)
            line = body + b"*%04X" % crc16(body)
        else:  # empty
            line = rng.choice([b"", b"\r"])
        out += line + b"\n"
    return bytes(out)


def expected_reasons(stream: bytes) -> Counter[str]:
    """What a receiver must count for ``stream``: the reason of every line (all must be bad)."""
    reasons: Counter[str] = Counter()
    for line in LineSplitter().feed(stream):
        try:
            decode(line)
        except FrameError as exc:
            reasons[exc.reason] += 1
        else:
            raise AssertionError(f"a fuzz line decoded: {line!r}")
    return reasons


def test_malformed_lines_into_the_simulator() -> None:
    stream = malformed(random.Random(1), 3000)
    expected = expected_reasons(stream)
    assert set(expected) == set(REASONS)  # every reason exercised
    with serve_sim(FirmwareSim()) as server:
        port = serial.serial_for_url(server.slave_path, baudrate=115200, timeout=0.05)
        try:
            for start in range(0, len(stream), 4096):
                port.write(stream[start : start + 4096])
            port.flush()
        finally:
            port.close()
        deadline = time.monotonic() + PATIENCE_S
        while server.sim.bad_lines < expected.total():
            assert time.monotonic() < deadline, f"{server.sim.bad_lines} of {expected.total()}"
            time.sleep(0.05)
        with SerialLink(server.device_path) as link:
            status = StepperController(link).status()
            assert status.bad_lines == expected.total()
            StepperController(link).move("L", 1)
        assert server.sim.targets == (1, 0)


def test_malformed_lines_into_the_host_reader() -> None:
    stream = malformed(random.Random(2), 3000)
    expected = expected_reasons(stream)
    with simulated_link() as (server, link):
        rig = StepperController(link)
        rx_before = link.stats.lines_rx
        server.inject(stream)
        deadline = time.monotonic() + PATIENCE_S
        while link.stats.bad_total < expected.total():
            assert time.monotonic() < deadline, f"{link.stats.bad_total} of {expected.total()}"
            time.sleep(0.05)
        stats = link.stats
        assert stats.bad_lines == dict(expected)
        assert stats.callback_errors == 0
        assert link.connected
        rig.verge(-1)
        assert rig.wait_idle(PATIENCE_S)
        assert rig.positions == (-1, -1)
        assert link.stats.lines_rx > rx_before
        assert link.stats.bad_lines == dict(expected)
