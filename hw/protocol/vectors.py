"""Reader of the protocol test vectors (``vectors.txt`` beside this file, format in PROTOCOL.md).

Only parsing lives here: what a vector means is checked by the tests (``tests/hw/``) against the
codec and the firmware simulator. Nothing here does I/O except ``load_vectors``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

VECTORS_PATH = Path(__file__).with_name("vectors.txt")

_ESCAPE = re.compile(r"\\(x[0-9A-Fa-f]{2}|n|r|t|\\)")
_SIMPLE = {"n": b"\n", "r": b"\r", "t": b"\t", "\\": b"\\"}


def unescape(text: str) -> bytes:
    """Apply the vector escapes ``\\n``, ``\\r``, ``\\t``, ``\\\\`` and ``\\xNN`` to ``text``."""
    out = bytearray()
    pos = 0
    for match in _ESCAPE.finditer(text):
        out += text[pos : match.start()].encode("latin-1")
        code = match.group(1)
        out += bytes([int(code[1:], 16)]) if code.startswith("x") else _SIMPLE[code]
        pos = match.end()
    out += text[pos:].encode("latin-1")
    return bytes(out)


@dataclass(frozen=True)
class DecodeVector:
    """``decode`` vector: ``line`` (without ``\\n``) and ``expected`` (``OK ...`` / ``BAD r``)."""

    line: bytes
    expected: str
    lineno: int


@dataclass(frozen=True)
class EncodeVector:
    """``encode`` vector: ``seq TYPE args...`` must frame to exactly ``line`` (without ``\\n``)."""

    seq: int
    type: str
    args: tuple[str, ...]
    line: bytes
    lineno: int


@dataclass(frozen=True)
class SessionStep:
    """One step of a session.

    Attributes:
        kind: ``send``, ``raw``, ``wait`` or ``expect``.
        data: the command (``TYPE args``) for ``send``, the raw bytes for ``raw``, the milliseconds
            for ``wait``; empty for ``expect``.
        expected: the expected non-``TEL`` messages, each ``TYPE args...``; empty for ``-`` and for
            ``wait``.
    """

    kind: str
    data: bytes | str | int
    expected: tuple[str, ...]
    lineno: int


@dataclass(frozen=True)
class Session:
    """A named session: a fresh controller driven through ``steps``."""

    name: str
    steps: list[SessionStep] = field(default_factory=list)


@dataclass(frozen=True)
class Vectors:
    """Every vector of a file, by kind."""

    decode: list[DecodeVector]
    encode: list[EncodeVector]
    sessions: list[Session]


def parse_expected(text: str) -> tuple[str, ...]:
    """Split an expectation ``A | B`` into its messages; ``-`` is none."""
    text = text.strip()
    if text == "-":
        return ()
    return tuple(part.strip() for part in text.split(" | "))


def parse_vectors(text: str) -> Vectors:
    """Parse the text of a vectors file.

    Raises:
        ValueError: a line that is not a vector, naming its line number.
    """
    decode: list[DecodeVector] = []
    encode: list[EncodeVector] = []
    sessions: list[Session] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.startswith("#"):
            continue
        cols = line.split("\t")
        kind = cols[0]
        try:
            if kind == "decode":
                decode.append(DecodeVector(unescape(cols[1]), cols[2], lineno))
            elif kind == "encode":
                seq, type_, *args = cols[1].split(" ")
                encode.append(EncodeVector(int(seq), type_, tuple(args), unescape(cols[2]), lineno))
            elif kind == "session":
                sessions.append(Session(cols[1]))
            elif kind in ("send", "raw", "wait", "expect"):
                sessions[-1].steps.append(_session_step(kind, cols, lineno))
            else:
                raise ValueError(f"unknown vector kind {kind!r}")
        except (IndexError, ValueError) as exc:
            raise ValueError(f"vectors line {lineno}: {exc or 'malformed'}") from exc
    return Vectors(decode, encode, sessions)


def _session_step(kind: str, cols: list[str], lineno: int) -> SessionStep:
    if kind == "send":
        return SessionStep(kind, cols[1], parse_expected(cols[2]), lineno)
    if kind == "raw":
        return SessionStep(kind, unescape(cols[1]), parse_expected(cols[2]), lineno)
    if kind == "wait":
        return SessionStep(kind, int(cols[1]), (), lineno)
    return SessionStep(kind, "", parse_expected(cols[1]), lineno)


def load_vectors(path: Path = VECTORS_PATH) -> Vectors:
    """Read and parse a vectors file (default: the protocol's own ``vectors.txt``)."""
    return parse_vectors(path.read_text(encoding="ascii"))
