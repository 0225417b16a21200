"""``vergecal store``: list, show, diff, approve, activate, roll back, retire, export, import,
back up, restore and check the calibration store (thin shell over ``calib_store``).

The data directory is ``--data-dir``, else ``VERGECAL_DATA_DIR``, else ``./var``;
``VERGECAL_DATABASE_URL`` points the database elsewhere (blobs stay in the data directory). The
environment is read here, never in ``calib_store``. Each sub-command takes ``--json`` (one JSON
value on stdout: an array for ``list``, ``history`` and ``lineage``, an object otherwise); every
error is one line and exit 2, and a failed command has changed nothing. A failed ``integrity``
check is a result, not an error: its problems are listed (stderr, or the JSON on stdout), exit 2.
"""

from __future__ import annotations

import argparse
import datetime
import getpass
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from backend.cli.errors import CliError, OneLineParser
from backend.versions import DEFAULT_RIG, FORMATS, KINDS, METHODS, STATES

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from calib_store.db import Store

DEFAULT_DATA_DIR = "./var"


def add_parser(commands: Any) -> None:
    """Add ``store`` and its sub-commands to the top-level sub-parser action ``commands``."""
    store = commands.add_parser(
        "store",
        help="calibration versions: list, diff, activate, roll back, export, import, back up",
        description="Manage the calibration versions of the service's data directory.",
        parents=[_data_dir_parser(default=None)],
    )
    # The sub-commands' own --data-dir leaves the namespace alone unless given (SUPPRESS), so
    # ``store --data-dir D list`` keeps D and ``store list --data-dir D`` works as before.
    common = _data_dir_parser(default=argparse.SUPPRESS)
    common.add_argument("--json", action="store_true", help="print the result as JSON")
    who = argparse.ArgumentParser(add_help=False)
    who.add_argument(
        "--by", type=_user_name, help="user name recorded in the audit log (default: login name)"
    )
    slot = argparse.ArgumentParser(add_help=False)
    slot.add_argument("--rig", default=DEFAULT_RIG, help=f"rig name (default: {DEFAULT_RIG})")
    slot.add_argument("--kind", default="stereo", choices=KINDS, help="(default: stereo)")
    slot.add_argument("--medium", default="air", choices=("air", "water"), help="(default: air)")

    sub = store.add_subparsers(dest="store_command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True

    def command(name: str, run: Callable[..., Any], text: str, *parents: Any) -> Any:
        parser = sub.add_parser(name, help=text, description=text, parents=[common, *parents])
        parser.set_defaults(run=lambda args: _run(args, run))
        return parser

    listing = command("list", _list, "list versions (filters optional)")
    listing.add_argument("--rig", help="only this rig's versions")
    listing.add_argument("--kind", choices=KINDS, help="only this kind")
    listing.add_argument("--medium", choices=("air", "water"), help="only this medium")
    listing.add_argument("--state", choices=STATES, help="only this state")
    listing.add_argument("--method", choices=METHODS, help="how a stereo version was made")
    listing.add_argument(
        "--limit", type=_positive_int, metavar="N", help="only the newest N (after the filters)"
    )
    listing.add_argument(
        "--since",
        type=_since,
        metavar="DATE",
        help="only versions created on or after DATE (2026-12-01 or 2026-12-01T14:00, UTC)",
    )
    listing.add_argument(
        "--until",
        type=_until,
        metavar="DATE",
        help="only versions created before DATE (a bare date: up to the end of that day)",
    )
    command("show", _show, "one version with its parameters, metrics and lineage").add_argument(
        "id", type=int, help="version id"
    )
    diff = command(
        "diff",
        _diff,
        "range change, parameters and metrics from version A (the reference) to B",
    )
    diff.add_argument("a", type=int, metavar="A", help="the reference version's id")
    diff.add_argument("b", type=int, metavar="B", help="the version compared with it")
    command("approve", _approve, "approve a draft", who).add_argument(
        "id", type=int, help="the draft's version id"
    )
    activate = command(
        "activate",
        _activate,
        "make a version the active one of its rig, kind and medium (a draft is approved first); "
        "the previous active one is retired",
        who,
    )
    activate.add_argument("id", type=int, help="version id")
    command("retire", _retire, "retire a version", who).add_argument(
        "id", type=int, help="version id"
    )
    command(
        "delete",
        _delete,
        "delete a draft that nothing derives from (and its dataset if no other version uses it; "
        "`store gc` then removes the blobs)",
        who,
    ).add_argument("id", type=int, help="the draft's version id")
    command(
        "rollback",
        _rollback,
        "re-activate the version that was active before the current one",
        who,
        slot,
    )
    command("history", _history, "activations and rollbacks of a rig, kind, medium", slot)
    command("lineage", _lineage, "a version and its ancestors").add_argument(
        "id", type=int, help="version id"
    )
    export = command("export", _export, "write a version's calibration in a format")
    export.add_argument("id", type=int, help="the id of the version to write")
    export.add_argument(
        "--format",
        required=True,
        choices=FORMATS,
        help="opencv, ros, kalibr: stereo only; json: every kind",
    )
    export.add_argument(
        "--out", required=True, type=Path, help="file (ros: folder) to write; a new one"
    )
    export.add_argument(
        "--force", action="store_true", help="replace an existing file (ros: its two files)"
    )
    imported = command(
        "import",
        _import,
        "validate a calibration file and store it as a draft version (the file itself kept as "
        "its dataset)",
        who,
    )
    imported.add_argument(
        "path",
        type=Path,
        help="calibration file (stereo in opencv/kalibr YAML or JSON, a verged model or a "
        "distance curve JSON) or a ros export folder",
    )
    imported.add_argument(
        "--rig", help=f"rig name (default: {DEFAULT_RIG}; with --parent, the parent's rig)"
    )
    imported.add_argument(
        "--parent",
        type=int,
        metavar="ID",
        help="the version this one derives from (e.g. a water calibration from its air one)",
    )
    imported.add_argument("--format", choices=FORMATS, help="(default: guessed from the content)")
    imported.add_argument(
        "--medium", choices=("air", "water"), help="for formats that do not record it"
    )
    imported.add_argument(
        "--verge-steps",
        type=int,
        metavar="S",
        help="the verge position (steps) the calibration holds for, when the file does not say "
        "(opencv, ros, kalibr never do; a json export does)",
    )
    imported.add_argument("--notes", default="", help="free text kept with the version")
    command(
        "backup", _backup, "online backup of the database and blobs to a new folder"
    ).add_argument("path", type=Path, help="the new folder (its parent must exist)")
    restore = command(
        "restore",
        _restore,
        "replace the store by a backup folder (checked whole first; a failure changes nothing)",
    )
    restore.add_argument("path", type=Path, help="a folder written by `vergecal store backup`")
    restore.add_argument("--force", action="store_true", help="overwrite a non-empty store")
    command("integrity", _integrity, "check the database, the blobs and the datasets")
    command(
        "gc",
        _gc,
        "remove blobs no dataset uses, and orphan files in blobs/ older than an hour "
        "(left by failed saves, or not blobs at all)",
    )


def _data_dir_parser(*, default: Any) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument(
        "--data-dir",
        type=Path,
        default=default,
        help=f"data directory: the database and blobs/ (default: $VERGECAL_DATA_DIR, else "
        f"{DEFAULT_DATA_DIR}); $VERGECAL_DATABASE_URL puts the database elsewhere",
    )
    return parser


def _user_name(text: str) -> str:
    """``--by``: a user name that is not blank."""
    if not text.strip():
        raise argparse.ArgumentTypeError("the user name must not be blank")
    return text


def _positive_int(text: str) -> int:
    """``--limit``: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be 1 or more, got {value}")
    return value


def _since(text: str, *, end_of_day: bool = False) -> datetime.datetime:
    """``--since``: an ISO date or date-time, UTC unless it says its offset."""
    from backend.versions.operations import parse_time

    try:
        return parse_time(text, end_of_day=end_of_day)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _until(text: str) -> datetime.datetime:
    """``--until``: as ``--since``; a bare date means up to the end of that day."""
    return _since(text, end_of_day=True)


CREATES_STORE = ("import", "restore")
"""The sub-commands that may create the store (in an existing parent folder); the others refuse
a data directory without one, so a mistyped ``--data-dir`` creates nothing."""


def _check_data_dir(data_dir: Path, command: str) -> None:
    """Refuse a data directory that holds no store (or, for import/restore, has no parent)."""
    from calib_store.db import BLOBS_DIR, DB_FILE

    if os.environ.get("VERGECAL_DATABASE_URL"):
        present = (data_dir / BLOBS_DIR).is_dir()  # the database is elsewhere: the blobs are here
    else:
        present = (data_dir / DB_FILE).is_file()
    if present:
        return
    if command not in CREATES_STORE:
        raise CliError(
            f"no store at {data_dir}: check --data-dir / $VERGECAL_DATA_DIR "
            "(`vergecal store import` or `restore` creates one)"
        )
    parent = data_dir.resolve().parent
    if not parent.is_dir():
        raise CliError(f"--data-dir: no such folder {parent} (the store's folder is not created)")


def _existing_parent(path: Path, option: str) -> None:
    """Refuse an output path whose folder does not exist (it is not created)."""
    parent = path.resolve().parent
    if not parent.is_dir():
        raise CliError(f"{option}: no such folder {parent}")


class FailedCheckError(Exception):
    """A check whose result is "not ok" (``integrity``): printed like a result, but exit 2.

    Not an error of the command: ``--json`` prints ``data`` on stdout, the text goes to stderr
    (a first line saying how many problems, then one line each).
    """

    def __init__(self, data: dict[str, Any], text: str) -> None:
        super().__init__(text)
        self.data, self.text = data, text


def _run(args: argparse.Namespace, run: Callable[..., Any]) -> int:
    """Open the store, run the sub-command, print its result; StoreError -> CliError."""
    from sqlalchemy.exc import DBAPIError, SQLAlchemyError

    from calib_store.db import StoreError

    data_dir = args.data_dir or Path(os.environ.get("VERGECAL_DATA_DIR") or DEFAULT_DATA_DIR)
    _check_data_dir(data_dir, args.store_command)
    try:
        data, text = run(args, data_dir)
    except FailedCheckError as failed:
        if args.json:
            print(json.dumps(failed.data, allow_nan=False))
        else:
            print(failed.text, file=sys.stderr)
        return 2
    except (StoreError, ValueError) as exc:  # FormatError is a ValueError
        message = _first_line(exc)
        if message.startswith("no rig named") and "rig" in vars(args):
            message += (
                ": give --rig NAME"
                if "store's rigs" in message
                else ": the store has no rigs yet (`store import` adds one)"
            )
        raise CliError(message) from None
    except SQLAlchemyError as exc:
        cause = exc.orig if isinstance(exc, DBAPIError) and exc.orig is not None else exc
        raise CliError(f"database error in {data_dir}: {_first_line(cause)}") from None
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        raise CliError(f"{where}{exc.strerror or exc}") from None
    if args.json:
        print(json.dumps(data, allow_nan=False))
    else:
        print(text)
    return 0


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _open(data_dir: Path) -> Store:
    from calib_store.db import open_store

    return open_store(data_dir, url=os.environ.get("VERGECAL_DATABASE_URL") or None)


def _in_transaction(data_dir: Path, work: Callable[[Session, Store], Any]) -> Any:
    store = _open(data_dir)
    try:
        with store.transaction() as session:
            return work(session, store)
    finally:
        store.close()


def _by(args: argparse.Namespace) -> str:
    if args.by is not None:
        return str(args.by)
    try:
        return getpass.getuser()
    except (OSError, KeyError):
        return "unknown"


def _line(version: dict[str, Any]) -> str:
    parent = f" parent {version['parent']}" if version["parent"] is not None else ""
    method = f" ({version['method']})" if version["method"] else ""
    return (
        f"{version['id']:>5}  {version['rig']}  {version['kind']}{method}  {version['medium']}  "
        f"{version['state']:<8}  {version['created_at']}  {version['created_by']}{parent}"
    )


def _list(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.versions import operations

    def work(session: Session, _store: Store) -> list[dict[str, Any]]:
        return operations.list_rows(
            session,
            rig=args.rig,
            kind=args.kind,
            medium=args.medium,
            state=args.state,
            method=args.method,
            since=args.since,
            until=args.until,
            limit=args.limit,
        )

    rows = _in_transaction(data_dir, work)
    return rows, _table(rows) if rows else "no versions"


NOTES_WIDTH = 30
"""Characters of a version's notes that ``list`` shows (cut with "...")."""

COLUMNS = ("id", "rig", "kind", "medium", "verge", "state", "created", "by", "parent", "notes")


def _table(rows: list[dict[str, Any]]) -> str:
    """Versions as aligned columns under a header line (``list``, ``lineage``)."""
    cells = [list(COLUMNS)]
    for r in rows:
        method = f" ({r['method']})" if r["method"] else ""
        notes = " ".join(str(r["notes"] or "").split())
        if len(notes) > NOTES_WIDTH:
            notes = notes[: NOTES_WIDTH - 3] + "..."
        cells.append(
            [
                str(r["id"]),
                r["rig"],
                f"{r['kind']}{method}",
                r["medium"],
                _verge(r["verge_steps"]),
                r["state"],
                r["created_at"],
                r["created_by"],
                "-" if r["parent"] is None else str(r["parent"]),
                notes,
            ]
        )
    widths = [max(len(row[k]) for row in cells) for k in range(len(COLUMNS))]
    lines = []
    for row in cells:
        first = row[0].rjust(widths[0])
        rest = [cell.ljust(width) for cell, width in zip(row[1:], widths[1:], strict=True)]
        lines.append("  ".join([first, *rest]).rstrip())
    return "\n".join(lines)


def _verge(steps: Any) -> str:
    """A version's verge position(s): ``-2``, ``-3..0`` (a verged model's range), ``-``."""
    if isinstance(steps, list) and steps and all(isinstance(s, int | float) for s in steps):
        return f"{min(steps):g}..{max(steps):g}" if len(steps) > 1 else f"{steps[0]:g}"
    if isinstance(steps, int | float) and not isinstance(steps, bool):
        return f"{steps:g}"
    return "-"


def _show(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.versions import operations

    def work(session: Session, _store: Store) -> dict[str, Any]:
        return operations.show(session, args.id)

    data = _in_transaction(data_dir, work)
    return data, _summary(data)


def _summary(version: dict[str, Any]) -> str:
    """The lines ``show`` prints without ``--json``: who, what, and the main numbers per kind."""
    params = version.get("parameters") or {}
    metrics = version.get("metrics") or {}
    parent = version["parent"] if version["parent"] is not None else "-"
    lines = [
        f"version {version['id']}: {version['rig']} {version['kind']} {version['medium']} "
        f"{version['state']} (parent {parent})",
        f"created {version['created_at']} by {version['created_by']}",
    ]
    if version["kind"] == "verged_model":
        lines += _verged_summary(params)
    elif version["kind"] == "distance_curve":
        lines += _curve_summary(version, params)
    else:
        lines += _stereo_summary(version, params, metrics)
    provenance = [
        f"dataset {version['dataset'] if version['dataset'] is not None else 'none'}",
        f"code version {version['code_version'] or 'not recorded'}",
    ]
    lines.append(", ".join(provenance))
    if version.get("notes"):
        lines.append(f"notes: {version['notes']}")
    lines.append("(--json prints the whole document)")
    return "\n".join(lines)


def _stereo_summary(
    version: dict[str, Any], params: dict[str, Any], metrics: dict[str, Any]
) -> list[str]:
    """Method, verge position, image size, fx, baseline, RMS and views of a stereo version."""
    lines = [f"method {version['method'] or 'not recorded'}, {_verge_text(version)}"]
    size = params.get("image_size")
    if isinstance(size, list) and len(size) == 2:
        lines.append(f"image size {size[0]}x{size[1]} px")
    focal = [
        f"{side} {_num(params[side]['K'][0][0])} px"
        for side in ("left", "right")
        if isinstance(params.get(side), dict) and _has_fx(params[side])
    ]
    if focal:
        lines.append("fx " + ", ".join(focal))
    baseline = params.get("baseline_m")
    if isinstance(baseline, int | float):
        lines.append(f"baseline {baseline * 1000:.2f} mm")
    rms = metrics.get("rms_px", params.get("rms_px"))
    views = metrics.get("views_used", params.get("views_used"))
    if _is_number(rms):
        used = f" over {views} views used" if _is_number(views) and views else ""
        lines.append(f"RMS {_num(rms)} px{used}")
    return lines


def _verged_summary(params: dict[str, Any]) -> list[str]:
    """The positions a verged model was fitted on and its fit residual RMS per parameter."""
    positions = params.get("positions")
    lines = []
    if isinstance(positions, list) and positions:
        lines.append(
            f"fitted on verge positions {', '.join(map(str, positions))} "
            f"(valid from {min(positions)} to {max(positions)})"
        )
    rms = params.get("fit_residual_rms")
    if isinstance(rms, dict) and rms:
        parts = []
        for name, value in rms.items():
            base, _, unit = str(name).rpartition("_")
            if _is_number(value):
                parts.append(f"{base or name} {value:.3g} {unit}")
        lines.append("fit residual RMS: " + ", ".join(parts))
    return lines


def _curve_summary(version: dict[str, Any], params: dict[str, Any]) -> list[str]:
    """a, b, RMSE, points used, and where the curve holds (medium, verge position)."""
    lines = []
    a, b = params.get("a"), params.get("b")
    if _is_number(a) and _is_number(b):
        lines.append(f"z = a d^b: a {_num(a)}, b {_num(b)}")
    rmse = params.get("rmse_percent")
    points = params.get("points")
    used = params.get("points_used")
    if not _is_number(used) and isinstance(points, list):
        used = sum(1 for p in points if isinstance(p, dict) and p.get("used"))
    if _is_number(rmse):
        lines.append(f"RMSE {rmse:.3g} % over {used} points used")
    steps = version.get("verge_steps")
    where = (
        f"at verge position {_verge(steps)} only"
        if steps is not None
        else "(its verge position was not recorded)"
    )
    lines.append(f"valid in {version['medium']} {where}")
    return lines


def _verge_text(version: dict[str, Any]) -> str:
    steps = version.get("verge_steps")
    return f"verge position {_verge(steps)}" if steps is not None else "verge position not recorded"


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _has_fx(camera: dict[str, Any]) -> bool:
    K = camera.get("K")
    return (
        isinstance(K, list)
        and bool(K)
        and isinstance(K[0], list)
        and bool(K[0])
        and isinstance(K[0][0], int | float)
    )


def _diff(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.versions import operations

    def work(session: Session, _store: Store) -> dict[str, Any]:
        return operations.diff_pair(session, args.a, args.b)

    data = _in_transaction(data_dir, work)
    return data, _diff_text(data)


def _diff_text(data: dict[str, Any]) -> str:
    """Warnings, the range change (what it means), then what changed beyond rounding."""
    from calib_store.diff import Change, is_significant

    lines = [f"warning: {w}" for w in data["warnings"]]
    lines.append(f"version {data['a']} -> {data['b']} (A = {data['a']} is the reference)")
    if data["range_changes"]:
        lines.append("range change (A read by B): the depth B reads for a point A puts at Z")
        for r in data["range_changes"]:
            lines.append(
                f"  at {r['distance_m']:g} m: reads {r['z_b_m']:.4f} m "
                f"({r['change_m'] * 1000:+.1f} mm, {r['percent']:+.2f} %)"
            )
    hidden = 0
    for section in ("parameters", "metrics"):
        shown = []
        for c in data[section]:
            if not is_significant(Change(**c)):
                hidden += 1
                continue
            unit = f" {c['unit']}" if c["unit"] else ""
            if c["a"] is None and c["b"] is None:
                shown.append(f"  {c['name']}: {_num(c['delta'])}{unit}")
            elif c["a"] is None or c["b"] is None:
                side, value = ("A", c["a"]) if c["b"] is None else ("B", c["b"])
                shown.append(f"  {c['name']}: {_num(value)}{unit} in {side} only")
            else:
                delta = "" if c["delta"] is None else f" (delta {_num(c['delta'])}{unit})"
                shown.append(f"  {c['name']}: {_num(c['a'])} -> {_num(c['b'])}{unit}{delta}")
        if shown:
            lines += [f"{section}:", *shown]
    if hidden:
        lines.append(f"({hidden} unchanged, within 1e-9; --json lists every value)")
    elif not any(data[section] for section in ("parameters", "metrics")):
        lines.append("no parameter or metric differs")
    return "\n".join(lines)


def _num(value: float | None) -> str:
    return "-" if value is None else f"{value + 0.0:.6g}"


def _state_change(
    args: argparse.Namespace, data_dir: Path, change: Callable[[Session], Any]
) -> tuple[Any, str]:
    def work(session: Session, _store: Store) -> dict[str, Any]:
        return change(session)

    data = _in_transaction(data_dir, work)
    text = _line(data["version"])
    if "activation" in data:
        previous = _id_or_none(data["activation"]["previous"])
        text += f"\n{data['activation']['action']}: previous active version: {previous}"
    return data, text


def _id_or_none(value: int | None) -> str:
    return "none" if value is None else str(value)


def _approve(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.versions import operations

    return _state_change(args, data_dir, lambda s: operations.approve(s, args.id, by=_by(args)))


def _activate(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.versions import operations

    return _state_change(args, data_dir, lambda s: operations.activate(s, args.id, by=_by(args)))


def _retire(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.versions import operations

    return _state_change(args, data_dir, lambda s: operations.retire(s, args.id, by=_by(args)))


def _delete(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.versions import operations

    def work(session: Session, _store: Store) -> dict[str, Any]:
        return operations.delete_draft(session, args.id, by=_by(args))

    data = _in_transaction(data_dir, work)
    return data, f"deleted draft {_line(data['deleted']).strip()}"


def _rollback(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.versions import operations

    return _state_change(
        args,
        data_dir,
        lambda s: operations.rollback(s, args.rig, args.kind, args.medium, by=_by(args)),
    )


def _history(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.versions import operations

    def work(session: Session, _store: Store) -> list[dict[str, Any]]:
        return operations.history_rows(session, args.rig, args.kind, args.medium)

    rows = _in_transaction(data_dir, work)
    text = "\n".join(_history_line(r) for r in rows)
    return rows, text or "no activations"


def _history_line(row: dict[str, Any]) -> str:
    """One activation record: which version came in (or went, for a retire), and what it ended."""
    if row["action"] == "retire":
        what = f"version {row['version']} retired by {row['by']} (no active version after it)"
    else:
        what = (
            f"version {row['version']} by {row['by']} "
            f"(previous active: {_id_or_none(row['previous'])})"
        )
    return f"{row['at']}  {row['action']:<8} {what}"


def _lineage(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.versions import operations

    def work(session: Session, _store: Store) -> list[dict[str, Any]]:
        rows: list[dict[str, Any]] = operations.lineage(session, args.id)["ancestors"]
        return rows

    rows = _in_transaction(data_dir, work)
    return rows, _table(rows)


def _export(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.calibration.documents import check_export
    from backend.versions import operations
    from calib_store import versions

    _existing_parent(args.out, "--out")

    def work(session: Session, _store: Store) -> dict[str, Any]:
        version = versions.get_version(session, args.id)
        check_export(version.kind, args.format)
        if not args.force:
            _refuse_overwrite(args.out, args.format)
        operations.export_file(version, args.format, args.out)
        return {"version": versions.version_dict(version), "format": args.format}

    data = _in_transaction(data_dir, work)
    data["out"] = str(args.out)
    return data, f"version {args.id} written to {args.out} ({args.format})"


def _refuse_overwrite(out: Path, fmt: str) -> None:
    """Refuse an ``--out`` that exists (ros: a folder holding either camera file)."""
    from calib_store.formats import ros

    if fmt == "ros" and out.is_dir():
        existing = [out / name for name in ros.FILES.values() if (out / name).exists()]
    else:
        existing = [out] if out.exists() else []
    if existing:
        raise CliError(f"--out: {existing[0]} exists: give --force to replace it")


def _import(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.calibration.documents import read_document
    from backend.provenance import code_version
    from backend.versions import operations
    from calib_store.formats import ros

    doc = read_document(args.path, args.format, medium=args.medium, verge_steps=args.verge_steps)
    if args.path.is_dir():  # a ros export: the two camera_info files, not the rest of the folder
        sources = [args.path / name for name in ros.FILES.values()]
    else:
        sources = [args.path]

    def work(session: Session, store: Store) -> dict[str, Any]:
        return operations.import_document(
            session,
            store.blobs_dir,
            doc,
            sources,
            source_name=args.path.name,
            by=_by(args),
            code_version=code_version(),
            rig=args.rig,  # a blank name is refused by get_rig
            parent_id=args.parent,
            notes=args.notes,
        )

    data = _in_transaction(data_dir, work)
    if data["same_as"]:
        ids = data["same_as"]
        print(
            f"vergecal: note: the same document as version{'s' if len(ids) > 1 else ''} "
            f"{', '.join(map(str, ids))} (stored again as version {data['id']})",
            file=sys.stderr,
        )
    return data, _line(data)


def _backup(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from backend.versions import operations

    _existing_parent(args.path, "backup PATH")
    store = _open(data_dir)
    try:
        data = operations.backup_to(store, args.path)
    finally:
        store.close()
    held = f"{_count(data['versions'], 'version')} and {_count(data['blobs'], 'blob')}"
    return data, f"backup of {held} in {args.path}"


def _restore(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from calib_store import backup

    url = os.environ.get("VERGECAL_DATABASE_URL") or None
    report = backup.restore(data_dir, args.path, force=args.force, url=url)
    data = _report(report)
    held = f"{_count(report.versions, 'version')} and {_count(report.blobs, 'blob')}"
    return data, f"restored {held} from {args.path}"


def _report(report: Any) -> dict[str, Any]:
    from backend.versions.operations import backup_dict

    return backup_dict(report)


def _integrity(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from calib_store import backup

    store = _open(data_dir)
    try:
        report = backup.integrity(store)
    finally:
        store.close()
    data = {
        "ok": report.ok,
        "problems": list(report.problems),
        "versions": report.versions,
        "blobs": report.blobs,
    }
    checked = f"{_count(report.versions, 'version')}, {_count(report.blobs, 'blob')}"
    if not report.ok:
        lines = [
            f"vergecal: integrity check failed: {_count(len(report.problems), 'problem')} "
            f"({checked} checked)",
            *(f"  {problem}" for problem in report.problems),
        ]
        raise FailedCheckError(data, "\n".join(lines))
    return data, f"ok: {checked}"


def _count(n: int, noun: str) -> str:
    """``1 problem``, ``2 problems``, ``0 blobs``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _gc(args: argparse.Namespace, data_dir: Path) -> tuple[Any, str]:
    from calib_store import blobs

    def work(session: Session, store: Store) -> dict[str, Any]:
        report = blobs.gc(session, store.blobs_dir)
        return {
            "blobs": list(report.blobs),
            "orphan_files": list(report.orphan_files),
            "bytes_freed": report.bytes_freed,
            "empty_folders": list(report.empty_folders),
        }

    data = _in_transaction(data_dir, work)
    blobs_removed = _count(len(data["blobs"]), "unused blob")
    orphans = _count(len(data["orphan_files"]), "orphan file")
    return data, f"removed {blobs_removed} and {orphans}, {_count(data['bytes_freed'], 'byte')}"
