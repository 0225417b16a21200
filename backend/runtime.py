"""The rig as the service sees it: the camera source and the canister controller, kept running.

``RigRuntime`` owns the stereo source (``hw.cameras``) and the serial link to the controller
(``hw.serial``), or, by default, the simulated rig and the firmware simulator on a
pseudo-terminal, wired together so the simulated cameras turn when the simulated steppers do.
Hardware that is missing or broken never stops the service: each part records what is wrong
and what to check (``status()``, ``backend.hardware_checks``) and keeps retrying; a watcher
thread logs one line each time a part breaks or works again. A malformed URL is a configuration
error instead: the camera thread reports it and stops trying (``vergecal serve`` refuses it
before the app starts).

A bad pair from working cameras (a size change, left and right of different shapes, a blank
image: ``hw.cameras.BadFrameError`` or all zero) is refused and counted, and the cameras are
read on: the newest pair stays the last good one and the status says what came instead, until
a good pair returns. Cameras that fail (the source raises or ends) are closed and reopened every
``CAMERA_RETRY_S``. ``camera_faults()`` counts both, for the live pipeline's status.
"""

from __future__ import annotations

import datetime
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import cv2

from backend.config import Settings
from backend.hardware_checks import (
    SILENT_AFTER_S,
    camera_problem,
    check_serial_url,
    port_problem,
    silent_problem,
)
from backend.sim_controller import is_simulated, make_sim, parse_sim_url
from hw.cameras import FramePair, open_source
from hw.cameras.base import BadFrameError, SourceClosed, SourceError, StereoSource
from hw.serial.errors import LinkDown
from hw.serial.firmware_sim import FirmwareSim
from hw.serial.link import SerialLink
from hw.serial.pty_server import PtyServer
from hw.serial.stepper import StepperController
from hw.serial.telemetry import TelemetryReader, TelemetrySample

log = logging.getLogger(__name__)

CAMERA_RETRY_S = 2.0
CAMERA_TIMEOUT_S = 5.0
"""A read that gets no pair this long fails the cameras (they are reopened), seconds."""
STALE_AFTER_S = 5.0
WATCH_INTERVAL_S = 0.5
"""The watcher thread looks at each part this often, seconds."""
JPEG_QUALITY = 85


@dataclass(frozen=True)
class PartStatus:
    """Health of one part of the rig.

    Attributes:
        ok: working now.
        detail: what it is (URL, device) and, when not ok, what is wrong.
    """

    ok: bool
    detail: str


@dataclass(frozen=True)
class CameraFaults:
    """What went wrong with the cameras since the service started.

    Attributes:
        bad_frames: pairs the cameras delivered and the runtime refused (wrong size, left and
            right of different shapes, a blank image).
        failures: times the cameras failed: the source raised or ended, or could not be opened.
        detail: the last fault, one line ("" before any).
    """

    bad_frames: int = 0
    failures: int = 0
    detail: str = ""


