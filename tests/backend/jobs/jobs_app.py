"""Helpers of the job tests: archives of pairs folders, uploads, waiting for a job."""

from __future__ import annotations

import io
import tarfile
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

POLL_S = 0.02
HANG_S = 300.0
"""A job test gives up after this long (a hang guard, not a performance limit)."""


def zip_folder(folder: Path, *, prefix: str = "", only: str = "*.jpg") -> bytes:
    """A zip of the files of ``folder`` matching ``only``, under ``prefix`` in the archive."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for path in sorted(folder.glob(only)):
            archive.write(path, prefix + path.name)
    return buffer.getvalue()


def zip_tree(folder: Path) -> bytes:
    """A zip of every file below ``folder`` (its subfolders too), named by their relative paths."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for path in sorted(p for p in folder.rglob("*") if p.is_file()):
            archive.write(path, str(path.relative_to(folder)))
    return buffer.getvalue()


def zip_of(files: dict[str, bytes]) -> bytes:
    """A deflated zip holding ``files`` (archive name -> bytes), names taken as they are."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in files.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def tar_of(files: dict[str, bytes], *, symlink: str | None = None) -> bytes:
    """A tar.gz holding ``files``, plus a symbolic link named ``symlink`` if given."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as archive:
        for name, data in files.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            archive.addfile(info, io.BytesIO(data))
        if symlink is not None:
            info = tarfile.TarInfo(symlink)
            info.type, info.linkname = tarfile.SYMTYPE, "/etc/passwd"
            archive.addfile(info)
    return buffer.getvalue()


def upload(
    client: httpx.Client, headers: dict[str, str], data: bytes, name: str = "pairs.zip"
) -> httpx.Response:
    """``POST /api/jobs/uploads`` with ``data`` as the multipart file."""
    return client.post("/api/jobs/uploads", files={"file": (name, data)}, headers=headers)


def stereo_job(
    client: httpx.Client, headers: dict[str, str], dataset: int, **extra: Any
) -> dict[str, Any]:
    """Queue a stereo job of OpenCV's 9x6 board (square 0.025 m) on ``dataset``."""
    body = {"kind": "stereo", "dataset": dataset, "board": "9x6", "square_m": 0.025, **extra}
    response = client.post("/api/jobs", json=body, headers=headers)
    assert response.status_code == 201, response.text
    job: dict[str, Any] = response.json()
    return job


def wait_job(
    client: httpx.Client,
    headers: dict[str, str],
    job_id: int,
    until: Callable[[dict[str, Any]], bool],
    what: str,
) -> dict[str, Any]:
    """Poll ``GET /api/jobs/{id}`` until ``until(job)``; the job."""
    deadline = time.monotonic() + HANG_S
    while True:
        job: dict[str, Any] = client.get(f"/api/jobs/{job_id}", headers=headers).json()
        if until(job):
            return job
        assert time.monotonic() < deadline, f"job {job_id} never got {what}: {job}"
        time.sleep(POLL_S)
