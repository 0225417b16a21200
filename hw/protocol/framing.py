"""Line framing of the rig serial protocol (see ``PROTOCOL.md`` beside this file).

A message is ``<seq> <TYPE>[ <arg>]...*<crc>\\n`` in printable ASCII, with a CRC-16/CCITT-FALSE of
the bytes before ``*``. ``encode`` builds such a line, ``decode`` checks one and returns a
``Message`` or raises ``FrameError`` with one of the reason names of ``PROTOCOL.md``. Nothing here
does I/O.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

MAX_LINE_BYTES = 160
"""Longest line, ``\\n`` included (the controller's receive buffer)."""
MAX_ARGS = 16
"""Most arguments in a line."""
MAX_ARG_CHARS = 16
"""Longest argument."""
MAX_TYPE_CHARS = 8
"""Longest message type (the shortest has 2 letters)."""
SEQ_MODULO = 65536

REASONS = (
    "empty",
    "too_long",
    "bad_char",
    "no_crc",
    "bad_crc",
    "bad_seq",
    "bad_type",
    "bad_arg",
    "too_many_args",
)
"""Every reason ``decode`` can give, in the order a line is checked."""

_TYPE = re.compile(rf"[A-Z]{{2,{MAX_TYPE_CHARS}}}")
_ARG = re.compile(rf"[A-Za-z0-9_.=+\-]{{1,{MAX_ARG_CHARS}}}")
_SEQ = re.compile(r"[0-9]{1,5}")
_HEX4 = re.compile(r"[0-9A-F]{4}")


class FrameError(ValueError):
    """A bad line; ``reason`` is one of ``REASONS``."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@dataclass(frozen=True)
class Message:
    """One decoded line.

    Attributes:
        seq: the sender's sequence number, 0..65535.
        type: the message type, e.g. ``"MOVE"``, ``"TEL"``.
        args: the arguments as strings, in order.
    """

    seq: int
    type: str
    args: tuple[str, ...] = ()

    def fields(self) -> dict[str, str]:
        """The ``key=value`` arguments as a dict (positional arguments are left out)."""
        out: dict[str, str] = {}
        for arg in self.args:
            key, sep, value = arg.partition("=")
            if sep:
                out[key] = value
        return out


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) of ``data``."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def encode(seq: int, type_: str, *args: object) -> bytes:
    """Frame one message as a line ending in ``\\n``.

    Args:
        seq: sequence number; taken modulo 65536.
        type_: message type, 2 to 8 upper-case letters.
        *args: arguments; each is converted with ``str`` and must be a valid argument token.

    Raises:
        ValueError: the type or an argument is not valid, or the line would be too long.
    """
    texts = [str(a) for a in args]
    if not _TYPE.fullmatch(type_):
        raise ValueError(f"invalid message type {type_!r}")
    if len(texts) > MAX_ARGS:
        raise ValueError(f"{len(texts)} arguments, at most {MAX_ARGS}")
    for text in texts:
        if not _ARG.fullmatch(text):
            raise ValueError(f"invalid argument {text!r}")
    body = " ".join([str(seq % SEQ_MODULO), type_, *texts]).encode("ascii")
    line = body + b"*%04X\n" % crc16(body)
    if len(line) > MAX_LINE_BYTES:
        raise ValueError(f"line of {len(line)} bytes, at most {MAX_LINE_BYTES}")
    return line


def decode(line: bytes) -> Message:
    """Check and parse one line (with or without its ``\\n`` / ``\\r\\n``).

    Raises:
        FrameError: the line is bad; ``.reason`` says why (checked in the order of ``REASONS``).
    """
    raw = line[:-1] if line.endswith(b"\n") else line
    raw = raw[:-1] if raw.endswith(b"\r") else raw
    if not raw:
        raise FrameError("empty")
    if len(raw) + 1 > MAX_LINE_BYTES:
        raise FrameError("too_long", f"{len(raw) + 1} bytes")
    if any(b < 0x20 or b > 0x7E for b in raw):
        raise FrameError("bad_char")
    text = raw.decode("ascii")
    body, star, crc_text = text.rpartition("*")
    if not star or not _HEX4.fullmatch(crc_text):
        raise FrameError("no_crc")
    if int(crc_text, 16) != crc16(body.encode("ascii")):
        raise FrameError("bad_crc")
    parts = body.split(" ")
    if not _SEQ.fullmatch(parts[0]) or int(parts[0]) >= SEQ_MODULO:
        raise FrameError("bad_seq", parts[0])
    if len(parts) < 2 or not _TYPE.fullmatch(parts[1]):
        raise FrameError("bad_type", parts[1] if len(parts) > 1 else "")
    args = parts[2:]
    for arg in args:
        if not _ARG.fullmatch(arg):
            raise FrameError("bad_arg", arg)
    if len(args) > MAX_ARGS:
        raise FrameError("too_many_args", str(len(args)))
    return Message(int(parts[0]), parts[1], tuple(args))


class LineSplitter:
    """Split a byte stream into lines, with a bound on line length.

    Memory stays bounded: bytes past ``MAX_LINE_BYTES`` without a ``\\n`` are discarded up to the
    next ``\\n``, and the over-long line is still yielded, cut to its first ``MAX_LINE_BYTES + 1``
    bytes plus ``\\n``, so that ``decode`` rejects and counts it as ``too_long`` (as the firmware's
    line buffer does): even when ``decode`` strips a ``\\r`` at the cut, ``MAX_LINE_BYTES`` bytes
    remain, one too many.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._overflow = False

    def feed(self, data: bytes) -> list[bytes]:
        """Add received bytes; return the complete lines (each ending in ``\\n``) now available."""
        lines: list[bytes] = []
        start = 0
        while True:
            end = data.find(b"\n", start)
            if end < 0:
                self._append(data[start:])
                return lines
            self._append(data[start : end + 1])
            if self._overflow:  # the buffer holds the first MAX_LINE_BYTES + 1 bytes, no \n
                lines.append(bytes(self._buf) + b"\n")
            else:
                lines.append(bytes(self._buf))
            self._buf.clear()
            self._overflow = False
            start = end + 1

    def _append(self, data: bytes) -> None:
        room = MAX_LINE_BYTES + 1 - len(self._buf)
        if len(data) > room:
            self._buf += data[: max(room, 0)]
            self._overflow = True
        else:
            self._buf += data
