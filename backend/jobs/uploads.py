"""Uploaded pairs folders: a zip or tar archive checked, matched into pairs and stored as a dataset.

A browser's folder upload (the folder's files, each named by its path) is checked the same way
(``store_files``). An archive holds a pairs folder (``left/NAME.ext`` + ``right/NAME.ext``, or
``leftNN.ext`` + ``rightNN.ext``; ``hw.cameras.pairs``), at its top or inside one folder. Refused,
with nothing stored: something that is not a zip or tar archive; a member whose path is absolute,
climbs out with ``..``, or is a link or a device; a file named like an image that is not one
(checked by its first bytes, not only its name); a file that is neither an image, nor the
folder's metadata (``frames.csv``, ``steps.json``, ``truth.json``), nor a text document
(``SKIPPED_EXTENSIONS``: ``.yml``, ``.json``, ``.xml``, ``.txt``, ``.md``, ``.csv`` ...); more
than ``max_bytes`` once unpacked or ``MAX_FILES`` files; an image without a partner of the same
name; no pair at all. Hidden files and ``__MACOSX/`` are skipped silently; text documents (a
shared folder's ``calibration.yml``, ``stereo_calib.xml``, a README) are skipped and listed in
the answer (``Upload.skipped``), not stored. The dataset
names each file by its path inside the pairs folder (``left01.jpg``, ``left/0001.png``); label
images of the pairs' left views, ``masks/NAME.png`` (as ``vergecal sim capture --target pipes``
writes them, for the maris underwater job), are kept too.
"""

from __future__ import annotations

import io
import logging
import tarfile
import tempfile
import zipfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from calib_store import blobs
from calib_store.db import Store
from hw.cameras.pairs import IMAGE_EXTENSIONS, scan_pairs

log = logging.getLogger(__name__)

MAX_FILES = 5000
"""Files an archive may hold."""

METADATA_FILES = frozenset({"frames.csv", "steps.json", "truth.json"})
"""Files of a pairs folder kept beside its images (``hw.cameras.pairs``)."""

SKIPPED_EXTENSIONS = frozenset(
    {".yml", ".yaml", ".json", ".xml", ".txt", ".md", ".csv", ".log", ".ini", ".toml"}
)
"""Text documents that are plainly not pairs (a calibration, notes): skipped and listed."""

MASKS = "masks"
"""The subfolder of per-pair label images ``masks/NAME.png`` (kept beside the pairs)."""

_MAGIC = (b"\x89PNG", b"\xff\xd8\xff", b"BM", b"II*\x00", b"MM\x00*", b"P1", b"P2", b"P3")
_MAGIC_PNM = (b"P4", b"P5", b"P6")


class UploadError(ValueError):
    """An archive that cannot be taken; one line naming the member and what is wrong.

    Attributes:
        status: the HTTP status it deserves (400, or 413 for too large).
    """

    def __init__(self, message: str, *, status: int = 400) -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class Upload:
    """A stored pairs folder.

    Attributes:
        dataset_id: the store's dataset holding its files.
        pairs: the pair names, sorted naturally.
        files: the dataset's file names.
        layout: ``"subfolders"`` or ``"side_by_side"``.
        skipped: the uploaded text documents left out (``SKIPPED_EXTENSIONS``), by their
            path in the upload.
    """

    dataset_id: int
    pairs: list[str]
    files: list[str]
    layout: str
    skipped: tuple[str, ...] = ()


def is_image_bytes(data: bytes) -> bool:
    """True when ``data`` starts like a PNG, JPEG, BMP, TIFF, PNM or WebP file."""
    if data.startswith(_MAGIC + _MAGIC_PNM):
        return True
    return data[:4] == b"RIFF" and data[8:12] == b"WEBP"


