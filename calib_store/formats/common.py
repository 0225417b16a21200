"""What the format modules share: the error, reading and writing files, checks of file fields."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from calib_store.calibration import MEDIA, CalibrationError, StereoParameters

FORMATS = ("opencv", "ros", "kalibr", "json")


class FormatError(CalibrationError):
    """A file cannot be imported or a document cannot be exported; names the file and the field."""


@contextlib.contextmanager
def about(path: Path | str) -> Iterator[None]:
    """Turn a ``CalibrationError`` raised inside into one ``FormatError`` prefixed with ``path``."""
    try:
        yield
    except FormatError:
        raise
    except CalibrationError as exc:
        raise FormatError(f"{path}: {exc}") from None


def read_text(path: Path) -> str:
    """The UTF-8 text of a file that must exist and not be empty."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise FormatError(f"{path}: the file does not exist") from None
    except IsADirectoryError:
        raise FormatError(f"{path}: is a folder, not a file") from None
    except OSError as exc:
        raise FormatError(f"{path}: cannot read the file: {exc.strerror or exc}") from None
    if not raw.strip():
        raise FormatError(f"{path}: the file is empty")
    if b"\x00" in raw:
        raise FormatError(f"{path}: not a text file (binary content)")
    try:
        return raw.decode("utf-8-sig")  # a byte-order mark is dropped
    except UnicodeDecodeError as exc:
        raise FormatError(f"{path}: not a text file (invalid UTF-8 at byte {exc.start})") from None


def load_yaml(text: str, path: Path, *, loader: type[yaml.SafeLoader] = yaml.SafeLoader) -> Any:
    """Parse YAML text; a syntax error becomes a ``FormatError`` with the line and column."""
    try:
        return yaml.load(text, Loader=loader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise FormatError(f"{path}: not valid YAML{where}: {exc.problem}") from None
    except yaml.YAMLError as exc:
        raise FormatError(f"{path}: not valid YAML: {exc}") from None


def mapping(value: Any, path: Path, name: str | None = None) -> dict[str, Any]:
    """A YAML mapping (the whole file when ``name`` is None)."""
    if not isinstance(value, dict):
        what = f"field '{name}'" if name else "the top level"
        raise FormatError(f"{path}: {what} must be a mapping")
    return value


def umask_mode(*, folder: bool = False) -> int:
    """The mode ``open``/``mkdir`` would give a new file (0o666) or folder (0o777) under the umask.

    ``mkstemp``/``mkdtemp`` create 0o600/0o700 whatever the umask; chmod their result to this.
    """
    mask = os.umask(0o022)
    os.umask(mask)
    return (0o777 if folder else 0o666) & ~mask


def make_temp_folder(parent: Path, *, prefix: str, suffix: str = "") -> Path:
    """A new temporary folder in ``parent`` with the umask's mode (not ``mkdtemp``'s 0o700)."""
    tmp = Path(tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=parent))
    tmp.chmod(umask_mode(folder=True))
    return tmp


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder, fsync, rename.

    The file gets the umask's mode (0o666 & ~umask), as ``open`` would give it.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            os.fchmod(out.fileno(), umask_mode())
            out.write(text)
            out.flush()
            os.fsync(out.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def dump_yaml(data: dict[str, Any]) -> str:
    """Block-style YAML with flow-style number lists; floats written exactly (``repr``)."""
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)


def require_pinhole(params: StereoParameters, fmt: str, path: Path) -> None:
    """Refuse a refractive model: only the json format can hold the flat ports."""
    if params.model != "pinhole":
        raise FormatError(
            f"cannot export to {path}: a refractive calibration (cameras behind flat ports) has "
            f"no {fmt} form: {fmt} holds pinhole cameras with lens distortion only, and the "
            "port's refraction is not a lens distortion (it depends on the distance of the point),"
            " so the file would give wrong distances; export it as json"
        )


