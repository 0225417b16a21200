"""The WebSocket protocol of ``vergecal serve``: uvicorn's, without a false ERROR on a refusal.

A WebSocket without a valid token is refused before the handshake with an HTTP 401 and a JSON
body (the ASGI ``websocket.http.response`` extension, ``backend.auth.middleware``). Uvicorn's
``websockets-sansio`` implementation sends that response correctly but does not mark the
handshake as done, so when the application returns it logs ``ERROR: ASGI callable returned
without completing handshake.`` for every refusal (the ``wsproto`` implementation marks it;
upstream: Kludex/uvicorn pull request 3138). This subclass marks it once the denial's last
body part is sent; the refusal itself is logged by uvicorn at INFO (``"WebSocket /api/ws/live
?token=***" 401``).
"""

from __future__ import annotations

from uvicorn._types import ASGISendEvent
from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol


class WebSocketProtocol(WebSocketsSansIOProtocol):
    """Uvicorn's sans-I/O WebSocket protocol; a sent denial response ends the handshake."""

    async def send(self, message: ASGISendEvent) -> None:
        """Send as uvicorn does; after a denial's last body part, the handshake is complete."""
        await super().send(message)
        if message["type"] == "websocket.http.response.body" and not message.get("more_body"):
            self.handshake_complete = True
