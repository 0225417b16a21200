"""Serve a ``FirmwareSim`` on a pseudo-terminal, in real time, so hosts use their real serial code.

The server opens a pty (raw mode, no echo), runs the simulator on the master side in a thread and
exposes the slave side's path, which a host opens exactly like the Nano's ``/dev/ttyUSB0``. With
``link_path`` it keeps a symlink there (a stable name, like ``/dev/serial/by-id/...``). ``vanish``
and ``reappear`` pull and replug the "cable"; the test hooks inject bytes into what the host
receives or drop the controller's next replies.

Clock: the simulator's ``now_s`` is seconds since ``start()`` (build it with ``start_s=0``).
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import select
import threading
import time
import tty
from collections.abc import Iterable, Iterator
from typing import Any

from hw.closing import Closing
from hw.protocol.framing import FrameError, decode
from hw.serial.firmware_sim import FirmwareSim
from hw.serial.link import SerialLink

logger = logging.getLogger(__name__)

_TX_BACKLOG_BYTES = 4096
"""Controller lines are dropped while this much is waiting for a host that does not read."""


class PtyServer(Closing):
    """The firmware simulator on a pty, with real timing.

    Args:
        sim: the simulator to serve (``start_s=0``: the server's clock starts at ``start()``).
        link_path: keep a symlink to the current pty slave here (created, replaced, removed).
        tick_s: period of the simulator's periodic work, seconds.
    """

    def __init__(self, sim: FirmwareSim, *, link_path: str | None = None, tick_s: float = 0.005):
        self.sim = sim
        self.link_path = link_path
        self.tick_s = tick_s
        self._lock = threading.Lock()
        self._master: int | None = None
        self._slave: int | None = None
        self._slave_path = ""
        self._tx = bytearray()
        self._drop: dict[str, int] = {}
        self._running = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False
        wake_r, wake_w = os.pipe()
        for fd in (wake_r, wake_w):
            os.set_blocking(fd, False)  # a wake-up never blocks, even with nobody reading
        self._wake_r: int | None = wake_r
        self._wake_w: int | None = wake_w
        """The serving thread's wake-up pipe; None once closed (never a stale, reused fd)."""
        self._t0 = 0.0
        self.bytes_from_host = 0
        self.lines_to_host = 0
        self.lines_lost = 0
        """Controller lines the host did not take (not reading, or no pty): dropped, like a UART."""
        self.lines_dropped = 0
        """Controller lines lost on purpose (``drop_to_host``)."""

    # --- life cycle

    def start(self) -> None:
        """Open the pty (and the link) and start serving."""
        if self._thread is not None or self._closed:
            raise RuntimeError("server already started" if self._thread else "server closed")
        self._t0 = time.monotonic()
        with self._lock:
            self._open_pty()
        self._running.set()
        self._thread = threading.Thread(target=self._run, name="PtyServer", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop serving, close the pty and remove the link. Closing again does nothing."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._running.clear()
        self._wake()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
            if self._thread.is_alive():
                logger.warning("the pty server thread did not stop within 2 s")
        self._close_pty()
        with self._lock:
            fds = (self._wake_r, self._wake_w)
            self._wake_r = self._wake_w = None
        for fd in fds:
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)

    def __enter__(self) -> PtyServer:
        if self._thread is None:
            self.start()
        return self

    @property
    def slave_path(self) -> str:
        """The current pty slave, e.g. ``/dev/pts/3`` (empty while vanished)."""
        return self._slave_path

    @property
    def device_path(self) -> str:
        """What a host should open: the link if there is one, else the slave."""
        return self.link_path or self._slave_path

    def now_s(self) -> float:
        """The simulator's clock: seconds since ``start()``."""
        return time.monotonic() - self._t0

    # --- the cable

    def vanish(self) -> None:
        """Close the pty and remove the link: the port disappears, as when a USB cable is pulled.

        The simulator keeps running (its watchdog will notice the silence).
        """
        self._wake()
        self._close_pty()

    def reappear(self) -> None:
        """Open a new pty and point the link at it (a host reconnects through the link).

        Does nothing while the pty is there, or once the server is closed.
        """
        with self._lock:  # check and open under one lock: two callers never open two ptys
            if self._master is not None or self._closed:
                return
            self._open_pty()
        self._wake()

    # --- test hooks

    def inject(self, data: bytes) -> None:
        """Send ``data`` to the host as it is, between two of the controller's lines.

        Injected bytes are never dropped: they wait until the host has read what came before.
        """
        with self._lock:
            self._tx += data
        self._wake()

    def inject_lines(self, lines: Iterable[bytes]) -> None:
        """Send each line to the host (``\\n`` added where missing), between the controller's."""
        self.inject(b"".join(line if line.endswith(b"\n") else line + b"\n" for line in lines))

    def drop_to_host(self, count: int, type_: str = "ACK") -> None:
        """Lose the controller's next ``count`` lines of ``type_`` on their way to the host."""
        with self._lock:
            self._drop[type_] = self._drop.get(type_, 0) + count

    # --- serving

    def _wake(self) -> None:
        """Wake the serving thread (nothing once the server is closed)."""
        with self._lock:
            if self._wake_w is not None:
                with contextlib.suppress(OSError):  # a full pipe is awake already
                    os.write(self._wake_w, b"x")

    def _open_pty(self) -> None:
        """Open a pty and point the link at it. Call with ``_lock`` held."""
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line editing, no CR/NL translation: a clean 8-bit line
        flags = fcntl.fcntl(master, fcntl.F_GETFL)
        fcntl.fcntl(master, fcntl.F_SETFL, flags | os.O_NONBLOCK)
        path = os.ttyname(slave)
        if self.link_path is not None:
            tmp = f"{self.link_path}.{os.getpid()}.tmp"
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            os.symlink(path, tmp)
            os.replace(tmp, self.link_path)
        self._master, self._slave, self._slave_path = master, slave, path
        logger.info("firmware simulator on %s", self.device_path)

    def _close_pty(self) -> None:
        with self._lock:
            self._tx.clear()
            fds = (self._master, self._slave)
            self._master = self._slave = None
            self._slave_path = ""
            if self.link_path is not None:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.link_path)
        for fd in fds:
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)

    def _run(self) -> None:
        while self._running.is_set():
            with self._lock:
                master, wake_r = self._master, self._wake_r
            if wake_r is None:
                return  # closed
            watch = [wake_r] if master is None else [wake_r, master]
            writable = [master] if master is not None and self._tx else []
            try:
                ready, _, _ = select.select(watch, writable, [], self.tick_s)
            except (OSError, ValueError):
                continue  # the pty was closed under select (vanish)
            if wake_r in ready:
                with self._lock, contextlib.suppress(OSError):
                    if self._wake_r == wake_r:
                        os.read(wake_r, 64)
            data = b""
            if master is not None and master in ready:
                with self._lock, contextlib.suppress(OSError):
                    if self._master == master:
                        data = os.read(master, 4096)
            now = self.now_s()
            out = self.sim.feed(data, now) if data else self.sim.tick(now)
            self.bytes_from_host += len(data)
            self._send(out)

    def _send(self, lines: list[bytes]) -> None:
        with self._lock:
            for line in lines:
                if self._dropped(line):
                    continue
                if self._master is None or len(self._tx) > _TX_BACKLOG_BYTES:
                    self.lines_lost += 1
                    continue
                self._tx += line
                self.lines_to_host += 1
            if self._master is not None and self._tx:
                try:
                    written = os.write(self._master, self._tx)
                except OSError:  # EAGAIN: the host's input queue is full
                    written = 0
                del self._tx[:written]

    def _dropped(self, line: bytes) -> bool:
        try:
            type_ = decode(line).type
        except FrameError:
            return False
        if self._drop.get(type_, 0) > 0:
            self._drop[type_] -= 1
            self.lines_dropped += 1
            return True
        return False


@contextlib.contextmanager
def serve_sim(
    sim: FirmwareSim | None = None, *, link_path: str | None = None
) -> Iterator[PtyServer]:
    """Run ``sim`` (default: a fresh ``FirmwareSim()``) on a ``PtyServer`` for a ``with`` block."""
    server = PtyServer(sim or FirmwareSim(), link_path=link_path)
    server.start()
    try:
        yield server
    finally:
        server.close()


@contextlib.contextmanager
def simulated_link(
    sim: FirmwareSim | None = None,
    *,
    link_path: str | None = None,
    **link_options: Any,
) -> Iterator[tuple[PtyServer, SerialLink]]:
    """A started ``SerialLink`` to ``sim`` served on a ``PtyServer``, for a ``with`` block.

    Args:
        sim: the simulator (default: a fresh ``FirmwareSim()``).
        link_path: the server's symlink (the link opens it, so it can reconnect through it).
        **link_options: keyword arguments of ``SerialLink`` (``ping_interval_s=None`` ...).
    """
    with serve_sim(sim, link_path=link_path) as server:
        link = SerialLink(server.device_path, **link_options)
        link.start()
        try:
            yield server, link
        finally:
            link.close()