def trimmed_distortion(
    dist: np.ndarray, keep: int, model: str, name: str, path: Path
) -> np.ndarray:
    """The first ``keep`` coefficients, refusing to drop a non-zero one.

    Args:
        dist: (N,) distortion coefficients, OpenCV order.
        keep: how many the format holds.
        model: the format's distortion model, for the message ("kalibr's radtan model").
        name: the field (e.g. "left.dist"), for the message.
        path: the file being written, for the message.

    Raises:
        FormatError: "cannot export to PATH: kalibr's radtan model has no k3; this calibration
            has k3 = 0.163 (field 'left.dist'): export as opencv or json", never a silent drop.
    """
    dropped = dist[keep:]
    if np.any(dropped != 0.0):
        first = keep + int(np.flatnonzero(dropped)[0])
        coefficient = COEFFICIENTS[first]
        raise FormatError(
            f"cannot export to {path}: {model} has no {coefficient}; this calibration has "
            f"{coefficient} = {float(dist[first])!r} (field '{name}', coefficient {first + 1}; "
            f"the format holds {', '.join(COEFFICIENTS[:keep])}): export as opencv or json, "
            "which hold it (dropping it would change the camera model)"
        )
    return dist[:keep]


COEFFICIENTS = (
    "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y",
)  # fmt: skip
"""OpenCV's names of the distortion coefficients, in order."""


def padded_distortion(dist: np.ndarray) -> np.ndarray:
    """Four coefficients (k1 k2 p1 p2) padded with k3 = 0 to OpenCV's five; others unchanged."""
    return np.append(dist, 0.0) if len(dist) == 4 else dist


def projection_translation(P: np.ndarray) -> np.ndarray:
    """The translation ``t`` of a (3, 4) projection matrix ``P = K' [I | t]``, in metres.

    ``K'`` is the upper-triangular left 3x3 block (the rectified camera matrix), so
    ``t = K'^-1 P[:, 3]``; for a horizontal rectified pair ``t = (P[0, 3] / fx', 0, 0)``.
    """
    return np.linalg.solve(P[:, :3], P[:, 3])


def check_projection(P: np.ndarray, name: str) -> None:
    """Refuse a (3, 4) array that is not a rectified projection ``K' [I | t]``.

    Raises:
        CalibrationError: naming the field ``name``.
    """
    K = P[:, :3]
    if not (K[0, 0] > 0 and K[1, 1] > 0 and K[1, 0] == 0 and P[2].tolist() == [0, 0, 1, 0]):
        raise CalibrationError(
            f"field '{name}' must be a rectified projection matrix K' [I | t] (positive focal "
            "lengths, last row 0 0 1 0)"
        )


def resolve_medium(found: Any, asked: str | None, name: str) -> tuple[str, bool]:
    """The medium of an imported file.

    Args:
        found: what the file says (None when it does not say).
        asked: what the caller says (None: "air" when the file does not say).
        name: the field that holds it, for the message.

    Returns:
        The medium, and whether the file held it.

    Raises:
        CalibrationError: an unknown medium, or one that contradicts ``asked``.
    """
    if found is None:
        return asked or "air", False
    if found not in MEDIA:
        raise CalibrationError(f"field '{name}' must be one of {', '.join(MEDIA)}, got {found!r}")
    if asked is not None and asked != found:
        raise CalibrationError(f"field '{name}' says {found!r} but {asked!r} was asked for")
    return str(found), True


def rectification(params: StereoParameters) -> tuple[np.ndarray, ...]:
    """``R1, R2, P1, P2, Q`` of ``cv2.stereoRectify`` (``CALIB_ZERO_DISPARITY``, ``alpha = 1``).

    Returns:
        (3, 3) R1, R2 (raw to rectified camera frames), (3, 4) P1, P2, (4, 4) Q, float64.
    """
    R1, R2, P1, P2, Q, _roi1, _roi2 = cv2.stereoRectify(
        params.left.K,
        params.left.dist,
        params.right.K,
        params.right.dist,
        params.image_size,
        params.R_right_left,
        params.T_right_left.reshape(3, 1),
        flags=cv2.CALIB_ZERO_DISPARITY,
        alpha=1.0,
    )
    return tuple(np.asarray(m, dtype=np.float64) for m in (R1, R2, P1, P2, Q))
