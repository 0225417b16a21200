"""Recording pairs from any source into a pairs folder that ``file://`` reads back.

Layout: ``left/NNNN.png``, ``right/NNNN.png`` (NNNN = 0000, 0001, ... in recording order) and
``frames.csv`` with ``name, seq, t_left, t_right, skew_s, verge_left, verge_right`` (times in
seconds on the ``time.time()`` clock, verge steps empty when unknown). Images are written under a
hidden temporary name and renamed, and every ``frames.csv`` row is flushed, so a reader never sees
half a pair.
"""

from __future__ import annotations

import csv
import os
import time
from pathlib import Path

import cv2
import numpy as np

from hw.cameras.base import FramePair, SourceClosed, StereoSource
from hw.cameras.pairs import FRAMES_COLUMNS, FRAMES_CSV, frames_csv_row
from hw.closing import Closing


class Recorder(Closing):
    """Writes pairs into a new (or empty) pairs folder; a context manager.

    Attributes:
        directory: the pairs folder.
        count: pairs written so far.
    """

    def __init__(self, directory: str | Path, *, ext: str = "png") -> None:
        """Create ``directory`` (and ``left/``, ``right/``).

        Args:
            directory: the folder; it may exist but must not hold a recording already.
            ext: image format, ``"png"`` (lossless, default) or another ``cv2.imwrite`` extension.

        Raises:
            FileExistsError: the folder already holds a ``frames.csv`` or pairs.
            OSError: the folder cannot be created or written.
        """
        self.directory = Path(directory)
        self.ext = ext.lstrip(".").lower()
        self.count = 0
        left, right = self.directory / "left", self.directory / "right"
        csv_path = self.directory / FRAMES_CSV
        if csv_path.exists() or any(d.is_dir() and any(d.iterdir()) for d in (left, right)):
            raise FileExistsError(f"{self.directory} already holds a recording")
        left.mkdir(parents=True, exist_ok=True)
        right.mkdir(exist_ok=True)
        self._csv_file = csv_path.open("w", newline="")
        self._csv = csv.writer(self._csv_file)
        self._csv.writerow(FRAMES_COLUMNS)
        self._csv_file.flush()

    def _write_image(self, path: Path, image: np.ndarray) -> None:
        temporary = path.with_name(f".{path.stem}.tmp.{self.ext}")
        try:
            ok = cv2.imwrite(str(temporary), image)
        except cv2.error as exc:
            raise OSError(f"cannot write {path}: {exc}") from None
        if not ok:
            raise OSError(f"cannot write {path} (unsupported format or disk full?)")
        os.replace(temporary, path)

    def write(self, pair: FramePair) -> str:
        """Write one pair; returns its name in the folder (``"0000"``, ``"0001"``, ...)."""
        if self._csv_file.closed:
            raise ValueError(f"recorder for {self.directory} is closed")
        name = f"{self.count:04d}"
        row = frames_csv_row(name, pair.seq, pair.t_left, pair.t_right, pair.verge_steps)
        self._write_image(self.directory / "left" / f"{name}.{self.ext}", pair.left)
        self._write_image(self.directory / "right" / f"{name}.{self.ext}", pair.right)
        self._csv.writerow(row)
        self._csv_file.flush()
        self.count += 1
        return name

    def record(
        self,
        source: StereoSource,
        *,
        pairs: int | None = None,
        duration_s: float | None = None,
    ) -> int:
        """Copy pairs from ``source`` until ``pairs`` are written, ``duration_s`` has passed or the
        source ends; returns how many were written by this call (``SourceError`` propagates)."""
        written = 0
        end = None if duration_s is None else time.monotonic() + duration_s
        while pairs is None or written < pairs:
            if end is not None and time.monotonic() >= end:
                break
            try:
                pair = source.read()
            except SourceClosed:
                break
            self.write(pair)
            written += 1
        return written

    def close(self) -> None:
        """Close ``frames.csv``; idempotent."""
        self._csv_file.close()
