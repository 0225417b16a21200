"""What is wrong with the rig's hardware settings, and what to tell the person who set them.

Two kinds of problem are told apart. A **configuration error** (a malformed camera or serial
URL: unknown scheme, bad query, unknown option) cannot get better by waiting: ``check_urls``
finds it before anything starts, and ``vergecal serve`` refuses it (exit 2, one line). A
**hardware problem** (no such device, a folder that is not there yet, a port that answers
nothing or not the controller's protocol) may go away when someone plugs the device in: the
service keeps running, reports it in ``/api/health`` with what to check, and retries.

``probe`` tries each part once (``vergecal serve --check``).
"""

from __future__ import annotations

import importlib.util
import os
import time
from dataclasses import dataclass
from urllib.parse import parse_qs, urlsplit

from backend.config import Settings
from backend.sim_controller import is_simulated, parse_sim_url
from hw.cameras import check_url as check_camera_url
from hw.serial.link import resolve_url

CAMERAS_CHECK = (
    "check that both cameras are connected and powered, that this user may open them "
    "(group video), and VERGECAL_CAMERAS (docs/cameras.md)"
)
"""What to check when the cameras cannot be opened."""

PORT_CHECK = (
    "check the USB cable, the device path (ls /dev/serial/by-id/), that this user may open it "
    "(group dialout), and VERGECAL_SERIAL (docs/serial.md)"
)
"""What to check when the controller's port cannot be opened."""

PROTOCOL_CHECK = (
    "is this the canister controller's port, with the vergecal firmware (docs/firmware.md) "
    "at 115200 baud? (hw/protocol/PROTOCOL.md: the controller sends a TEL line every 200 ms)"
)
"""What to check when the port opens but what comes back is not the controller."""

SILENT_AFTER_S = 3.0
"""A port open this long without one good protocol line is not (or not yet) the controller."""

SERIAL_QUERY = frozenset({"baud"})
"""The query options a ``serial://`` URL may carry."""


class ConfigError(ValueError):
    """A camera or serial URL that is malformed; the message names the setting, one line."""


def check_urls(settings: Settings) -> None:
    """Refuse malformed hardware URLs without opening any device.

    Raises:
        ConfigError: ``VERGECAL_CAMERAS`` or ``VERGECAL_SERIAL`` is malformed (the message
            names the setting and what is wrong with it).
    """
    try:
        check_camera_url(settings.cameras)
    except ValueError as exc:
        raise ConfigError(f"VERGECAL_CAMERAS: {exc}") from None
    try:
        check_serial_url(settings.serial)
    except ValueError as exc:
        raise ConfigError(f"VERGECAL_SERIAL: {exc}") from None


def check_serial_url(url: str) -> None:
    """Refuse a controller URL that ``SerialLink`` could never open, whatever is plugged in.

    Accepted: ``"sim"`` or ``"sim?load=0.5&time_scale=10..."`` (``backend.sim_controller``), a
    device path, ``serial://PATH[?baud=N]`` and the URLs of pyserial's own handlers
    (``loop://``, ``socket://``, ``rfc2217://`` ...).

    Raises:
        ValueError: an unknown scheme, a ``serial://`` URL without a path, with an unknown
            option or with a baud rate that is not a positive integer; a simulator option that
            is unknown or out of range.
    """
    if is_simulated(url):
        parse_sim_url(url)
        return
    if not url.strip():
        raise ValueError("empty port: give a device path, serial:///dev/ttyUSB0 or 'sim'")
    if url.startswith("serial://"):
        unknown = sorted(set(parse_qs(urlsplit(url).query, keep_blank_values=True)) - SERIAL_QUERY)
        if unknown:
            raise ValueError(f"unknown option(s) {', '.join(unknown)} in {url!r} (known: baud)")
        _, baudrate, _ = resolve_url(url, 115200)
        if baudrate <= 0:
            raise ValueError(f"bad baud rate in {url!r}")
        return
    if "://" in url:
        scheme = url.split("://", 1)[0].lower()
        if not scheme.isidentifier() or not _pyserial_handler(scheme):
            raise ValueError(
                f"unknown port URL scheme {scheme}:// in {url!r} (use a device path, "
                "serial:///dev/ttyUSB0?baud=115200, 'sim', or a pyserial URL such as loop://)"
            )


