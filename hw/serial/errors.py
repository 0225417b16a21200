"""Errors of the host serial drivers."""

from __future__ import annotations


class LinkError(Exception):
    """Base of every error of a ``SerialLink`` command."""


class LinkDown(LinkError):  # noqa: N818 (the name of the shared API)
    """The port is not open (never opened, vanished, or closed); ``reason`` says why."""


class LinkTimeout(LinkError):  # noqa: N818 (the name of the shared API)
    """No reply after the command and all its retransmissions."""


class CommandRejected(LinkError):  # noqa: N818 (the name of the shared API)
    """The controller answered ``NAK``; ``reason`` is the protocol's reason (e.g. ``limit``)."""

    def __init__(self, reason: str, command: str = "") -> None:
        super().__init__(f"{command} rejected: {reason}" if command else reason)
        self.reason = reason
        self.command = command
