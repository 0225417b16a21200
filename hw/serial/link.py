"""The host end of the rig serial line: one port, framing, ACK matching, heartbeat, reconnection.

``SerialLink`` owns one pyserial port, opened with ``serial.serial_for_url`` (a device path, a
``serial:///dev/ttyUSB0?baud=115200`` URL, or any URL pyserial knows, e.g. ``loop://``), and a
reader thread that splits and checks every received line (``hw.protocol.framing``). Bad lines are
counted per reason and dropped. A command waits for the ``ACK``/``NAK`` whose ``hseq`` is its own
``seq``; on timeout it sends the identical line again (PROTOCOL.md's retransmission rule),
``retries`` times. When nothing was sent for ``ping_interval_s`` the reader sends a ``PING`` (the
controller's watchdog stops the motors after 2 s of silence). When the port vanishes it marks itself
disconnected, tries to reopen it every ``reconnect_interval_s`` and records the gap.

Threads: ``command`` may be called from any thread (one command is in flight at a time). Subscriber
callbacks run **on the reader thread**: keep them short; an exception in one is logged and ignored.
"""

from __future__ import annotations

import contextlib
import logging
import os
import random
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from urllib.parse import parse_qs, urlsplit

import serial

from hw.closing import Closing
from hw.protocol.framing import SEQ_MODULO, FrameError, LineSplitter, Message, decode, encode
from hw.serial.callbacks import Callbacks
from hw.serial.errors import CommandRejected, LinkDown, LinkTimeout

logger = logging.getLogger(__name__)

_READ_TIMEOUT_S = 0.05
_WRITE_TIMEOUT_S = 1.0
_JOIN_TIMEOUT_S = 2.0
"""``close`` waits this long for the reader thread."""
_COUNTERS = (
    "lines_rx",
    "lines_tx",
    "retransmits",
    "timeouts",
    "pings",
    "unmatched_replies",
    "reconnects",
)


@dataclass(frozen=True)
class Gap:
    """A time the port was gone.

    Attributes:
        start_s: when the port was lost, seconds (``time.time()`` clock).
        end_s: when it was open again, same clock.
    """

    start_s: float
    end_s: float

    @property
    def duration_s(self) -> float:
        """Length of the gap, seconds."""
        return self.end_s - self.start_s


@dataclass(frozen=True)
class LinkStats:
    """Counters of a link, a snapshot.

    Attributes:
        lines_rx: good lines received.
        lines_tx: lines sent (retransmissions and heartbeat ``PING`` included).
        bad_lines: bad lines received, by ``framing`` reason.
        retransmits: lines sent again after a reply timeout.
        timeouts: commands that got no reply at all (``LinkTimeout``).
        pings: heartbeat ``PING`` lines sent.
        unmatched_replies: ``ACK``/``NAK`` lines that answer no waiting command (late replies).
        reconnects: times the port was opened again after it vanished.
        gaps: the outages that ended, oldest first.
        callback_errors: exceptions raised by subscriber callbacks.
    """

    lines_rx: int = 0
    lines_tx: int = 0
    bad_lines: dict[str, int] = field(default_factory=dict)
    retransmits: int = 0
    timeouts: int = 0
    pings: int = 0
    unmatched_replies: int = 0
    reconnects: int = 0
    gaps: list[Gap] = field(default_factory=list)
    callback_errors: int = 0

    @property
    def bad_total(self) -> int:
        """Bad lines of every reason."""
        return sum(self.bad_lines.values())