def _members(data: bytes, max_bytes: int) -> Iterator[tuple[str, bytes]]:
    """(path, bytes) of every regular file of a zip or tar archive, links and devices refused."""
    if zipfile.is_zipfile(io.BytesIO(data)):
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            infos = archive.infolist()
            _check_count(len(infos))
            _check_total(sum(i.file_size for i in infos), max_bytes)
            for info in infos:
                if info.is_dir():
                    continue
                if (info.external_attr >> 16) & 0o170000 == 0o120000:
                    raise UploadError(f"{info.filename}: a symbolic link (only files are taken)")
                yield info.filename, archive.read(info)
        return
    try:
        tar = tarfile.open(fileobj=io.BytesIO(data), mode="r:*")
    except (tarfile.TarError, EOFError, OSError):
        raise UploadError("not a zip or tar archive (a .zip, .tar, .tar.gz or .tgz)") from None
    with tar:
        try:
            tar_members = tar.getmembers()
        except (tarfile.TarError, EOFError, OSError) as exc:
            raise UploadError(f"a broken tar archive: {exc}") from None
        _check_count(len(tar_members))
        _check_total(sum(m.size for m in tar_members if m.isfile()), max_bytes)
        for member in tar_members:
            if member.isdir():
                continue
            if not member.isfile():
                raise UploadError(f"{member.name}: a link or device (only files are taken)")
            stream = tar.extractfile(member)
            if stream is None:
                raise UploadError(f"{member.name}: cannot be read")
            yield member.name, stream.read()


def _check_count(count: int) -> None:
    if count > MAX_FILES:
        raise UploadError(f"the archive holds {count} entries, at most {MAX_FILES} are taken")


def _check_total(total: int, max_bytes: int) -> None:
    if total > max_bytes:
        raise UploadError(
            f"the files hold {total} bytes, more than the limit of {max_bytes}",
            status=413,
        )


def _safe_path(name: str) -> PurePosixPath | None:
    """The member's relative path; None for a file to skip (hidden, ``__MACOSX``).

    Raises:
        UploadError: an absolute path, a ``..`` component or a backslash.
    """
    if "\\" in name or name.startswith("/") or (len(name) > 1 and name[1] == ":"):
        raise UploadError(f"{name}: an absolute or Windows path (refused)")
    path = PurePosixPath(name)
    parts = [p for p in path.parts if p not in ("", ".")]
    if ".." in parts:
        raise UploadError(f"{name}: a path that climbs out of the archive (refused)")
    if not parts or parts[0] == "__MACOSX" or any(p.startswith(".") for p in parts):
        return None
    return PurePosixPath(*parts)


def read_archive(data: bytes, *, max_bytes: int) -> tuple[dict[str, bytes], list[str]]:
    """The files of the pairs folder in an archive (``pairs_folder``).

    Raises:
        UploadError: see the module docstring.
    """
    return pairs_folder(_members(data, max_bytes))


def pairs_folder(members: Iterable[tuple[str, bytes]]) -> tuple[dict[str, bytes], list[str]]:
    """Check the files of an uploaded folder (path, bytes).

    Returns:
        Path inside the pairs folder -> bytes, and the text documents skipped (their paths in
        the upload, sorted).

    Raises:
        UploadError: see the module docstring.
    """
    files: dict[PurePosixPath, bytes] = {}
    skipped: list[str] = []
    for name, content in members:
        path = _safe_path(name)
        if path is None:
            continue
        if path.suffix.lower() in IMAGE_EXTENSIONS:
            if not is_image_bytes(content):
                raise UploadError(f"{name}: named like an image but it is not one")
        elif path.name not in METADATA_FILES:
            if path.suffix.lower() in SKIPPED_EXTENSIONS:
                skipped.append(str(path))
                continue
            raise UploadError(
                f"{name}: not an image (only images and {_metadata()} are taken; text "
                f"documents {', '.join(sorted(SKIPPED_EXTENSIONS))} are skipped)"
            )
        if path in files:
            raise UploadError(f"{name}: given twice")
        files[path] = content
    if not files:
        raise UploadError("the upload holds no images")
    tops = {p.parts[0] for p in files}
    if len(tops) == 1 and all(len(p.parts) > 1 for p in files):
        top = next(iter(tops))
        if top.lower() not in ("left", "right"):  # one folder around the pairs folder
            files = {PurePosixPath(*p.parts[1:]): c for p, c in files.items()}
    return {str(p): c for p, c in files.items()}, sorted(skipped)


