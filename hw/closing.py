"""``Closing``: the ``with`` block of everything in ``hw`` that owns a device, a pty or a file."""

from __future__ import annotations

from types import TracebackType
from typing import Self


class Closing:
    """Mixin: ``with obj:`` gives ``obj`` and calls ``obj.close()`` when the block ends.

    Subclasses define ``close`` (idempotent); one that must be started first overrides
    ``__enter__`` to start it.
    """

    def close(self) -> None:
        """Release what the object owns; calling it again does nothing."""
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
