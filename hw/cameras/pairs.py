"""The pairs-folder layout: finding the image pairs of a folder and their recorded metadata.

A pairs folder holds either ``left/NAME.ext`` and ``right/NAME.ext``, or ``leftNN.ext`` and
``rightNN.ext`` side by side (as OpenCV's stereo sample does); pairs match by NAME (``NN``), sorted
naturally (``2`` before ``10``). Hidden files (``.name``) are ignored. Optional metadata next to
the images:

- ``frames.csv`` (written by ``hw.cameras.recorder``): per pair ``name, seq, t_left, t_right,
  skew_s, verge_left, verge_right``;
- ``steps.json``: ``{"verge_steps": n | [l, r], "pairs": {"NAME": n | [l, r], ...}}`` (both keys
  optional);
- ``truth.json`` (written by ``vergecal sim capture``): its ``verge_steps`` and each view's
  ``verge_steps`` if present.

An integer ``n`` means the symmetric position ``(n, n)`` (``VERGE n`` from home). This module needs
no OpenCV, so the calibration commands can list a folder cheaply.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

log = logging.getLogger(__name__)

IMAGE_EXTENSIONS = frozenset(
    {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".pnm", ".webp"}
)
FRAMES_CSV = "frames.csv"
FRAMES_COLUMNS = ("name", "seq", "t_left", "t_right", "skew_s", "verge_left", "verge_right")
_SIDE_BY_SIDE = re.compile(r"^(left|right)(.+)$", re.IGNORECASE)
_DIGITS = re.compile(r"(\d+)")


def natural_key(name: str) -> tuple[Any, ...]:
    """Sort key that orders digit runs by value: ``"2" < "10"``, ``"img2" < "img10"``."""
    return tuple(
        (0, int(part), part) if part.isdigit() else (1, part.lower(), part)
        for part in _DIGITS.split(name)
        if part
    )


@dataclass(frozen=True)
class PairListing:
    """The pairs of a folder.

    Attributes:
        pairs: (name, left_path, right_path), sorted naturally by name.
        unmatched: image files with no partner (or a duplicate name), sorted.
        layout: ``"subfolders"`` (left/, right/), ``"side_by_side"`` (leftNN, rightNN) or
            ``"empty"``.
    """

    pairs: list[tuple[str, Path, Path]]
    unmatched: list[Path] = field(default_factory=list)
    layout: str = "empty"


@dataclass(frozen=True)
class NameListing:
    """The pairs among a pairs folder's file names (``match_names``): as ``PairListing``, with
    the files' relative ``/``-separated names instead of paths."""

    pairs: list[tuple[str, str, str]]
    unmatched: list[str] = field(default_factory=list)
    layout: str = "empty"


def _is_image_name(name: str) -> bool:
    """An image file by its extension; hidden files (e.g. a recorder's temporaries) are not."""
    return not name.startswith(".") and PurePosixPath(name).suffix.lower() in IMAGE_EXTENSIONS


def _by_name(files: list[tuple[str, str]], unmatched: list[str]) -> dict[str, str]:
    """Map name -> file; a name seen twice (e.g. 01.png and 01.jpg) is ambiguous: unmatched."""
    named: dict[str, str] = {}
    duplicate: set[str] = set()
    for name, file in sorted(files, key=lambda item: item[1]):
        if name in named:
            duplicate.add(name)
            unmatched.append(file)
        else:
            named[name] = file
    for name in duplicate:
        unmatched.append(named.pop(name))
    return named


