"""The rig as the service sees it: the camera source and the canister controller, kept running.

``RigRuntime`` owns the stereo source (``hw.cameras``) and the serial link to the controller
(``hw.serial``), or, by default, the simulated rig and the firmware simulator on a
pseudo-terminal, wired together so the simulated cameras turn when the simulated steppers do.
Hardware that is missing or broken never stops the service: each part records what is wrong
(``status()``) and keeps retrying.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

import cv2

from backend.config import SIMULATED, Settings
from hw.cameras import FramePair, open_source
from hw.cameras.base import SourceClosed, SourceError, StereoSource
from hw.serial.errors import LinkDown
from hw.serial.firmware_sim import FirmwareSim
from hw.serial.link import SerialLink
from hw.serial.pty_server import PtyServer
from hw.serial.stepper import StepperController
from hw.serial.telemetry import TelemetryReader

log = logging.getLogger(__name__)

CAMERA_RETRY_S = 2.0
STALE_AFTER_S = 5.0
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


class RigRuntime:
    """Cameras and controller of one rig, started with the service and stopped with it.

    Args:
        settings: ``cameras`` (a source URL) and ``serial`` (a port URL or ``"sim"``).
    """

    def __init__(self, settings: Settings) -> None:
        self._settings = settings
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._latest: FramePair | None = None
        self._camera_status = PartStatus(False, f"{settings.cameras}: not started")
        self._serial_status = PartStatus(False, f"{settings.serial}: not started")
        self._camera_thread: threading.Thread | None = None
        self._pty: PtyServer | None = None
        self.link: SerialLink | None = None
        self.stepper: StepperController | None = None
        self.telemetry: TelemetryReader | None = None

    # -- life cycle -------------------------------------------------------------------------------

    def start(self) -> None:
        """Start the controller link and the camera thread; failures are recorded, not raised."""
        self._start_serial()
        thread = threading.Thread(target=self._camera_loop, name="cameras", daemon=True)
        thread.start()
        self._camera_thread = thread

    def stop(self) -> None:
        """Stop the camera thread, the link and the simulator (if any)."""
        self._stop.set()
        if self._camera_thread is not None:
            self._camera_thread.join(timeout=5)
        if self.link is not None:
            self.link.close()
        if self._pty is not None:
            self._pty.close()

    def _start_serial(self) -> None:
        url = self._settings.serial
        try:
            if url == SIMULATED:
                self._pty = PtyServer(FirmwareSim())
                self._pty.start()
                url = self._pty.device_path
        except OSError as exc:
            self._serial_status = PartStatus(False, f"firmware simulator: {exc}")
            return
        link = SerialLink(url)
        try:
            link.start()
            label = "firmware simulator" if self._pty is not None else url
            self._serial_status = PartStatus(True, f"{label} on {url}")
        except LinkDown as exc:  # a missing port must not stop the service: keep trying
            log.warning("canister controller unavailable: %s", exc)
            self._serial_status = PartStatus(False, f"{url}: {exc}")
            link = SerialLink(url)
            link.start(require_port=False)
        self.link = link
        self.stepper = StepperController(link)
        self.telemetry = TelemetryReader(link)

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
                        pair = source.read(timeout=5.0)
                        with self._lock:
                            self._latest = pair
            except SourceClosed:
                self._camera_status = PartStatus(False, f"{url}: the source ended")
            except (SourceError, ValueError, OSError) as exc:
                log.warning("cameras: %s", exc)
                self._camera_status = PartStatus(False, f"{url}: {exc}")
            except Exception as exc:  # a bug or a library error: report it, never die silently
                log.exception("camera source failed")
                self._camera_status = PartStatus(False, f"{url}: {type(exc).__name__}: {exc}")
            self._stop.wait(CAMERA_RETRY_S)

    # -- what routes ask --------------------------------------------------------------------------

    def latest_pair(self) -> FramePair | None:
        """The newest frame pair, or None before the first one."""
        with self._lock:
            return self._latest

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
        serial = self._serial_status
        if self.link is not None:
            if self.link.connected and not serial.ok:
                serial = self._serial_status = PartStatus(True, self.link.url)
            elif not self.link.connected and serial.ok:
                serial = PartStatus(False, f"{serial.detail}: disconnected, reconnecting")
        camera = self._camera_status
        pair = self.latest_pair()
        age_s = time.time() - pair.t_left if pair is not None else 0.0
        if camera.ok and age_s > STALE_AFTER_S:
            camera = PartStatus(False, f"{camera.detail}: no frame for {age_s:.0f} s")
        return {"cameras": camera, "controller": serial}
