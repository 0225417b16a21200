"""The point cloud's open3d work in a child process, so it never holds the service's GIL.

open3d holds Python's GIL for the whole of ``voxel_down_sample`` and
``remove_statistical_outlier`` (0.1-1 s at half to full size), which would stall every thread of
the service, the event loop included. ``CloudWorker`` runs ``clean_cloud`` in a child process
(``CHILD``, started on first use) and talks to it over its stdin
and stdout: each message is an 8-byte big-endian length and a pickle (``(points, colours,
settings)`` there, ``(points, colours)`` or an error string back). A plain child process, not
``multiprocessing``: that would re-run the parent's main script in the child. A worker that dies,
answers garbage or takes longer than ``timeout_s`` is killed and replaced on the next call.
"""

from __future__ import annotations

import logging
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
from typing import IO, Any

import numpy as np

from backend.live.messages import message_of
from backend.live.settings import CloudSettings

log = logging.getLogger(__name__)

HEADER = struct.Struct(">Q")
TIMEOUT_S = 60.0

CHILD = "import sys; from backend.live.cloud_worker import main; sys.exit(main())"
"""The child's program (not ``-m``: the package imports this module before it would run)."""


class CloudError(RuntimeError):
    """The cloud worker failed (died, timed out, or raised); one line."""


def clean_cloud(
    points: np.ndarray, colours: np.ndarray, settings: CloudSettings
) -> tuple[np.ndarray, np.ndarray]:
    """open3d's voxel down-sample and statistical outlier removal (in this process).

    Args:
        points: (N, 3) float32 points, metres.
        colours: (N, 3) uint8 RGB.
        settings: voxel size and outlier parameters.

    Returns:
        The kept points ((M, 3) float32) and their colours ((M, 3) uint8; a voxel's mean).
    """
    import open3d as o3d  # heavy: imported when a cloud is first built

    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(points.astype(np.float64))
    pcd.colors = o3d.utility.Vector3dVector(colours.astype(np.float64) / 255.0)
    if settings.voxel_m > 0:
        pcd = pcd.voxel_down_sample(settings.voxel_m)
    if settings.outlier_neighbours > 0 and len(pcd.points) > settings.outlier_neighbours:
        pcd, _ = pcd.remove_statistical_outlier(
            nb_neighbors=settings.outlier_neighbours, std_ratio=settings.outlier_std_ratio
        )
    return (
        np.asarray(pcd.points, dtype=np.float32),
        np.clip(np.rint(np.asarray(pcd.colors) * 255.0), 0, 255).astype(np.uint8),
    )


def _write(stream: IO[bytes], message: Any) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(HEADER.pack(len(data)) + data)
    stream.flush()


def _read_exactly(stream: IO[bytes], size: int) -> bytes:
    data = b""
    while len(data) < size:
        chunk = stream.read(size - len(data))
        if not chunk:
            raise EOFError("the other side closed the pipe")
        data += chunk
    return data


def _read(stream: IO[bytes]) -> Any:
    (size,) = HEADER.unpack(_read_exactly(stream, HEADER.size))
    return pickle.loads(_read_exactly(stream, size))  # from our own child process


class CloudWorker:
    """A child process running ``clean_cloud``; thread-safe (one call at a time).

    Args:
        timeout_s: longest wait for one answer, seconds.
    """

    def __init__(self, *, timeout_s: float = TIMEOUT_S) -> None:
        self._timeout_s = timeout_s
        self._lock = threading.Lock()
        self._process: subprocess.Popen[bytes] | None = None

    def clean(
        self, points: np.ndarray, colours: np.ndarray, settings: CloudSettings
    ) -> tuple[np.ndarray, np.ndarray]:
        """``clean_cloud`` in the child process.

        Raises:
            CloudError: the child died, timed out or raised (it is replaced on the next call).
        """
        with self._lock:
            process = self._process
            if process is None or process.poll() is not None:
                process = self._process = subprocess.Popen(
                    [sys.executable, "-c", CHILD],
                    stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE,
                )
            assert process.stdin is not None and process.stdout is not None
            try:
                _write(process.stdin, (points, colours, settings))
                ready, _, _ = select.select([process.stdout], [], [], self._timeout_s)
                if not ready:
                    raise TimeoutError(f"no answer in {self._timeout_s:g} s")
                answer = _read(process.stdout)
            except (OSError, EOFError, TimeoutError, pickle.UnpicklingError) as exc:
                self._kill()
                raise CloudError(f"the point cloud worker failed: {exc}") from None
            if isinstance(answer, str):
                raise CloudError(f"the point cloud worker failed: {answer}")
            kept_points, kept_colours = answer
            return kept_points, kept_colours

    def close(self) -> None:
        """Stop the child process (if started); the next call starts a new one."""
        with self._lock:
            self._kill()

    def _kill(self) -> None:
        process, self._process = self._process, None
        if process is None:
            return
        for stream in (process.stdin, process.stdout):
            if stream is not None:
                stream.close()
        try:
            process.wait(timeout=2)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def main() -> int:
    """The child's loop: read a request, answer it, until stdin closes (the parent is gone)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C of the service: the parent decides
    # answers go to the original stdout; whatever open3d prints goes to stderr instead
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    requests = sys.stdin.buffer
    while True:
        try:
            points, colours, settings = _read(requests)
        except EOFError:
            return 0
        try:
            answer: Any = clean_cloud(points, colours, settings)
        except Exception as exc:  # report to the parent, keep serving
            answer = message_of(exc)
        _write(answers, answer)
