"""The 3D viewer as the service runs it: a viser server on its own port, fed by the pipeline.

``start_viewer`` is called by the app's lifespan. It never stops the service from starting: with
``viewer`` off, a port already in use, or any failure to start, the viewer is off and its status
(``GET /api/health``'s ``viewer``) and the log say why. viser itself would quietly move to the
next free port; that is refused here, since the dashboard embeds the viewer at the configured port.

The scene subscribes to the live pipeline like the WebSocket stream does (``LivePipeline.
subscribe``: its own thread, newest result only), so drawing never slows the pipeline.
"""

from __future__ import annotations

import logging
import socket
from dataclasses import dataclass
from typing import Any

import viser

from backend.config import Settings
from backend.live.pipeline import LivePipeline
from backend.live.results import LiveResult
from backend.live.subscribers import Subscription
from backend.viz.scene import RigScene

log = logging.getLogger(__name__)

WILDCARD_HOSTS = ("0.0.0.0", "::", "")
"""Bind addresses that are not an address a browser can use."""


@dataclass(frozen=True)
class ViewerStatus:
    """Whether the 3D viewer runs, and where.

    Attributes:
        enabled: the settings ask for it (``VERGECAL_VIEWER``).
        running: the viser server is up.
        host: the address it binds (the service's host).
        port: its port (the configured one; the bound one when configured as 0).
        detail: one line: where it is, or why it is off.
    """

    enabled: bool
    running: bool
    host: str
    port: int
    detail: str

    def url(self, request_host: str | None = None) -> str | None:
        """The viewer's address for a browser; None when it is not running.

        Args:
            request_host: the host name the browser used for the service, used when the
                viewer binds a wildcard address (0.0.0.0).
        """
        if not self.running:
            return None
        host = self.host if self.host not in WILDCARD_HOSTS else (request_host or "127.0.0.1")
        if ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{self.port}/"

    def as_dict(self, request_host: str | None = None) -> dict[str, Any]:
        """The JSON object of the status."""
        return {
            "enabled": self.enabled,
            "running": self.running,
            "port": self.port,
            "url": self.url(request_host),
            "detail": self.detail,
        }


class Viewer:
    """A running (or refused) viewer: the viser server, its scene and its subscription.

    Use ``start_viewer``; ``stop`` is idempotent.
    """

    def __init__(
        self,
        status: ViewerStatus,
        server: viser.ViserServer | None = None,
        scene: RigScene | None = None,
        subscription: Subscription[LiveResult] | None = None,
    ) -> None:
        self._status = status
        self.server = server
        self.scene = scene
        self._subscription = subscription

    def status(self) -> ViewerStatus:
        """Whether it runs, where, or why not."""
        return self._status

    def stop(self) -> None:
        """Unsubscribe from the pipeline and stop the viser server."""
        if self._subscription is not None:
            self._subscription.close()
            self._subscription = None
        if self.server is not None:
            self.server.stop()
            self.server = None
            s = self._status
            self._status = ViewerStatus(s.enabled, False, s.host, s.port, "stopped")


def port_in_use(host: str, port: int) -> bool:
    """Whether a TCP server on (``host``, ``port``) cannot bind (another one listens there)."""
    if port == 0:
        return False
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as asyncio's servers do
        try:
            probe.bind((host, port))
        except OSError:
            return True
    return False


def start_viewer(settings: Settings, pipeline: LivePipeline | None) -> Viewer:
    """Start the viewer of ``settings`` on ``settings.host:settings.viewer_port``.

    Args:
        settings: ``viewer``, ``viewer_port``, ``host``, ``deg_per_step``.
        pipeline: the live pipeline whose results it draws, or None (it is off: the panel says
            so).

    Returns:
        The viewer; its status says whether it runs. Never raises for a busy port or a failed
        start.
    """
    host, port = settings.host, settings.viewer_port
    if not settings.viewer:
        return Viewer(ViewerStatus(False, False, host, port, "off (VERGECAL_VIEWER=false)"))
    if port_in_use(host, port):
        return _refused(host, port, f"port {port} on {host} is in use")
    try:
        server = viser.ViserServer(host=host, port=port, label="vergecal", verbose=False)
    except Exception as exc:  # viser's start-up is someone else's code: report, keep serving
        return _refused(host, port, f"viser did not start: {type(exc).__name__}: {exc}")
    bound = server.get_port()
    if port != 0 and bound != port:  # lost a race for the port: viser moved on to another
        server.stop()
        return _refused(host, port, f"port {port} on {host} is in use (viser bound {bound})")
    scene = RigScene(server, deg_per_step=settings.deg_per_step)
    subscription = None
    if pipeline is None:
        scene.message("**vergecal** the live pipeline is off (VERGECAL_LIVE=false)")
    else:
        subscription = pipeline.subscribe(scene.show)
    log.info("3D viewer (viser) on http://%s:%d/", host, bound)
    status = ViewerStatus(True, True, host, bound, f"viser {viser.__version__} on {host}:{bound}")
    return Viewer(status, server, scene, subscription)


def _refused(host: str, port: int, why: str) -> Viewer:
    detail = f"{why}: the 3D viewer is off (set VERGECAL_VIEWER_PORT to a free port)"
    log.warning("3D viewer: %s", detail)
    return Viewer(ViewerStatus(True, False, host, port, detail))
