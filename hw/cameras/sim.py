"""``sim://``: pairs rendered by the simulated rig (``hw.sim.SimRig``).

URL: ``sim://?target=scene&medium=water&scale=0.5&fps=10&seed=0&rig=/path/rig.json`` with
``target`` (scene | chessboard | pipes), ``medium`` (air | water), ``scale`` (image scale),
``supersample`` (rays per pixel side), ``seed``, ``rig`` (a rig description JSON), ``fps`` (pacing,
0 = as fast as it renders), ``verge_steps`` (start position: ``n`` or ``l,r``) and
``view_every`` (move the chessboard to a new pose every N pairs; 0 = never).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from hw.cameras.base import DEFAULT_TIMEOUT_S, SourceError, StereoSource
from hw.cameras.urls import SourceUrl

OPTIONS = (
    "target",
    "medium",
    "scale",
    "supersample",
    "seed",
    "rig",
    "fps",
    "verge_steps",
    "view_every",
    "timeout",
)
TARGETS = ("scene", "chessboard", "pipes")
MEDIA = ("air", "water")

StepsCallback = Callable[[], tuple[int, int]]


class SimRigLike(Protocol):
    """What ``SimSource`` uses of ``hw.sim.SimRig``."""

    @property
    def image_size(self) -> tuple[int, int]: ...
    @property
    def steps(self) -> tuple[int, int]: ...
    def set_steps(self, left: int, right: int) -> None: ...
    def render(self) -> tuple[np.ndarray, np.ndarray]: ...
    def truth(self) -> dict[str, Any]: ...
    def next_view(self) -> None: ...


class SimSource(StereoSource):
    """Pairs rendered on demand by a simulated rig.

    Before each render, the ``steps`` callback (if any) gives the stepper positions and the rig is
    moved there; each pair's ``verge_steps`` is the position it was rendered at. Both images are
    rendered at the same instant: ``t_left`` is the time the render started and ``t_right`` adds
    the rig's simulated trigger skew (``sync_skew_ms`` of the rig description).

    Attributes:
        rig: the simulated rig (read its ``truth()`` for the ground truth of the last pair).
    """

    def __init__(
        self,
        rig: SimRigLike,
        *,
        url: str = "sim://",
        fps: float = 0.0,
        steps: StepsCallback | None = None,
        view_every: int = 0,
        sync_skew_s: float | None = None,
        timeout_s: float = DEFAULT_TIMEOUT_S,
    ) -> None:
        """Wrap ``rig``.

        Args:
            rig: a ``hw.sim.SimRig`` (or an object with the same methods).
            url: the URL to report.
            fps: pairs per second to pace to; 0 = as fast as it renders.
            steps: returns the current (left, right) stepper positions, logical steps; None =
                the rig stays where it is.
            view_every: call ``rig.next_view()`` before every N-th pair after the first; 0 = never.
            sync_skew_s: added to ``t_right``, seconds (a simulated trigger skew); None = the
                ``sync_skew_ms`` of the rig's description (``rig.rig``) if it has one, else 0.
            timeout_s: unused (rendering always finishes); kept for a uniform interface.
        """
        super().__init__(url, fps=fps, timeout_s=timeout_s)
        if view_every < 0:
            raise ValueError(f"view_every must be >= 0, got {view_every}")
        self.rig = rig
        self.image_size = tuple(rig.image_size)  # type: ignore[assignment]
        self._steps = steps
        self._view_every = view_every
        if sync_skew_s is None:
            description = getattr(rig, "rig", None)
            sync_skew_s = float(getattr(description, "sync_skew_ms", 0.0)) / 1000.0
        self._sync_skew_s = sync_skew_s
        self._rendered = 0

    def _read(
        self, timeout_s: float
    ) -> tuple[float, float, np.ndarray, np.ndarray, tuple[int, int] | None]:
        if self._steps is not None:
            try:
                left_steps, right_steps = (int(s) for s in self._steps())
            except Exception as exc:
                raise SourceError(f"{self.url}: the steps callback failed: {exc}") from exc
            if (left_steps, right_steps) != tuple(self.rig.steps):
                try:
                    self.rig.set_steps(left_steps, right_steps)
                except ValueError as exc:
                    raise SourceError(f"{self.url}: cannot move the rig: {exc}") from exc
        verge = (int(self.rig.steps[0]), int(self.rig.steps[1]))
        t_left = time.time()
        try:
            if self._view_every and self._rendered and self._rendered % self._view_every == 0:
                self.rig.next_view()
            left, right = self.rig.render()
        except ValueError as exc:  # hw.sim.SimError: e.g. no board pose visible at this verge
            raise SourceError(f"{self.url}: the simulator failed: {exc}") from exc
        self._rendered += 1
        return t_left, t_left + self._sync_skew_s, left, right, verge


def _verge_steps(url: SourceUrl) -> tuple[int, int] | None:
    text = url.get_str("verge_steps")
    if text is None:
        return None
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in (1, 2):
        raise ValueError(f"{url.url!r}: verge_steps must be n or left,right (integers)")
    return (values[0], values[-1])


def check_url(url: SourceUrl) -> None:
    """Raise ``ValueError`` if ``open_url`` would refuse ``url`` as malformed; builds no rig."""
    _parse(url)


def _parse(
    url: SourceUrl,
) -> tuple[dict[str, Any], tuple[int, int] | None, dict[str, Any]]:
    """(``SimRig`` keyword arguments, start position, ``SimSource`` options) of ``url``."""
    url.check_options(OPTIONS)
    if url.targets.strip():
        raise ValueError(f"{url.url!r}: sim:// takes options only, e.g. sim://?target=scene")
    rig_options: dict[str, Any] = {
        "medium": url.get_choice("medium", MEDIA, "air"),
        "target": url.get_choice("target", TARGETS, "scene"),
        "seed": url.get_int("seed", 0),
        "image_scale": url.get_float("scale", 1.0, minimum=1e-3),
        "supersample": url.get_int("supersample", 1, minimum=1),
    }
    options: dict[str, Any] = {
        "fps": url.get_float("fps", 0.0, minimum=0.0),
        "view_every": url.get_int("view_every", 0, minimum=0),
        "timeout_s": url.get_float("timeout", DEFAULT_TIMEOUT_S, minimum=1e-3),
    }
    return rig_options, _verge_steps(url), options


def open_url(url: SourceUrl, **kwargs: Any) -> SimSource:
    """``sim://?...`` -> ``SimSource`` over a new ``hw.sim.SimRig``.

    Keyword arguments: ``steps`` (callback), ``sim_rig`` (use this rig instead of making one;
    then the rig options of the URL must be absent), and any ``SimSource`` argument.
    """
    rig_options, start, options = _parse(url)
    rig = kwargs.pop("sim_rig", None)
    if rig is None:
        from hw.sim import SimRig
        from hw.sim.rig import load_rig

        try:
            description = load_rig(url.get_str("rig"))
            rig = SimRig(description, **rig_options)
        except (OSError, ValueError) as exc:
            raise SourceError(f"{url.url}: cannot set up the simulated rig: {exc}") from exc
    elif set(url.options) & {"target", "medium", "scale", "supersample", "seed", "rig"}:
        raise ValueError(f"{url.url!r}: rig options in the URL conflict with sim_rig=")
    if start is not None:
        try:
            rig.set_steps(*start)
        except ValueError as exc:
            raise SourceError(f"{url.url}: cannot move the rig to {start}: {exc}") from exc
    options.update(kwargs)
    return SimSource(rig, url=url.url, **options)