def resolve_url(url: str, baudrate: int) -> tuple[str, int, str | None]:
    """Turn a link URL into what pyserial opens.

    Args:
        url: a device path (``/dev/ttyUSB0``), ``serial://<path>[?baud=N]``, or a pyserial URL.
        baudrate: the baud rate unless the URL gives one.

    Returns:
        (pyserial URL or path, baud rate, local device path or None): the device path is watched,
        so that a vanished device is noticed even before a read fails.

    Raises:
        ValueError: a ``serial://`` URL without a path or with a bad ``baud``.
    """
    if url.startswith("serial://"):
        parts = urlsplit(url)
        path = parts.netloc + parts.path
        if not path:
            raise ValueError(f"no device path in {url!r}")
        query = parse_qs(parts.query)
        if "baud" in query:
            try:
                baudrate = int(query["baud"][-1])
            except ValueError:
                raise ValueError(f"bad baud rate in {url!r}") from None
        return path, baudrate, path
    if "://" in url:
        return url, baudrate, None
    return url, baudrate, url


class _Pending:
    """A command waiting for its reply."""

    def __init__(self, seq: int) -> None:
        self.seq = seq
        self.done = threading.Event()
        self.reply: Message | None = None
        self.error: Exception | None = None


class SerialLink(Closing):
    """One serial line to the canister controller (see the module docstring).

    Args:
        url: device path, ``serial://PATH?baud=N`` or a pyserial URL.
        baudrate: line speed unless the URL gives one.
        ack_timeout_s: wait for a reply this long before sending the line again, seconds.
        retries: retransmissions before ``LinkTimeout``.
        ping_interval_s: send a heartbeat ``PING`` when nothing was sent for this long, seconds;
            ``None`` or 0 turns the heartbeat off.
        reconnect_interval_s: retry opening a vanished port this often, seconds.
    """

    def __init__(
        self,
        url: str,
        *,
        baudrate: int = 115200,
        ack_timeout_s: float = 0.5,
        retries: int = 2,
        ping_interval_s: float | None = 0.5,
        reconnect_interval_s: float = 0.25,
    ) -> None:
        self.url = url
        self._port_url, self._baudrate, self._device = resolve_url(url, baudrate)
        self.ack_timeout_s = ack_timeout_s
        self.retries = retries
        self.ping_interval_s = ping_interval_s or None
        self.reconnect_interval_s = reconnect_interval_s
        # A random first seq: a restarted host's first command is never taken for a retransmission.
        self._seq = random.SystemRandom().randrange(SEQ_MODULO)
        self._port: serial.SerialBase | None = None
        self._connected = False
        self._down_since: float | None = None
        self._down_reason = "not started"
        self._ever_connected = False
        self._closing = threading.Event()
        self._thread: threading.Thread | None = None
        self._state_lock = threading.Lock()
        self._write_lock = threading.Lock()
        self._command_lock = threading.Lock()
        self._pending: dict[int, _Pending] = {}
        self._ping_seqs: deque[int] = deque(maxlen=32)
        self._last_tx = time.monotonic()
        self._heard = threading.Event()
        self._splitter = LineSplitter()
        self._subscribers: Callbacks[Message] = Callbacks(logger, "link subscriber")
        self._counts: Counter[str] = Counter()
        self._bad: Counter[str] = Counter()
        self._gaps: list[Gap] = []

    # --- life cycle

    def start(self, *, require_port: bool = True) -> None:
        """Open the port and start the reader thread.

        Args:
            require_port: raise if the port cannot be opened now; with False, start disconnected
                and keep trying every ``reconnect_interval_s``.

        Raises:
            LinkDown: the port cannot be opened (``require_port``); the message says why.
        """
        if self._thread is not None:
            raise RuntimeError("link already started")
        try:
            self._open()
        except (serial.SerialException, OSError, ValueError) as exc:
            self._down_reason = f"cannot open {self.url}: {exc}"
            if require_port:
                raise LinkDown(self._down_reason) from exc
        name = f"SerialLink {self.url}"
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the reader thread and close the port; waiting commands get ``LinkDown``."""
        self._closing.set()
        port = self._port
        if port is not None and hasattr(port, "cancel_read"):
            try:
                port.cancel_read()
            except (serial.SerialException, OSError):
                pass
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=_JOIN_TIMEOUT_S)
            if self._thread.is_alive():
                # Stuck in a read or in opening the port: it stops at its next check of _closing,
                # and a port it opens from now on is closed at once (_open).
                logger.warning(
                    "%s: the reader thread did not stop within %.1f s", self.url, _JOIN_TIMEOUT_S
                )
        self._set_down("closed")
        self._close_port()

    def __enter__(self) -> SerialLink:
        if self._thread is None:
            self.start()
        return self

    # --- the API

    @property
    def connected(self) -> bool:
        """True while the port is open and working."""
        return self._connected

    @property
    def stats(self) -> LinkStats:
        """A snapshot of the counters."""
        with self._state_lock:
            return LinkStats(
                **{name: self._counts[name] for name in _COUNTERS},
                bad_lines=dict(self._bad),
                gaps=list(self._gaps),
                callback_errors=self._subscribers.errors,
            )

    def wait_heard(self, timeout_s: float) -> bool:
        """Wait until a good line has arrived since the port was (re)opened.

        A real Nano resets when its port is opened and boots for a second or two; waiting for its
        first line (``EVT BOOT`` or a ``TEL``) before the first command avoids a timeout.

        Returns:
            True once the controller was heard, False after ``timeout_s`` seconds.
        """
        return self._heard.wait(timeout_s)

    def subscribe(self, callback: Callable[[Message], None]) -> None:
        """Call ``callback(message)`` for every good line that is not a reply (TEL, STA, EVT).

        The callback runs on the reader thread; an exception it raises is logged and ignored.
        """
        self._subscribers.add(callback)

    def command(self, type_: str, *args: object) -> Message:
        """Send a command and wait for its reply, retransmitting the same line on timeout.

        Args:
            type_: the command, e.g. ``"MOVE"``.
            *args: its arguments (converted with ``str``).

        Returns:
            The ``ACK`` message (``args`` = (hseq, TYPE)).

        Raises:
            CommandRejected: the controller answered ``NAK``; ``.reason`` is its reason.
            LinkTimeout: no reply after ``retries`` retransmissions.
            LinkDown: the port is gone (at once during a gap) or the link is closed.
            ValueError: the command cannot be framed (bad type or argument).
        """
        with self._command_lock:
            if not self._connected:
                raise LinkDown(self._down_reason)
            pending = _Pending(self._next_seq())
            line = encode(pending.seq, type_, *args)
            with self._state_lock:
                self._pending[pending.seq] = pending
            try:
                for attempt in range(self.retries + 1):
                    if attempt:
                        self._count("retransmits")
                        logger.debug("no reply to %r, sending it again", line)
                    self._write(line)
                    if pending.done.wait(self.ack_timeout_s):
                        break
                else:
                    self._count("timeouts")
                    raise LinkTimeout(f"no reply to {type_} after {self.retries + 1} sends")
            finally:
                with self._state_lock:
                    self._pending.pop(pending.seq, None)
        if pending.error is not None:
            raise pending.error
        reply = pending.reply
        assert reply is not None
        if reply.type == "NAK":
            raise CommandRejected(reply.args[1] if len(reply.args) > 1 else "?", type_)
        return reply

    # --- writing

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) % SEQ_MODULO
        return self._seq

    def _write(self, line: bytes) -> None:
        with self._write_lock:
            port = self._port
            if port is None or not self._connected:
                raise LinkDown(self._down_reason)
            try:
                port.write(line)
            except serial.SerialTimeoutException as exc:
                raise LinkTimeout(f"write timed out: {exc}") from exc
            except (serial.SerialException, OSError, TypeError) as exc:
                # TypeError: pyserial on a port the reader thread closed during the write.
                self._set_down(f"write failed: {exc}")
                raise LinkDown(self._down_reason) from exc
            self._last_tx = time.monotonic()
        self._count("lines_tx")

    def _heartbeat(self) -> None:
        if self.ping_interval_s is None or not self._connected:
            return
        if time.monotonic() - self._last_tx < self.ping_interval_s:
            return
        if not self._command_lock.acquire(blocking=False):
            return  # a command is in flight: its (re)transmissions feed the watchdog
        try:
            seq = self._next_seq()
            self._ping_seqs.append(seq)
            self._write(encode(seq, "PING"))
            self._count("pings")
        except (LinkDown, LinkTimeout):
            pass
        finally:
            self._command_lock.release()

    # --- the reader thread

    def _run(self) -> None:
        last_try = 0.0
        while not self._closing.is_set():
            if not self._connected:
                self._close_port()
                if time.monotonic() - last_try < self.reconnect_interval_s:
                    self._closing.wait(min(self.reconnect_interval_s, _READ_TIMEOUT_S))
                    continue
                last_try = time.monotonic()
                try:
                    self._open()
                except (serial.SerialException, OSError, ValueError) as exc:
                    logger.debug("reopening %s failed: %s", self.url, exc)
                continue
            port = self._port
            assert port is not None
            try:
                data = port.read(max(1, port.in_waiting))
                if self._device is not None and not os.path.exists(self._device):
                    raise serial.SerialException(f"{self._device} vanished")
            except (serial.SerialException, OSError, TypeError) as exc:
                # TypeError: pyserial on a port closed under it by close().
                if not self._closing.is_set():
                    self._set_down(f"read failed: {exc}")
                continue
            if data:
                for raw in self._splitter.feed(data):
                    self._on_line(raw)
            self._heartbeat()

    def _on_line(self, raw: bytes) -> None:
        try:
            msg = decode(raw)
        except FrameError as exc:
            with self._state_lock:
                self._bad[exc.reason] += 1
            return
        self._count("lines_rx")
        self._heard.set()
        if msg.type in ("ACK", "NAK"):
            self._on_reply(msg)
        else:
            self._subscribers.emit(msg)

    def _on_reply(self, msg: Message) -> None:
        try:
            hseq = int(msg.args[0])
        except (IndexError, ValueError):
            hseq = -1
        with self._state_lock:
            pending = self._pending.get(hseq)
            if pending is not None and not pending.done.is_set():
                pending.reply = msg
                pending.done.set()
                return
        if hseq not in self._ping_seqs:
            self._count("unmatched_replies")

    # --- connection state

    def _open(self) -> None:
        port = serial.serial_for_url(
            self._port_url,
            baudrate=self._baudrate,
            timeout=_READ_TIMEOUT_S,
            write_timeout=_WRITE_TIMEOUT_S,
        )
        with self._state_lock:
            keep = not self._closing.is_set()  # close() may have run while the port was opening
            if keep:
                self._splitter = LineSplitter()
                self._heard.clear()
                self._port = port
                self._connected = True
                if self._down_since is not None:
                    self._gaps.append(Gap(self._down_since, time.time()))
                    self._counts["reconnects"] += 1
                    logger.info("%s is back after %.2f s", self.url, self._gaps[-1].duration_s)
                self._down_since = None
                self._ever_connected = True
        if not keep:
            logger.debug("%s opened after close(): closing it again", self.url)
            with contextlib.suppress(serial.SerialException, OSError):
                port.close()
            return
        self._last_tx = 0.0  # ping at once: the controller may have been silent-timed out

    def _set_down(self, reason: str) -> None:
        with self._state_lock:
            if self._connected:
                log = logger.debug if self._closing.is_set() else logger.warning
                log("%s lost: %s", self.url, reason)
                self._down_since = time.time() if self._ever_connected else None
                self._down_reason = reason
            self._connected = False
            waiting = list(self._pending.values())
        for pending in waiting:
            if not pending.done.is_set():
                pending.error = LinkDown(reason)
                pending.done.set()

    def _close_port(self) -> None:
        with self._state_lock:  # against _open: a port is either kept (and closed here) or not
            port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except (serial.SerialException, OSError):
                pass

    def _count(self, name: str) -> None:
        with self._state_lock:
            self._counts[name] += 1