class RigRuntime:
    """Cameras and controller of one rig, started with the service and stopped with it.

    Args:
        settings: ``cameras`` (a source URL) and ``serial`` (a port URL, or ``"sim"`` or
            ``"sim?load=0.5&..."`` for the firmware simulator: ``backend.sim_controller``).
    """

    def __init__(self, settings: Settings) -> None:
        self._settings = settings
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._latest: FramePair | None = None
        self._faults = CameraFaults()
        self._bad_in_a_row = 0
        self._camera_status = PartStatus(False, f"{settings.cameras}: opening")
        self._serial_status = PartStatus(False, f"{settings.serial}: not started")
        self._serial_problem = ""
        self._rx_seen = -1
        self._rx_since = time.monotonic()
        self._was_connected = False
        self._logged: dict[str, PartStatus] = {}
        self._camera_thread: threading.Thread | None = None
        self._watch_thread: threading.Thread | None = None
        self._pty: PtyServer | None = None
        self.sim: FirmwareSim | None = None
        """The built-in firmware simulator (``serial`` = ``sim[?options]``), else None."""
        self.link: SerialLink | None = None
        self.stepper: StepperController | None = None
        self.telemetry: TelemetryReader | None = None
        self._shutdown_since: float | None = None
        self.shutdown_rule: Callable[[], str | None] | None = None
        """The alarm rule the service last sent ``SHUTDOWN`` for (set by the monitor), or None."""

    # -- life cycle -------------------------------------------------------------------------------

    def start(self) -> None:
        """Start the controller link and the camera thread; failures are recorded, not raised."""
        self._start_serial()
        thread = threading.Thread(target=self._camera_loop, name="cameras", daemon=True)
        thread.start()
        self._camera_thread = thread
        self._watch_thread = threading.Thread(
            target=self._watch_loop, name="rig watch", daemon=True
        )
        self._watch_thread.start()

    def stop(self) -> None:
        """Stop the camera thread, the link and the simulator (if any)."""
        self._stop.set()
        for thread in (self._camera_thread, self._watch_thread):
            if thread is not None:
                thread.join(timeout=5)
        if self.link is not None:
            self.link.close()
        if self._pty is not None:
            self._pty.close()

    def _start_serial(self) -> None:
        url = self._settings.serial
        try:
            if is_simulated(url):
                self.sim = make_sim(parse_sim_url(url))
                self._pty = PtyServer(self.sim)
                self._pty.start()
                url = self._pty.device_path
            else:
                check_serial_url(url)
        except OSError as exc:
            self._serial_status = PartStatus(False, f"firmware simulator: {exc}")
            return
        except ValueError as exc:  # a malformed URL: nothing to retry
            self._serial_status = PartStatus(
                False, f"{url}: configuration error: {exc}; fix VERGECAL_SERIAL and restart"
            )
            return
        link = SerialLink(url)
        try:
            link.start()
            simulated = self._pty is not None
            self._serial_status = PartStatus(
                True, f"firmware simulator on {url}" if simulated else url
            )
        except LinkDown as exc:  # a missing port must not stop the service: keep trying
            self._serial_problem = str(exc)
            self._serial_status = PartStatus(False, port_problem(url, str(exc)))
            link = SerialLink(url)
            link.start(require_port=False)
        self.link = link
        self.stepper = StepperController(link)
        self.telemetry = TelemetryReader(link)
        self.telemetry.subscribe(self._on_sample)

    def _on_sample(self, sample: TelemetrySample) -> None:
        """Note when the controller entered ``SHUTDOWN`` (it latches until its reset)."""
        with self._lock:
            if sample.state != "SHUTDOWN":
                self._shutdown_since = None
            elif self._shutdown_since is None:
                self._shutdown_since = sample.t_host_s

    # -- cameras ----------------------------------------------------------------------------------

    def _steps(self) -> tuple[int, int]:
        return self.stepper.positions if self.stepper is not None else (0, 0)

    def _open_cameras(self) -> StereoSource:
        url = self._settings.cameras
        if url.startswith("sim://"):
            return open_source(url, steps=self._steps)
        return open_source(url)

    def _camera_loop(self) -> None:
        url = self._settings.cameras
        while not self._stop.is_set():
            try:
                with self._open_cameras() as source:
                    self._camera_status = PartStatus(True, url)
                    while not self._stop.is_set():
                        self._read_pair(source)
            except SourceClosed:
                self._camera_failed(camera_problem(url, "the source ended"))
            except ValueError as exc:  # a malformed URL or option: waiting will not fix it
                self._camera_failed(
                    f"{url}: configuration error: {exc}; fix VERGECAL_CAMERAS and restart"
                )
                return
            except (SourceError, OSError) as exc:
                self._camera_failed(camera_problem(url, str(exc)))
            except Exception as exc:  # a bug or a library error: report it, never die silently
                log.exception("camera source failed")
                self._camera_failed(camera_problem(url, f"{type(exc).__name__}: {exc}"))
            self._stop.wait(CAMERA_RETRY_S)

    def _read_pair(self, source: StereoSource) -> None:
        """Read one pair: keep it as the newest, or refuse and count it when it is garbage."""
        try:
            pair = source.read(timeout=CAMERA_TIMEOUT_S)
        except BadFrameError as exc:
            self._bad_frame(str(exc).removeprefix(f"{source.url}: "))
            return
        blank = [side for side in ("left", "right") if not getattr(pair, side).any()]
        if blank:
            which = "both images are" if len(blank) == 2 else f"the {blank[0]} image is"
            self._bad_frame(f"{which} blank (every pixel 0)")
            return
        with self._lock:
            self._latest = pair
            if self._bad_in_a_row:
                self._bad_in_a_row = 0
                self._camera_status = PartStatus(True, self._settings.cameras)

    def _bad_frame(self, reason: str) -> None:
        url = self._settings.cameras
        with self._lock:
            self._bad_in_a_row += 1
            count = self._bad_in_a_row
            self._faults = replace(
                self._faults, bad_frames=self._faults.bad_frames + 1, detail=f"bad frame: {reason}"
            )
            self._camera_status = PartStatus(
                False,
                f"{url}: {count} bad frame{'s' if count > 1 else ''} in a row, the last: {reason} "
                "(the last good pair is kept; reading on)",
            )

    def _camera_failed(self, detail: str) -> None:
        with self._lock:
            self._bad_in_a_row = 0
            self._faults = replace(self._faults, failures=self._faults.failures + 1, detail=detail)
            self._camera_status = PartStatus(False, detail)

    # -- the watcher ------------------------------------------------------------------------------

    def _watch_loop(self) -> None:
        while True:
            self._log_changes(self.status())
            if self._stop.wait(WATCH_INTERVAL_S):
                return

    def _log_changes(self, parts: dict[str, PartStatus]) -> None:
        """One log line when a part breaks, works again or is broken another way."""
        for name, part in parts.items():
            if part.detail.endswith(": opening"):
                continue  # the camera thread has not tried yet
            before = self._logged.get(name)
            if before is not None and before.ok == part.ok and _kind(before) == _kind(part):
                continue
            self._logged[name] = part
            if part.ok:
                log.info("%s: ok (%s)", name, part.detail)
            else:
                log.warning("%s: %s", name, part.detail)

    # -- what routes ask --------------------------------------------------------------------------

    def latest_pair(self) -> FramePair | None:
        """The newest frame pair, or None before the first one."""
        with self._lock:
            return self._latest

    def camera_faults(self) -> CameraFaults:
        """Bad frames refused and camera failures since the start, and the last of them."""
        with self._lock:
            return self._faults

    def latest_jpeg(self, side: str) -> bytes | None:
        """The newest ``"left"`` or ``"right"`` image as JPEG bytes; None before the first pair."""
        pair = self.latest_pair()
        if pair is None:
            return None
        image = pair.left if side == "left" else pair.right
        ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        return data.tobytes() if ok else None

    def status(self) -> dict[str, PartStatus]:
        """Health of each part: ``cameras`` and ``controller``."""
        camera = self._camera_status
        pair = self.latest_pair()
        age_s = time.time() - pair.t_left if pair is not None else 0.0
        if camera.ok and age_s > STALE_AFTER_S:
            camera = PartStatus(False, f"{camera.detail}: no frame for {age_s:.0f} s")
        return {"cameras": camera, "controller": self._controller_status()}

    def _controller_status(self) -> PartStatus:
        """The link's state: open and answering, open and silent (not the controller), or down."""
        link = self.link
        if link is None:
            return self._serial_status
        with self._lock:
            now = time.monotonic()
            connected = link.connected
            stats = link.stats
            if connected and (not self._was_connected or stats.lines_rx != self._rx_seen):
                self._rx_seen, self._rx_since = stats.lines_rx, now
            self._was_connected = connected
            silent_s = now - self._rx_since
        if not connected:
            if self._serial_status.ok:
                self._serial_problem = "disconnected, reconnecting"
            reason = self._serial_problem or "not connected"
            return PartStatus(False, port_problem(link.url, reason))
        if silent_s > SILENT_AFTER_S:
            bad = stats.bad_total
            return PartStatus(False, silent_problem(link.url, silent_s=silent_s, bad_lines=bad))
        if not self._serial_status.ok:
            self._serial_status = PartStatus(True, link.url)
        latched = self._shutdown_line()
        if latched is not None:
            return PartStatus(False, f"{self._serial_status.detail}: {latched}")
        return self._serial_status

    def _shutdown_line(self) -> str | None:
        """What a latched ``SHUTDOWN`` means and how to clear it, or None when not in it.

        The controller latches ``SHUTDOWN`` until it is reset (docs/firmware.md; the protocol has
        no command to leave it): a Nano resets when its port is opened, so a service restart
        clears it (the built-in simulator starts anew with the service), or a power-cycle.
        """
        with self._lock:
            since = self._shutdown_since
        if since is None:
            return None
        why = self._shutdown_why()
        if why == "host":
            rule = self.shutdown_rule() if self.shutdown_rule is not None else None
            cause = rule if rule is not None else "the service"
        elif why:
            cause = f"its own {why} threshold"
        else:
            cause = "an unknown cause"
        at = datetime.datetime.fromtimestamp(since, datetime.UTC).strftime("%H:%M UTC")
        return (
            f"SHUTDOWN latched by {cause} at {at}: motors off until the controller resets; "
            "restart the service (reopening the port resets it) or power-cycle the controller"
        )

    def _shutdown_why(self) -> str:
        """The reason of the last ``EVT SHUTDOWN`` (``host``, ``cpu``, ``rh`` ...), or ""."""
        reader = self.telemetry
        if reader is None:
            return ""
        for event in reversed(list(reader.events)):
            if event.args and event.args[0] == "SHUTDOWN":
                return event.args[1] if len(event.args) > 1 else ""
        return ""


def _kind(part: PartStatus) -> str:
    """A part's detail without its numbers: what a change of must be logged."""
    return "".join(c for c in part.detail if not c.isdigit())
