"""``SerialLink`` over a real pty with real pyserial: replies, retransmission, timeouts, callbacks,
the heartbeat, and the port vanishing and coming back."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable

import pytest

from hw.protocol.framing import Message
from hw.serial import (
    CommandRejected,
    FirmwareSim,
    LinkDown,
    LinkTimeout,
    SerialLink,
    serve_sim,
    simulated_link,
)
from hw.serial.link import resolve_url

PATIENCE_S = 10.0
"""Upper bound when waiting for something that should happen (a guard against hangs, not a spec)."""


def eventually(condition: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + PATIENCE_S
    while not condition():
        assert time.monotonic() < deadline, f"never happened: {what}"
        time.sleep(0.02)


def test_a_command_gets_the_ack_of_its_own_seq(tmp_path) -> None:
    # No heartbeat: a PING of its own between the two commands would take a seq too.
    with simulated_link(link_path=str(tmp_path / "rig"), ping_interval_s=None) as (server, link):
        assert link.connected
        first = link.command("PING")
        second = link.command("MOVE", "L", 2)
        assert first.type == "ACK" and first.args[1] == "PING"
        assert second.args[1] == "MOVE"
        assert (int(second.args[0]) - int(first.args[0])) % 65536 == 1  # +1 per line sent
        assert server.sim.targets == (2, 0)


def test_a_nak_raises_command_rejected_with_its_reason() -> None:
    with simulated_link() as (_, link):
        with pytest.raises(CommandRejected) as err:
            link.command("GOTO", "L", 9)
        assert err.value.reason == "limit"
        with pytest.raises(CommandRejected) as err:
            link.command("FLY")
        assert err.value.reason == "unknown"
        with pytest.raises(ValueError):
            link.command("MOVE", "L", "3 4")  # cannot be framed: never sent


def test_a_lost_ack_is_retransmitted_and_not_carried_out_twice() -> None:
    # no heartbeat: a PING's ACK could take the dropped place (a CI run saw it under load)
    with simulated_link(ack_timeout_s=0.2, ping_interval_s=None) as (server, link):
        server.drop_to_host(1, "ACK")
        ack = link.command("MOVE", "R", 3)
        assert ack.args[1] == "MOVE"
        assert link.stats.retransmits == 1
        assert server.sim.targets == (0, 3)  # once, not 6


def test_no_reply_at_all_is_a_timeout_after_the_retries() -> None:
    # no heartbeat: a PING's ACK could take one of the three drops (a CI run saw it under load)
    with simulated_link(ack_timeout_s=0.1, retries=2, ping_interval_s=None) as (server, link):
        server.drop_to_host(3, "ACK")
        with pytest.raises(LinkTimeout):
            link.command("MOVE", "L", 1)
        stats = link.stats
        assert (stats.retransmits, stats.timeouts) == (2, 1)
        assert server.sim.targets == (1, 0)
        assert link.command("PING").type == "ACK"  # a new seq, carried out normally


def test_subscribers_get_tel_and_events_and_a_failing_one_does_not_stop_the_reader() -> None:
    got: list[Message] = []

    def broken(msg: Message) -> None:
        raise RuntimeError("a subscriber bug")

    with simulated_link() as (_, link):
        link.subscribe(broken)
        link.subscribe(got.append)
        eventually(lambda: sum(m.type == "TEL" for m in got) >= 3, "three TEL lines")
        assert link.command("STATUS").type == "ACK"
        eventually(lambda: any(m.type == "STA" for m in got), "an STA line")
        assert link.stats.callback_errors >= 3
        assert all(m.type not in ("ACK", "NAK") for m in got)


def test_the_heartbeat_keeps_the_watchdog_quiet() -> None:
    got: list[Message] = []
    with simulated_link(ping_interval_s=0.5) as (server, link):
        link.subscribe(got.append)
        eventually(lambda: server.now_s() > 3.0, "three seconds of idling")
        assert link.stats.pings >= 4
        assert server.sim.state == "IDLE"
        assert not any(m.type == "EVT" and m.args == ("WDOG",) for m in got)


def test_a_missing_port_is_link_down_with_the_reason(tmp_path) -> None:
    with pytest.raises(LinkDown, match="cannot open"):
        SerialLink(str(tmp_path / "nothing")).start()
    link = SerialLink(str(tmp_path / "nothing"))
    link.start(require_port=False)
    try:
        assert not link.connected
        with pytest.raises(LinkDown):
            link.command("PING")
    finally:
        link.close()


def test_a_link_started_before_its_port_connects_when_it_appears(tmp_path) -> None:
    path = str(tmp_path / "later")
    link = SerialLink(path, reconnect_interval_s=0.05)
    link.start(require_port=False)
    try:
        with serve_sim(link_path=path):
            eventually(lambda: link.connected, "the link connects")
            assert link.command("PING").type == "ACK"
    finally:
        link.close()


def test_the_port_vanishing_and_returning(tmp_path) -> None:
    path = str(tmp_path / "by-id-rig")
    with simulated_link(link_path=path, reconnect_interval_s=0.1) as (server, link):
        link.command("GOTO", "L", 2)
        server.vanish()
        vanished = time.time()
        assert not os.path.exists(path)
        eventually(lambda: not link.connected, "the link notices")
        with pytest.raises(LinkDown):
            link.command("PING")
        time.sleep(1.0)
        server.reappear()
        returned = time.time()
        eventually(lambda: link.connected, "the link reconnects")
        stats = link.stats
        assert stats.reconnects == 1
        (gap,) = stats.gaps
        outage = returned - vanished
        assert outage - 0.1 <= gap.duration_s <= outage + 1.0
        ack = link.command("GOTO", "L", -2)
        assert ack.args[1] == "GOTO"
        assert server.sim.targets == (-2, 0)


def test_serial_urls_and_pyserial_urls() -> None:
    assert resolve_url("/dev/ttyUSB0", 115200) == ("/dev/ttyUSB0", 115200, "/dev/ttyUSB0")
    assert resolve_url("serial:///dev/ttyUSB0?baud=9600", 115200) == (
        "/dev/ttyUSB0",
        9600,
        "/dev/ttyUSB0",
    )
    assert resolve_url("loop://", 115200) == ("loop://", 115200, None)
    with pytest.raises(ValueError):
        resolve_url("serial://?baud=9600", 115200)
    with pytest.raises(ValueError):
        resolve_url("serial:///dev/ttyUSB0?baud=fast", 115200)


def test_a_serial_url_opens_the_pty() -> None:
    with serve_sim(FirmwareSim()) as server:
        with SerialLink(f"serial://{server.slave_path}?baud=57600") as link:
            assert link.command("STATUS").type == "ACK"


def test_a_loop_url_talks_to_itself() -> None:
    # pyserial's loop:// echoes what is sent: the link sees its own command lines, which are not
    # replies, so a command times out; nothing crashes and the lines are counted as received.
    got: list[Message] = []
    with SerialLink("loop://", ack_timeout_s=0.05, retries=0, ping_interval_s=None) as link:
        link.subscribe(got.append)
        with pytest.raises(LinkTimeout):
            link.command("PING")
        eventually(lambda: len(got) == 1, "the echo")
    assert got[0].type == "PING"


def test_wait_heard_tells_a_talking_controller_from_a_silent_port() -> None:
    with simulated_link() as (_, link):
        assert link.wait_heard(PATIENCE_S)
    master, slave = os.openpty()  # a port where nobody answers
    try:
        with SerialLink(os.ttyname(slave), ping_interval_s=None) as link:
            assert not link.wait_heard(0.3)
    finally:
        os.close(master)
        os.close(slave)


def test_a_command_in_flight_when_the_port_vanishes_gets_link_down(tmp_path) -> None:
    with simulated_link(link_path=str(tmp_path / "rig"), ack_timeout_s=1.0) as (server, link):
        server.drop_to_host(10, "ACK")  # the command waits for a reply that never comes
        errors: list[BaseException] = []

        def send() -> None:
            try:
                link.command("PING")
            except Exception as exc:
                errors.append(exc)

        def commands_sent() -> int:
            stats = link.stats
            return stats.lines_tx - stats.pings

        before = commands_sent()
        sender = threading.Thread(target=send)
        sender.start()
        eventually(lambda: commands_sent() > before, "the command is on its way")
        server.vanish()
        sender.join(PATIENCE_S)
        assert [type(e) for e in errors] == [LinkDown]
