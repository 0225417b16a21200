"""Settings of the live pipeline, validated, and a thread-safe holder to change them while it runs.

Every settings class is a frozen dataclass that checks itself in ``__post_init__`` (a bad value
raises ``ValueError`` with one line naming the field), so a running pipeline only ever sees valid
settings: ``SettingsBox.update`` builds the new value first and swaps it in under a lock; the
pipeline reads one snapshot per frame.
"""

from __future__ import annotations

import dataclasses
import threading
from dataclasses import dataclass, field
from typing import Any

from backend.stereo.disparity import DISPARITY_ALIGN, MODES, SgbmSettings

ALGORITHMS = ("sgbm", "bm")
MAX_BLOCK_SIZE = 255
BM_MIN_BLOCK_SIZE = 5


@dataclass(frozen=True)
class MatcherSettings:
    """Block matcher and its search range.

    Attributes:
        algorithm: "sgbm" (semi-global, ``backend.stereo.compute_disparity``) or "bm" (block
            matching on grey images, faster, noisier).
        range_m: (Z_min, Z_max) working depths, metres; the disparity search range follows from
            them and the calibration (``d = f B / Z``), as in ``backend.stereo``.
        num_disparities: override of the number of disparities searched (a positive multiple of
            16); None: from ``range_m``.
        min_disparity: override of the smallest disparity searched, pixels; None: from ``range_m``.
        block_size: matched block side, pixels (odd; 1-255 for SGBM, 5-255 for BM).
        uniqueness_ratio: percent by which the best cost must beat the second best (0-100).
        speckle_window_px: largest speckle blob removed, pixels (0: off).
        speckle_range_px: largest disparity step inside one blob, pixels (>= 0).
        disp12_max_diff_px: left-right consistency tolerance, pixels (< 0: off).
        pre_filter_cap: clip of the prefilter (1-63).
        mode: SGBM mode, "sgbm", "hh" or "3way".
        full_width: SGBM pads the images on the left so every column gets a disparity (as
            ``vergecal measure`` does); False: plain SGBM, faster (the first ``min + num``
            columns get none).
    """

    algorithm: str = "sgbm"
    range_m: tuple[float, float] = (0.5, 10.0)
    num_disparities: int | None = None
    min_disparity: int | None = None
    block_size: int = 5
    uniqueness_ratio: int = 10
    speckle_window_px: int = 100
    speckle_range_px: int = 2
    disp12_max_diff_px: int = 1
    pre_filter_cap: int = 63
    mode: str = "sgbm"
    full_width: bool = True

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(
                f"algorithm must be one of {', '.join(ALGORITHMS)}, got {self.algorithm!r}"
            )
        z_min, z_max = self.range_m
        if not 0.0 < z_min < z_max:
            raise ValueError(f"range_m must satisfy 0 < min < max, got {self.range_m}")
        if self.num_disparities is not None and (
            self.num_disparities <= 0 or self.num_disparities % DISPARITY_ALIGN
        ):
            raise ValueError(
                f"num_disparities must be a positive multiple of {DISPARITY_ALIGN}, "
                f"got {self.num_disparities}"
            )
        low = BM_MIN_BLOCK_SIZE if self.algorithm == "bm" else 1
        if not low <= self.block_size <= MAX_BLOCK_SIZE or self.block_size % 2 == 0:
            raise ValueError(
                f"block_size must be odd and within {low}..{MAX_BLOCK_SIZE} for "
                f"{self.algorithm}, got {self.block_size}"
            )
        if not 0 <= self.uniqueness_ratio <= 100:
            raise ValueError(f"uniqueness_ratio must be within 0..100, got {self.uniqueness_ratio}")
        if self.speckle_window_px < 0 or self.speckle_range_px < 0:
            raise ValueError("speckle_window_px and speckle_range_px must be >= 0")
        if not 1 <= self.pre_filter_cap <= 63:
            raise ValueError(f"pre_filter_cap must be within 1..63, got {self.pre_filter_cap}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")

    def sgbm(self) -> SgbmSettings:
        """The ``backend.stereo`` SGBM settings of these."""
        return SgbmSettings(
            block_size=self.block_size,
            uniqueness_ratio=self.uniqueness_ratio,
            speckle_window_px=self.speckle_window_px,
            speckle_range_px=self.speckle_range_px,
            disp12_max_diff_px=self.disp12_max_diff_px,
            pre_filter_cap=self.pre_filter_cap,
            mode=self.mode,
        )


