"""``file://DIR``: replay a pairs folder (see ``hw.cameras.pairs`` for the layout).

URL: ``file:///abs/dir`` or ``file://rel/dir`` (relative to the working directory), options
``fps`` (pacing, 0 = as fast as read), ``loop`` (1 = start over at the end) and ``skip_bad``
(1 = skip an unreadable pair with a warning instead of raising ``SourceError``).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from hw.cameras.base import DEFAULT_TIMEOUT_S, SourceClosed, SourceError, StereoSource
from hw.cameras.images import image_size_of, read_image
from hw.cameras.pairs import PairMeta, load_pair_meta, scan_pairs
from hw.cameras.urls import SourceUrl

log = logging.getLogger(__name__)

OPTIONS = ("fps", "loop", "skip_bad", "timeout")


class FolderSource(StereoSource):
    """Pairs read from a folder, in natural name order.

    Timestamps and verge steps come from the folder's ``frames.csv`` / ``steps.json`` /
    ``truth.json`` when they have them; a pair without recorded times gets ``time.time()`` at read
    for both images (skew 0).

    Attributes:
        directory: the folder.
        names: the pair names, in replay order.
        unmatched: image files without a partner (also logged as a warning at open).
        skipped: names of the pairs skipped as unreadable (only with ``skip_bad``).
        position: index into ``names`` of the next pair.
    """

    def __init__(
        self,
        directory: str | Path,
        *,
        url: str | None = None,
        fps: float = 0.0,
        loop: bool = False,
        skip_bad: bool = False,
        timeout_s: float = DEFAULT_TIMEOUT_S,
    ) -> None:
        """Open the folder; raises ``SourceError`` if it is missing, empty or its metadata is bad.

        Args:
            directory: the pairs folder.
            url: the URL to report (default ``file://`` + the absolute folder).
            fps: pairs per second to pace to; 0 = as fast as they are read.
            loop: start over after the last pair instead of raising ``SourceClosed``.
            skip_bad: skip pairs whose images cannot be read (warning, ``skipped``) instead of
                raising ``SourceError``.
            timeout_s: unused (reading a file does not hang); kept for a uniform interface.
        """
        self.directory = Path(directory)
        super().__init__(url or f"file://{self.directory.absolute()}", fps=fps, timeout_s=timeout_s)
        try:
            listing = scan_pairs(self.directory)
        except OSError as exc:
            raise SourceError(f"{self.url}: {exc}") from None
        self.unmatched = listing.unmatched
        if self.unmatched:
            log.warning(
                "%s: %d image(s) without a partner: %s",
                self.url,
                len(self.unmatched),
                ", ".join(str(p.relative_to(self.directory)) for p in self.unmatched),
            )
        if not listing.pairs:
            raise SourceError(
                f"{self.url}: no image pairs (left/NAME + right/NAME or leftNN + rightNN)"
            )
        self.loop = loop
        self.skip_bad = skip_bad
        self.skipped: list[str] = []
        self.position = 0
        self._pairs = listing.pairs
        self.names = [name for name, _, _ in listing.pairs]
        try:
            self._meta = load_pair_meta(self.directory, self.names)
        except ValueError as exc:
            raise SourceError(f"{self.url}: {exc}") from None
        self.image_size = self._first_size()

    def _first_size(self) -> tuple[int, int]:
        errors = []
        for name, left, _ in self._pairs:
            try:
                return image_size_of(str(left))
            except ValueError as exc:
                if not self.skip_bad:
                    raise SourceError(f"{self.url}: pair {name}: {exc}") from None
                errors.append(str(exc))
        raise SourceError(f"{self.url}: no readable image ({'; '.join(errors)})")

    def _read(
        self, timeout_s: float
    ) -> tuple[float, float, np.ndarray, np.ndarray, tuple[int, int] | None]:
        failures = 0
        while True:
            if self.position >= len(self._pairs):
                if not self.loop or failures >= len(self._pairs):
                    raise SourceClosed(f"{self.url}: end of folder ({len(self._pairs)} pairs)")
                self.position = 0
            name, left_path, right_path = self._pairs[self.position]
            self.position += 1
            try:
                left, right = read_image(str(left_path)), read_image(str(right_path))
                if left.shape != right.shape:
                    raise ValueError(f"left is {left.shape}, right is {right.shape}")
            except ValueError as exc:
                if not self.skip_bad:
                    raise SourceError(f"{self.url}: pair {name}: {exc}") from None
                log.warning("%s: skipping pair %s: %s", self.url, name, exc)
                if name not in self.skipped:
                    self.skipped.append(name)
                failures += 1
                if failures >= len(self._pairs):
                    raise SourceError(f"{self.url}: no readable pair left") from None
                continue
            meta = self._meta.get(name, PairMeta())
            now = time.time()
            t_left = now if meta.t_left is None else meta.t_left
            t_right = t_left if meta.t_right is None else meta.t_right
            return t_left, t_right, left, right, meta.verge_steps


def open_url(url: SourceUrl, **kwargs: Any) -> FolderSource:
    """``file://DIR?fps=&loop=&skip_bad=`` -> ``FolderSource`` (keyword arguments override)."""
    directory, options = _parse(url)
    options.update(kwargs)
    return FolderSource(directory, url=url.url, **options)


def check_url(url: SourceUrl) -> None:
    """Raise ``ValueError`` if ``open_url`` would refuse ``url`` as malformed; opens nothing."""
    _parse(url)


def _parse(url: SourceUrl) -> tuple[str, dict[str, Any]]:
    url.check_options(OPTIONS)
    directory = url.single_target(what="folder path")
    options: dict[str, Any] = {
        "fps": url.get_float("fps", 0.0, minimum=0.0),
        "loop": url.get_bool("loop", False),
        "skip_bad": url.get_bool("skip_bad", False),
        "timeout_s": url.get_float("timeout", DEFAULT_TIMEOUT_S, minimum=1e-3),
    }
    return directory, options
