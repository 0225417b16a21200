"""The words beside the 3D scene: baseline, verge position and angles, calibration, cloud.

Pure functions of a ``LiveResult``: the short label drawn at the rig in the scene, and the
markdown of the viewer's side panel. Angles follow ``backend.rig.angles``: the commanded angle
between the optical axes is ``-(l + r) * deg_per_step`` (positive converged), the estimated one
the yaw of the calibration's ``R_right_left`` when the calibration is for this position (exact
or the verged model's prediction).
"""

from __future__ import annotations

from dataclasses import dataclass

from backend.live.calibration import verge_position
from backend.live.results import LiveResult
from backend.rig.angles import commanded_convergence_deg, convergence_deg
from backend.rig.service import ESTIMATING


@dataclass(frozen=True)
class VergeFigures:
    """The rig's verge as one result saw it.

    Attributes:
        steps: (left, right) stepper positions, steps, or None when unknown.
        position: the symmetric verge position S, steps, or None (unknown or asymmetric).
        commanded_deg: commanded angle between the optical axes, degrees (+ converged), or None.
        estimated_deg: the calibration's angle between the axes, degrees, or None (no
            calibration for this position).
        baseline_m: distance between the optical centres of the calibration, metres, or None.
    """

    steps: tuple[int, int] | None
    position: int | None
    commanded_deg: float | None
    estimated_deg: float | None
    baseline_m: float | None


def verge_figures(result: LiveResult, *, deg_per_step: float) -> VergeFigures:
    """The verge figures of ``result`` (``deg_per_step``: camera yaw per step, degrees)."""
    steps = result.verge_steps
    model = result.calibration.model
    estimated = None
    if model is not None and result.calibration.how in ESTIMATING:
        estimated = convergence_deg(model.R_right_left)
    return VergeFigures(
        steps=steps,
        position=verge_position(steps),
        commanded_deg=None if steps is None else commanded_convergence_deg(steps, deg_per_step),
        estimated_deg=estimated,
        baseline_m=None if model is None else model.baseline_m,
    )


def scene_label(figures: VergeFigures) -> str:
    """The one-line label drawn at the rig: ``B 0.290 m | S -2 | verge 22.5° cmd, 21.9° est``."""
    parts = ["B ?" if figures.baseline_m is None else f"B {figures.baseline_m:.3f} m"]
    parts.append(_position(figures))
    commanded = figures.commanded_deg
    verge = "verge " + ("?" if commanded is None else f"{_deg(commanded, 1)} cmd")
    if figures.estimated_deg is not None:
        verge += f", {_deg(figures.estimated_deg, 1)} est"
    parts.append(verge)
    return " | ".join(parts)


def panel_markdown(result: LiveResult, figures: VergeFigures) -> str:
    """The side panel's markdown: calibration, baseline, verge, cloud, warnings."""
    calibration = result.calibration
    if calibration.model is None:
        used = "none (raw images only): no frusta at calibrated poses, no cloud"
    else:
        versions = ", ".join(f"v{v}" for v in calibration.version_ids) or "?"
        used = f"{calibration.key} ({calibration.how}, {versions}, {calibration.model.medium})"
    commanded = "?" if figures.commanded_deg is None else _deg(figures.commanded_deg, 2)
    estimated = "?" if figures.estimated_deg is None else _deg(figures.estimated_deg, 2)
    steps = "unknown" if figures.steps is None else f"L {figures.steps[0]}, R {figures.steps[1]}"
    baseline = "?" if figures.baseline_m is None else f"{figures.baseline_m:.4f} m"
    if result.cloud is None:
        cloud = "none"
    else:
        cloud = f"{len(result.cloud.points_m):,} points (of {result.cloud.triangulated:,})"
    lines = [
        f"**Calibration** {used}",
        f"**Baseline** {baseline}",
        f"**Verge** {_position(figures)} ({steps}): commanded {commanded}, estimated {estimated}",
        f"**Cloud** {cloud}; rig frame = left camera (OpenCV), metres",
        f"**Pair** {result.seq}, {result.fps:.1f} results/s, {result.dropped} dropped",
    ]
    lines += [f"- {warning}" for warning in result.warnings]
    if result.error is not None:
        lines.append(f"- **error** {result.error}")
    return "\n\n".join(lines)


def _position(figures: VergeFigures) -> str:
    if figures.position is not None:
        return f"S {figures.position}"
    return "S ?" if figures.steps is None else f"S ? (L {figures.steps[0]}, R {figures.steps[1]})"


def _deg(value: float, digits: int) -> str:
    """``value`` degrees with ``digits`` decimals, never "-0.0"."""
    return f"{round(value, digits) + 0.0:.{digits}f}°"