def _pyserial_handler(scheme: str) -> bool:
    try:
        return importlib.util.find_spec(f"serial.urlhandler.protocol_{scheme}") is not None
    except (ImportError, ValueError):
        return False


def device_path(url: str) -> str | None:
    """The local device file a controller URL names (watched for existence), or None."""
    if is_simulated(url):
        return None
    try:
        return resolve_url(url, 115200)[2]
    except ValueError:
        return None


def port_problem(url: str, reason: str) -> str:
    """The health detail of a controller port that is not open: what is wrong, what to check."""
    path = device_path(url)
    if path is not None and not os.path.exists(path):
        reason = f"no such device {path}"
    return f"{url}: {reason}; retrying; {PORT_CHECK}"


def silent_problem(url: str, *, silent_s: float, bad_lines: int) -> str:
    """The health detail of an open port from which no good protocol line came."""
    heard = f"{bad_lines} line(s) that are not the vergecal protocol" if bad_lines else "nothing"
    return (
        f"{url}: the port is open but no controller answers (in {silent_s:.0f} s: {heard}); "
        f"{PROTOCOL_CHECK}"
    )


FOLDER_CHECK = "check that the folder exists and holds left/right pairs (docs/cameras.md)"
"""What to check when a ``file://`` source cannot be read."""


def camera_problem(url: str, reason: str) -> str:
    """The health detail of cameras that cannot be opened or read."""
    check = FOLDER_CHECK if url.startswith("file://") else CAMERAS_CHECK
    what = reason if reason.startswith(url) else f"{url}: {reason}"
    return f"{what}; retrying; {check}"


@dataclass(frozen=True)
class Probe:
    """One part tried once.

    Attributes:
        part: ``cameras`` or ``controller``.
        ok: it worked.
        detail: what was tried and, when not ok, what is wrong and what to check.
    """

    part: str
    ok: bool
    detail: str


def probe(settings: Settings, *, timeout_s: float = SILENT_AFTER_S) -> list[Probe]:
    """Try the cameras (open, read one pair) and the controller (open, hear one line) once.

    Args:
        settings: ``cameras`` and ``serial``; the URLs must have passed ``check_urls``.
        timeout_s: how long to wait for the first pair and the controller's first line, seconds.
    """
    return [
        _probe_cameras(settings.cameras, timeout_s),
        _probe_controller(settings.serial, timeout_s),
    ]


def _probe_cameras(url: str, timeout_s: float) -> Probe:
    from hw.cameras import SourceClosed, SourceError, open_source

    started = time.monotonic()
    try:
        with open_source(url) as source:
            pair = source.read(timeout=timeout_s)
    except (SourceError, SourceClosed, OSError) as exc:
        return Probe("cameras", False, camera_problem(url, str(exc)).replace("; retrying", ""))
    h, w = pair.left.shape[:2]
    took = time.monotonic() - started
    return Probe("cameras", True, f"{url}: a {w}x{h} pair in {took:.1f} s")


def _probe_controller(url: str, timeout_s: float) -> Probe:
    from hw.serial.errors import LinkDown
    from hw.serial.link import SerialLink

    if is_simulated(url):
        return Probe(
            "controller", True, f"{url}: the firmware simulator (started with the service)"
        )
    link = SerialLink(url)
    try:
        link.start()
    except LinkDown as exc:
        return Probe("controller", False, port_problem(url, str(exc)).replace("; retrying", ""))
    try:
        if link.wait_heard(timeout_s):
            return Probe("controller", True, f"{url}: the controller answers")
        detail = silent_problem(url, silent_s=timeout_s, bad_lines=link.stats.bad_total)
        return Probe("controller", False, detail)
    finally:
        link.close()