def _is_mask(name: str, pairs: set[str]) -> bool:
    """``masks/NAME.png``, the label image of pair NAME's left view (pipes, for maris)."""
    path = PurePosixPath(name)
    return str(path.parent) == MASKS and path.suffix.lower() == ".png" and path.stem in pairs


def _metadata() -> str:
    return ", ".join(sorted(METADATA_FILES))


def store_upload(store: Store, data: bytes, *, max_bytes: int, notes: str = "") -> Upload:
    """Check an archive of a pairs folder and store its files as one dataset.

    Args:
        store: the calibration store.
        data: the archive's bytes (zip, tar, tar.gz, tar.bz2, tar.xz).
        max_bytes: the most the files may hold once unpacked, bytes.
        notes: the dataset's notes.

    Raises:
        UploadError: see the module docstring; nothing is stored.
    """
    if len(data) > max_bytes:
        raise UploadError(
            f"the archive is {len(data)} bytes, more than the limit of {max_bytes}", status=413
        )
    files, skipped = read_archive(data, max_bytes=max_bytes)
    return store_folder(store, files, notes=notes, skipped=skipped)


def store_files(
    store: Store, members: list[tuple[str, bytes]], *, max_bytes: int, notes: str = ""
) -> Upload:
    """Check the files of an uploaded folder (a browser's folder upload: path, bytes) and store
    them as one dataset, as ``store_upload`` does an archive's.

    Raises:
        UploadError: see the module docstring; nothing is stored.
    """
    _check_count(len(members))
    _check_total(sum(len(content) for _, content in members), max_bytes)
    files, skipped = pairs_folder(members)
    return store_folder(store, files, notes=notes, skipped=skipped)


def store_folder(
    store: Store, files: dict[str, bytes], *, notes: str = "", skipped: Iterable[str] = ()
) -> Upload:
    """Match checked files (``pairs_folder``) into pairs and store them as one dataset.

    Args:
        store: the calibration store.
        files: path inside the pairs folder -> bytes.
        notes: the dataset's notes.
        skipped: the upload's files left out (reported in ``Upload.skipped``).

    Raises:
        UploadError: an image without a partner, or no pair.
    """
    with tempfile.TemporaryDirectory(prefix="vergecal-upload-") as tmp:
        root = Path(tmp)
        for name, content in files.items():
            path = root / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(content)
        listing = scan_pairs(root)
    if listing.unmatched:
        names = [str(p.relative_to(root)) for p in listing.unmatched]
        more = f" and {len(names) - 5} more" if len(names) > 5 else ""
        raise UploadError(
            f"images without a partner of the same name: {', '.join(names[:5])}{more}"
        )
    if not listing.pairs:
        raise UploadError(
            "no image pairs: a pairs folder holds left/NAME + right/NAME, or leftNN + rightNN"
        )
    paired = {str(p.relative_to(root)) for _, left, right in listing.pairs for p in (left, right)}
    pair_set = {name for name, _, _ in listing.pairs}
    kept = {
        n: c
        for n, c in files.items()
        if n in paired or n in METADATA_FILES or _is_mask(n, pair_set)
    }
    with store.transaction() as session:
        dataset = blobs.put_dataset(session, store.blobs_dir, kept, notes=notes)
        dataset_id = dataset.id
    log.info("stored upload: dataset %d, %d pairs", dataset_id, len(listing.pairs))
    return Upload(
        dataset_id=dataset_id,
        pairs=[name for name, _, _ in listing.pairs],
        files=sorted(kept),
        layout=listing.layout,
        skipped=tuple(skipped),
    )
