"""Settings of the ``maris`` refinement, and the error of the in-air to underwater conversion.

``MarisSettings`` is validated when made (an ``UnderwaterError`` names the bad field); see
``backend.calibration.underwater`` for the method.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from backend.stereo.disparity import SgbmSettings

SEARCHES = ("fast", "exhaustive")


class UnderwaterError(ValueError):
    """The in-air to underwater conversion cannot run on this input (named pair, bad settings)."""


@dataclass(frozen=True)
class MarisSettings:
    """Settings of ``refine_maris``.

    Attributes:
        dk1_range: (min, max) of the dK1 grid, a whole number of steps apart.
        dk2_range: (min, max) of the dK2 grid.
        step: grid step of both (0.006: 51 x 51 = 2,601 cells over [0, 0.3]).
        search: "fast" (along J's valley: a 1-D minimum over dK1 per dK2 column, each started
            from the previous column's; ``maris_math.valley_search``) or "exhaustive" (every cell).
        coarse_stride: cells between the fast search's first samples of the first column.
        paraboloid_cells: side of the neighbourhood the paraboloid is fitted on (3 or 5).
        max_points_per_pair: cap on the correspondences of a pair (a regular lattice of the
            rectified pixels thins them).
        min_cloud_points: clouds with fewer correspondences are left out.
        reject_outliers: drop gross mismatches once, before the search (``maris_match``:
            disparities far from a robust plane through each cloud's).
        erode_px: labels are eroded by this many pixels first (SGBM's disparities are least
            reliable on an object's outline).
        range_m: (Z_min, Z_max) depths of the pipes, metres: the SGBM search range (a narrower
            range than ``measure``'s 0.5-10 m: 528 instead of 1,200 disparities at full size).
        sgbm: the SGBM settings.
        max_iterations: cap on the undistortion's Newton iterations.
        tolerance: undistortion stops when no normalized coordinate moves more than this.
        near_fraction: cells whose J is within this fraction of ``J(0, 0) - J_best`` above the
            minimum count as "near the minimum" (``MarisResult.near_dk1``, ``near_dk2``).
    """

    dk1_range: tuple[float, float] = (0.0, 0.3)
    dk2_range: tuple[float, float] = (0.0, 0.3)
    step: float = 0.006
    search: str = "fast"
    coarse_stride: int = 8
    paraboloid_cells: int = 3
    max_points_per_pair: int = 10_000
    min_cloud_points: int = 50
    reject_outliers: bool = True
    erode_px: int = 2
    range_m: tuple[float, float] = (1.0, 6.0)
    sgbm: SgbmSettings = dataclasses.field(default_factory=SgbmSettings)
    max_iterations: int = 100
    tolerance: float = 1e-12
    near_fraction: float = 0.01

    def __post_init__(self) -> None:
        if self.search not in SEARCHES:
            raise UnderwaterError(f"search must be one of {', '.join(SEARCHES)}: {self.search!r}")
        if not self.step > 0:
            raise UnderwaterError(f"step must be > 0, got {self.step}")
        for name in ("dk1_range", "dk2_range"):
            lo, hi = getattr(self, name)
            cells = (hi - lo) / self.step
            if not hi > lo or abs(cells - round(cells)) > 1e-6:
                raise UnderwaterError(
                    f"{name} {(lo, hi)} must rise by a whole number of steps of {self.step}"
                )
        if self.coarse_stride < 1:
            raise UnderwaterError(f"coarse_stride must be >= 1, got {self.coarse_stride}")
        if self.paraboloid_cells not in (3, 5):
            raise UnderwaterError(f"paraboloid_cells must be 3 or 5, got {self.paraboloid_cells}")
        if self.max_points_per_pair < 10 or self.min_cloud_points < 4:
            raise UnderwaterError("max_points_per_pair must be >= 10, min_cloud_points >= 4")

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The grid's dK1 and dK2 values, both ends included."""
        lo1, hi1 = self.dk1_range
        lo2, hi2 = self.dk2_range
        return (
            lo1 + self.step * np.arange(round((hi1 - lo1) / self.step) + 1),
            lo2 + self.step * np.arange(round((hi2 - lo2) / self.step) + 1),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        out = dataclasses.asdict(self)
        out["sgbm"] = dataclasses.asdict(self.sgbm)
        return out
