"""The distance-curve job: a single target at known distances -> ``z = a * d^b``.

As ``vergecal calibrate curve --manifest POINTS.csv --background-left L --background-right R``:
the dataset is a pairs folder holding the background pair (the scene without the target) and one
pair per known distance; the job writes the CLI's manifest (``points.csv``: ``left,right,
distance_m``, one row per pair of ``distances`` in the folder's order), locates the target in
each pair by background subtraction (progress per pair), fits the curve and saves a draft
``distance_curve`` version (its medium and verge position recorded, as ``--medium`` and
``--verge-steps``) with a dataset of the pairs and the manifest.
"""

from __future__ import annotations

import csv
import dataclasses
import io
from dataclasses import dataclass

from sqlalchemy.orm import Session

from backend.calibration.curve import (
    MIN_DISTANCES,
    MIN_POINTS,
    SpotSettings,
    fit_curve,
    measure_manifest,
    read_image,
    read_manifest,
)
from backend.calibration.documents import document_from_dict
from backend.jobs.inputs import (
    JobContext,
    JobInputError,
    input_dataset,
    materialise,
    pair_names,
)
from backend.jobs.results import JobResult, folder_files
from backend.provenance import code_version
from hw.cameras.pairs import scan_pairs

MANIFEST = "points.csv"
"""The manifest the job writes beside the pairs (the CLI's ``--manifest``)."""

LOCATE_SHARE = 0.85
"""The part of the job's progress that locating the target takes."""


@dataclass(frozen=True)
class CurveInputs:
    """What a curve job fits.

    Attributes:
        dataset: the pairs folder (the background pair and the target pairs).
        background: the name of the pair without the target.
        distances: pair name -> the target's known distance, metres (depth along the optical
            axis).
        medium: ``"air"`` or ``"water"``, recorded with the curve.
        verge_steps: the verge position of the pairs, recorded with the curve, or None.
        include_outside: fit the points outside the common field of view too.
        rig: the rig's name in the store.
    """

    dataset: int
    background: str
    distances: dict[str, float]
    medium: str
    verge_steps: int | None
    rig: str
    include_outside: bool = False


def check_curve(session: Session, inputs: CurveInputs) -> None:
    """Refuse a missing dataset, a background or distance naming a pair it does not hold, or
    fewer target pairs (or distinct distances) than the fit needs (``fit_curve``'s
    ``MIN_POINTS`` and ``MIN_DISTANCES``: the worker would fail on them later)."""
    names = set(pair_names(input_dataset(session, inputs.dataset)))
    if inputs.background not in names:
        raise JobInputError(
            "background", f"dataset {inputs.dataset} holds no pair {inputs.background!r}"
        )
    if inputs.background in inputs.distances:
        raise JobInputError(
            "distances", f"pair {inputs.background!r} is the background: it has no distance"
        )
    missing = sorted(set(inputs.distances) - names)
    if missing:
        raise JobInputError(
            "distances",
            f"dataset {inputs.dataset} holds no pair {', '.join(repr(n) for n in missing[:5])}",
        )
    if len(inputs.distances) < MIN_POINTS or len(set(inputs.distances.values())) < MIN_DISTANCES:
        raise JobInputError(
            "distances",
            f"the curve fit needs at least {MIN_POINTS} target pairs at {MIN_DISTANCES} or more "
            f"distinct distances, got {len(inputs.distances)} pair(s) at "
            f"{len(set(inputs.distances.values()))} distance(s)",
        )


def compute_curve(ctx: JobContext) -> JobResult:
    """Write the manifest, locate the target in every pair, fit the curve."""
    inputs: CurveInputs = ctx.inputs
    folder = ctx.work / "pairs"
    materialise(ctx.store, input_dataset(ctx.session, inputs.dataset), folder)
    pairs = {name: (left, right) for name, left, right in scan_pairs(folder).pairs}
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(["left", "right", "distance_m"])
    for name in (n for n in pairs if n in inputs.distances):
        left, right = pairs[name]
        writer.writerow(
            [left.relative_to(folder), right.relative_to(folder), repr(inputs.distances[name])]
        )
    manifest = folder / MANIFEST
    manifest.write_text(text.getvalue(), encoding="utf-8")
    rows = read_manifest(manifest)
    left_bg, left_sha = read_image(pairs[inputs.background][0])
    right_bg, right_sha = read_image(pairs[inputs.background][1])
    spot_settings = SpotSettings()
    points, hashes = [], {}
    for k, row in enumerate(rows):
        ctx.progress(f"locate {k + 1}/{len(rows)}", LOCATE_SHARE * k / len(rows))
        found, digests = measure_manifest([row], left_bg, right_bg, settings=spot_settings)
        points.extend(found)
        hashes.update(digests)
    ctx.progress("fit", LOCATE_SHARE)
    provenance = {
        "job": ctx.job_id,
        "dataset": inputs.dataset,
        "background": inputs.background,
        "background_sha256": {"left": left_sha, "right": right_sha},
        "image_sha256": hashes,
        "spot_settings": dataclasses.asdict(spot_settings),
        "code_version": code_version(),
    }
    curve = fit_curve(
        points,
        include_outside=inputs.include_outside,
        provenance=provenance,
        medium=inputs.medium,
        verge_steps=inputs.verge_steps,
    )
    outside = sum(1 for p in curve.points if p.outside)
    return JobResult(
        rig=inputs.rig,
        document=document_from_dict(curve.to_dict()),
        notes=f"curve job {ctx.job_id} on dataset {inputs.dataset}",
        files=folder_files(folder),
        metrics={"points_used": sum(1 for p in curve.points if p.used), "points_outside": outside},
    )