def match_names(files: Iterable[str], *, subfolders: bool | None = None) -> NameListing:
    """The pairs among the files of a pairs folder, by their relative names alone (nothing read:
    a stored dataset's manifest, or a folder's listing).

    Args:
        files: ``/``-separated paths relative to the folder (``left/0001.png``, ``left01.jpg``).
        subfolders: whether the folder has ``left/`` and ``right/`` folders (None: when files lie
            in both).
    """
    paths = [PurePosixPath(f) for f in files]
    if subfolders is None:
        tops = {p.parts[0] for p in paths if len(p.parts) > 1}
        subfolders = {"left", "right"} <= tops
    unmatched: list[str] = []
    if subfolders:
        layout = "subfolders"
        sides: dict[str, list[tuple[str, str]]] = {"left": [], "right": []}
        for p in paths:
            if len(p.parts) == 2 and p.parts[0] in sides and _is_image_name(p.name):
                sides[p.parts[0]].append((PurePosixPath(p.name).stem, p.as_posix()))
    else:
        layout = "side_by_side"
        sides = {"left": [], "right": []}
        for p in paths:
            match = _SIDE_BY_SIDE.match(p.stem)
            if len(p.parts) == 1 and match and _is_image_name(p.name):
                sides[match.group(1).lower()].append((match.group(2), p.as_posix()))
    lefts, rights = _by_name(sides["left"], unmatched), _by_name(sides["right"], unmatched)
    names = sorted(lefts.keys() & rights.keys(), key=natural_key)
    unmatched.extend(lefts[n] for n in lefts.keys() - rights.keys())
    unmatched.extend(rights[n] for n in rights.keys() - lefts.keys())
    pairs = [(name, lefts[name], rights[name]) for name in names]
    if not pairs and not unmatched:
        layout = "empty"
    return NameListing(pairs, sorted(unmatched, key=natural_key), layout)


def scan_pairs(directory: str | Path) -> PairListing:
    """List the pairs of a pairs folder (either layout; subfolders win if both exist).

    Raises:
        FileNotFoundError: ``directory`` does not exist.
        NotADirectoryError: it is not a folder.
    """
    root = Path(directory)
    if not root.exists():
        raise FileNotFoundError(f"no such pairs folder: {root}")
    if not root.is_dir():
        raise NotADirectoryError(f"not a folder: {root}")
    left_dir, right_dir = root / "left", root / "right"
    subfolders = left_dir.is_dir() and right_dir.is_dir()
    folders = [left_dir, right_dir] if subfolders else [root]
    files = [p.relative_to(root).as_posix() for d in folders for p in d.iterdir() if p.is_file()]
    listing = match_names(files, subfolders=subfolders)
    return PairListing(
        [(name, root / left, root / right) for name, left, right in listing.pairs],
        [root / name for name in listing.unmatched],
        listing.layout,
    )


def find_pairs(directory: str | Path) -> list[tuple[str, Path, Path]]:
    """The (name, left_path, right_path) pairs of a folder, sorted naturally by name.

    Files without a partner are logged as a warning and left out (``scan_pairs`` lists them).
    """
    listing = scan_pairs(directory)
    if listing.unmatched:
        log.warning(
            "%s: %d image(s) without a partner: %s",
            directory,
            len(listing.unmatched),
            ", ".join(p.name for p in listing.unmatched),
        )
    return listing.pairs


@dataclass(frozen=True)
class PairMeta:
    """What a folder recorded about one pair (any field may be unknown).

    Attributes:
        t_left: capture time of the left image, seconds (``time.time()`` clock), or None.
        t_right: same for the right image, or None.
        verge_steps: (left, right) stepper positions, or None.
    """

    t_left: float | None = None
    t_right: float | None = None
    verge_steps: tuple[int, int] | None = None


def _steps(value: Any, where: str) -> tuple[int, int]:
    """``n`` -> (n, n); ``[l, r]`` -> (l, r); anything else: ``ValueError`` naming ``where``."""
    if isinstance(value, bool):
        raise ValueError(f"{where}: verge steps must be an integer or [left, right], got {value}")
    if isinstance(value, int):
        return (value, value)
    if (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    ):
        return (int(value[0]), int(value[1]))
    raise ValueError(f"{where}: verge steps must be an integer or [left, right], got {value!r}")


