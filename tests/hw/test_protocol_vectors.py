"""Every vector of ``hw/protocol/vectors.txt``: decode/encode against ``framing``, sessions against
``FirmwareSim`` (the same file the firmware's C++ core is tested against)."""

from __future__ import annotations

import pytest

from hw.protocol.framing import FrameError, LineSplitter, Message, decode, encode
from hw.protocol.vectors import Session, load_vectors, parse_vectors
from hw.serial.firmware_sim import FirmwareSim

VECTORS = load_vectors()


def test_the_file_has_every_kind_of_vector() -> None:
    assert len(VECTORS.decode) >= 30
    assert len(VECTORS.encode) >= 5
    assert len(VECTORS.sessions) >= 10


@pytest.mark.parametrize("vector", VECTORS.decode, ids=lambda v: f"line{v.lineno}")
def test_decode(vector) -> None:
    try:
        msg = decode(vector.line)
    except FrameError as exc:
        got = f"BAD {exc.reason}"
    else:
        got = " ".join(["OK", str(msg.seq), msg.type, *msg.args])
    assert got == vector.expected


@pytest.mark.parametrize("vector", VECTORS.encode, ids=lambda v: f"line{v.lineno}")
def test_encode(vector) -> None:
    line = encode(vector.seq, vector.type, *vector.args)
    assert line == vector.line + b"\n"
    assert decode(line) == Message(vector.seq, vector.type, vector.args)


def _matches(got: Message, expected: str) -> bool:
    type_, *args = expected.split(" ")
    if got.type != type_:
        return False
    if type_ == "STA":  # key=value arguments compared as a subset
        want = dict(arg.split("=", 1) for arg in args)
        fields = got.fields()
        return all(fields.get(key) == value for key, value in want.items())
    return list(got.args) == args


def _check(lines: list[bytes], expected: tuple[str, ...], where: str) -> None:
    got = [decode(line) for line in lines]  # the controller's own seq and CRC checked for form
    got = [msg for msg in got if msg.type != "TEL"]
    shown = [" ".join([m.type, *m.args]) for m in got]
    assert len(got) == len(expected), f"{where}: got {shown}, expected {list(expected)}"
    for msg, want in zip(got, expected, strict=True):
        assert _matches(msg, want), f"{where}: got {shown}, expected {list(expected)}"


def _run_session(session: Session) -> None:
    sim = FirmwareSim(start_s=0.0, seed=0)
    assert [decode(line).args for line in sim.tick(0.0)] == [("BOOT",)]
    now_ms = 0
    host_seq = 0
    pending: list[bytes] = []
    raw_lines = LineSplitter()  # the host's own view of the raw bytes, to follow its seq
    for step in session.steps:
        where = f"{session.name!r} line {step.lineno}"
        if step.kind in ("send", "raw"):  # what a wait produced must have been expected
            _check(pending, (), f"{where}: messages of a wait with no expect")
            pending = []
        if step.kind == "send":
            assert isinstance(step.data, str)
            type_, *args = step.data.split(" ")
            host_seq += 1
            _check(sim.feed(encode(host_seq, type_, *args), now_ms / 1000.0), step.expected, where)
        elif step.kind == "raw":
            assert isinstance(step.data, bytes)
            for line in raw_lines.feed(step.data):
                try:
                    host_seq = decode(line).seq
                except FrameError:
                    pass
            _check(sim.feed(step.data, now_ms / 1000.0), step.expected, where)
        elif step.kind == "wait":
            assert isinstance(step.data, int)
            now_ms += step.data
            pending += sim.tick(now_ms / 1000.0)
        else:
            _check(pending, step.expected, where)
            pending = []
    _check(pending, (), f"{session.name!r} end: messages of a wait with no expect")


@pytest.mark.parametrize("session", VECTORS.sessions, ids=lambda s: s.name)
def test_session(session: Session) -> None:
    _run_session(session)


@pytest.mark.parametrize(
    "steps",
    [
        ["wait\t2000", "send\tPING\tACK 1 PING"],  # the EVT WDOG is never expected
        ["wait\t2000", "raw\t1 PING*8C6F\\n\tACK 1 PING"],
        ["send\tPING\tACK 1 PING", "wait\t2000"],  # ... nor at the end of the session
    ],
)
def test_a_wait_whose_messages_are_not_expected_fails(steps: list[str]) -> None:
    (session,) = parse_vectors("\n".join(["session\tunchecked wait", *steps])).sessions
    with pytest.raises(AssertionError, match="wait with no expect"):
        _run_session(session)