@dataclass(frozen=True)
class EnhanceSettings:
    """Optional enhancement of the rectified images before matching (in this order).

    Attributes:
        contrast_mask: CIELAB L' = 1.5 L - 0.5 median(L).
        clahe: contrast-limited adaptive histogram equalisation of L (grey: the image).
        clahe_clip: CLAHE clip limit (> 0).
        clahe_tiles: CLAHE tile grid, tiles per side (>= 1).
        attenuation_per_m: c of the restoration ``I_r = I exp(c r)`` per metre of range r
            (0.05 deep ocean, 0.2 coastal, 0.33 bay water); 0: off.
        attenuation_range: "previous" (r from the previous frame's stereo range, so the restored
            images are matched) or "current" (match first, then restore this frame's images
            with its own range; the matching does not see the restoration).
    """

    contrast_mask: bool = False
    clahe: bool = False
    clahe_clip: float = 2.0
    clahe_tiles: int = 8
    attenuation_per_m: float = 0.0
    attenuation_range: str = "previous"

    def __post_init__(self) -> None:
        if self.clahe_clip <= 0 or self.clahe_tiles < 1:
            raise ValueError("clahe_clip must be > 0 and clahe_tiles >= 1")
        if not 0.0 <= self.attenuation_per_m <= 5.0:
            raise ValueError(
                f"attenuation_per_m must be within 0..5 /m, got {self.attenuation_per_m}"
            )
        if self.attenuation_range not in ("previous", "current"):
            raise ValueError(
                f"attenuation_range must be 'previous' or 'current', got {self.attenuation_range!r}"
            )


@dataclass(frozen=True)
class CloudSettings:
    """The point cloud of each frame.

    Attributes:
        enabled: build it (open3d; the slowest optional stage).
        step: keep every ``step``-th row and column of the disparity map (>= 1).
        voxel_m: voxel size of the down-sample, metres (0: off).
        outlier_neighbours: neighbours of the statistical outlier removal (0: off).
        outlier_std_ratio: points farther than mean + ratio x std of the neighbour distances go.
        max_points: cap on the published points (a seeded uniform sample beyond it).
        worker_process: run open3d in a worker process (it holds the GIL; see
            ``backend.live.cloud``); False: in the pipeline thread.
    """

    enabled: bool = True
    step: int = 2
    voxel_m: float = 0.01
    outlier_neighbours: int = 20
    outlier_std_ratio: float = 2.0
    max_points: int = 50_000
    worker_process: bool = True

    def __post_init__(self) -> None:
        if self.step < 1 or self.voxel_m < 0 or self.outlier_neighbours < 0:
            raise ValueError("step must be >= 1, voxel_m and outlier_neighbours >= 0")
        if self.outlier_std_ratio <= 0 or self.max_points < 1:
            raise ValueError("outlier_std_ratio must be > 0 and max_points >= 1")


@dataclass(frozen=True)
class LiveSettings:
    """Everything that can change while the pipeline runs.

    Attributes:
        matcher: the block matcher.
        enhance: the enhancement stages.
        cloud: the point cloud stage.
        allow_extrapolation: use a verged model outside its calibrated positions.
        reload_interval_s: how often the active calibration is re-read from the store, seconds.
    """

    matcher: MatcherSettings = field(default_factory=MatcherSettings)
    enhance: EnhanceSettings = field(default_factory=EnhanceSettings)
    cloud: CloudSettings = field(default_factory=CloudSettings)
    allow_extrapolation: bool = False
    reload_interval_s: float = 2.0

    def __post_init__(self) -> None:
        if self.reload_interval_s <= 0:
            raise ValueError(f"reload_interval_s must be > 0, got {self.reload_interval_s}")

    def as_dict(self) -> dict[str, Any]:
        """The JSON object of the settings."""
        return dataclasses.asdict(self)


SECTIONS = ("matcher", "enhance", "cloud")


class SettingsBox:
    """The current ``LiveSettings``, swapped atomically (safe from any thread).

    Args:
        settings: the initial settings.
    """

    def __init__(self, settings: LiveSettings | None = None) -> None:
        self._lock = threading.Lock()
        self._settings = settings or LiveSettings()

    def get(self) -> LiveSettings:
        """The current settings (an immutable snapshot)."""
        with self._lock:
            return self._settings

    def update(self, **changes: Any) -> LiveSettings:
        """Change some settings: top-level fields, or a section as a dict of its fields.

        ``update(matcher={"algorithm": "bm", "block_size": 15}, allow_extrapolation=True)``.

        Returns:
            The new settings.

        Raises:
            ValueError: an unknown field or an invalid value; the settings stay as they were.
        """
        with self._lock:
            current = self._settings
            fields: dict[str, Any] = {}
            for name, value in changes.items():
                if name not in {f.name for f in dataclasses.fields(LiveSettings)}:
                    raise ValueError(f"unknown live setting {name!r}")
                if name in SECTIONS and isinstance(value, dict):
                    value = _replace(getattr(current, name), value, name)
                fields[name] = value
            new = dataclasses.replace(current, **fields)
            self._settings = new
            return new


def _replace(section: Any, changes: dict[str, Any], name: str) -> Any:
    known = {f.name for f in dataclasses.fields(section)}
    unknown = sorted(set(changes) - known)
    if unknown:
        raise ValueError(f"unknown {name} setting(s): {', '.join(unknown)}")
    if "range_m" in changes:
        changes = {**changes, "range_m": tuple(float(v) for v in changes["range_m"])}
    return dataclasses.replace(section, **changes)