def _load_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: unreadable JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object")
    return data


def _optional_float(text: str) -> float | None:
    return float(text) if text.strip() else None


def _read_frames_csv(path: Path) -> dict[str, PairMeta]:
    meta: dict[str, PairMeta] = {}
    try:
        with path.open(newline="") as stream:
            for row_number, row in enumerate(csv.DictReader(stream), start=2):
                try:
                    left, right = row.get("verge_left") or "", row.get("verge_right") or ""
                    steps = (int(left), int(right)) if left.strip() and right.strip() else None
                    meta[row["name"]] = PairMeta(
                        _optional_float(row.get("t_left") or ""),
                        _optional_float(row.get("t_right") or ""),
                        steps,
                    )
                except (KeyError, TypeError, ValueError) as exc:
                    raise ValueError(f"{path}: bad row {row_number} ({exc})") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"{path}: unreadable ({exc})") from None
    return meta


def _steps_from_json(data: dict[str, Any], path: Path, per_pair: dict[str, Any]) -> dict[str, Any]:
    """Collect ``{"*": default, name: value}`` from a steps.json / truth.json document."""
    found: dict[str, Any] = {}
    if data.get("verge_steps") is not None:
        found["*"] = _steps(data["verge_steps"], f"{path}: verge_steps")
    for name, value in per_pair.items():
        if value is not None:
            found[str(name)] = _steps(value, f"{path}: steps of pair {name}")
    return found


def load_pair_meta(directory: str | Path, names: list[str]) -> dict[str, PairMeta]:
    """The recorded metadata of the named pairs of a folder (see the module docstring).

    Precedence: ``frames.csv``, then ``steps.json``, then ``truth.json``. Names without any
    metadata are left out.

    Raises:
        ValueError: a metadata file exists but is malformed (the message names it).
    """
    root = Path(directory)
    steps: dict[str, Any] = {}
    truth_path = root / "truth.json"
    if truth_path.is_file():
        truth = _load_json(truth_path)
        views = truth.get("views")
        views = views if isinstance(views, list) else []
        per_view = {
            v["name"]: v.get("verge_steps") for v in views if isinstance(v, dict) and "name" in v
        }
        steps.update(_steps_from_json(truth, truth_path, per_view))
    steps_path = root / "steps.json"
    if steps_path.is_file():
        doc = _load_json(steps_path)
        pairs = doc.get("pairs", {})
        if not isinstance(pairs, dict):
            raise ValueError(f"{steps_path}: 'pairs' must be an object of name -> steps")
        overrides = _steps_from_json(doc, steps_path, pairs)
        if "*" in overrides:  # a folder-wide value replaces truth.json's per-view ones too
            steps = {}
        steps.update(overrides)
    frames_path = root / FRAMES_CSV
    frames = _read_frames_csv(frames_path) if frames_path.is_file() else {}
    meta: dict[str, PairMeta] = {}
    for name in names:
        recorded = frames.get(name, PairMeta())
        verge = recorded.verge_steps or steps.get(name) or steps.get("*")
        if recorded == PairMeta() and verge is None:
            continue
        meta[name] = PairMeta(recorded.t_left, recorded.t_right, verge)
    return meta


def frames_csv_row(
    name: str,
    seq: int,
    t_left: float,
    t_right: float,
    verge_steps: tuple[int, int] | None,
) -> list[str]:
    """One ``frames.csv`` row in ``FRAMES_COLUMNS`` order (times with microsecond precision)."""
    left, right = ("", "") if verge_steps is None else (str(verge_steps[0]), str(verge_steps[1]))
    times = [t_left, t_right, t_right - t_left]
    if not all(math.isfinite(t) for t in times):
        raise ValueError(f"pair {name}: timestamps must be finite, got {t_left}, {t_right}")
    return [name, str(seq), *(f"{t:.6f}" for t in times), left, right]
