"""``PtyServer``'s life cycle: closing is idempotent, a closed server touches no file descriptor,
and concurrent ``reappear`` calls open one pty."""

from __future__ import annotations

import os
import threading

from hw.serial import FirmwareSim, PtyServer


def _open_fds() -> set[int]:
    return {int(name) for name in os.listdir("/proc/self/fd")}


def test_close_is_idempotent_and_a_closed_server_writes_to_no_fd(tmp_path) -> None:
    server = PtyServer(FirmwareSim(), link_path=str(tmp_path / "rig"))
    server.start()
    server.close()
    # Take the numbers the server just freed (its wake pipe, its pty), as any new file would.
    pipes = [os.pipe() for _ in range(4)]
    try:
        for r, _ in pipes:
            os.set_blocking(r, False)
        server.close()
        server.vanish()
        server.inject(b"1 PING*8C6F\n")
        server.reappear()
        server.close()
        for r, _ in pipes:
            try:
                got = os.read(r, 64)
            except BlockingIOError:
                got = b""
            assert got == b"", "a closed server wrote to a file descriptor it no longer owns"
        assert server.slave_path == ""
        assert not (tmp_path / "rig").exists()  # reappear after close opened no new pty
    finally:
        for fds in pipes:
            for fd in fds:
                os.close(fd)


def test_closing_a_server_that_never_started_frees_its_wake_pipe_once() -> None:
    before = _open_fds()
    server = PtyServer(FirmwareSim())
    server.close()
    server.close()
    assert _open_fds() == before


def _reappear(server: PtyServer, barrier: threading.Barrier) -> None:
    barrier.wait()
    server.reappear()


def test_concurrent_reappear_opens_one_pty(tmp_path) -> None:
    with PtyServer(FirmwareSim(), link_path=str(tmp_path / "rig")) as server:
        for _ in range(20):
            server.vanish()
            fds = _open_fds()
            barrier = threading.Barrier(8)
            threads = [threading.Thread(target=_reappear, args=(server, barrier)) for _ in range(8)]
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
            assert len(_open_fds() - fds) == 2  # one master, one slave
            assert os.path.realpath(tmp_path / "rig") == server.slave_path
