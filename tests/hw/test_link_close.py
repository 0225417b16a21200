"""``SerialLink.close`` while its reader thread is stuck opening the port: the port it opens late
is closed at once, and the link stays closed. The port is pyserial's own ``loop://`` class behind
a test URL whose reopening waits for a gate."""

from __future__ import annotations

import logging
import sys
import threading
import types
from typing import ClassVar

import pytest
import serial
from serial.urlhandler import protocol_loop

from hw.serial import link as link_module
from hw.serial.link import SerialLink

PATIENCE_S = 10.0
"""Upper bound when waiting for something that should happen (a guard against hangs)."""


class GatedPort(protocol_loop.Serial):
    """``loop://`` whose first open is immediate and whose later opens wait for ``gate``; reads
    fail while ``unplugged`` is set."""

    opened: ClassVar[list[GatedPort]] = []
    gate = threading.Event()
    waiting = threading.Event()
    unplugged = threading.Event()

    def open(self) -> None:
        if GatedPort.opened:
            GatedPort.waiting.set()
            assert GatedPort.gate.wait(PATIENCE_S)
        GatedPort.opened.append(self)
        super().open()

    def from_url(self, url: str) -> None:
        super().from_url("loop://")  # the loop class accepts its own scheme only

    def read(self, size: int = 1) -> bytes:
        if GatedPort.unplugged.is_set():
            raise serial.SerialException("unplugged")
        return super().read(size)


@pytest.fixture
def gated_url(monkeypatch: pytest.MonkeyPatch) -> str:
    package = types.ModuleType("vergecal_test_ports")
    package.__path__ = []
    handler = types.ModuleType("vergecal_test_ports.protocol_gated")
    handler.Serial = GatedPort  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, package.__name__, package)
    monkeypatch.setitem(sys.modules, handler.__name__, handler)
    monkeypatch.setattr(serial, "protocol_handler_packages", [package.__name__])
    GatedPort.opened = []
    for event in (GatedPort.gate, GatedPort.waiting, GatedPort.unplugged):
        event.clear()
    return "gated://"


def test_a_port_opened_after_close_is_closed_and_the_link_stays_down(
    gated_url: str, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setattr(link_module, "_JOIN_TIMEOUT_S", 0.1)
    link = SerialLink(gated_url, ping_interval_s=None, reconnect_interval_s=0.01)
    link.start()
    assert link.connected
    GatedPort.unplugged.set()  # the reader loses the port and tries to reopen it
    assert GatedPort.waiting.wait(PATIENCE_S)
    with caplog.at_level(logging.WARNING, logger="hw.serial.link"):
        link.close()  # the reader is inside serial_for_url: the join times out
    assert "did not stop" in caplog.text
    GatedPort.unplugged.clear()
    GatedPort.gate.set()  # the reopening completes after close()
    reader = link._thread
    assert reader is not None
    reader.join(PATIENCE_S)
    assert not reader.is_alive()
    assert len(GatedPort.opened) == 2
    assert not GatedPort.opened[1].is_open  # closed again at once
    assert not link.connected
    assert link.stats.reconnects == 0
