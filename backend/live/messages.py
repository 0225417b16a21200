"""The one line a user is shown for an exception: its message, never its Python class name."""

from __future__ import annotations


def message_of(exc: BaseException) -> str:
    """The first line of ``exc``'s message (its class name only when the message is empty).

    A ``ValueError("the right camera must sit to the right ...")`` is shown as "the right camera
    must sit to the right ...", not "ValueError: the right camera ..."; the log keeps the class
    and the traceback for whoever debugs it.
    """
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
