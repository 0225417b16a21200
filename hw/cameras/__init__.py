"""Stereo camera sources: synchronised frame pairs from any kind of camera, chosen by URL.

>>> from hw.cameras import open_source
>>> with open_source("file:///data/pairs?fps=5") as source:   # doctest: +SKIP
...     for pair in source:
...         print(pair.seq, pair.skew_s, pair.left.shape, pair.verge_steps)

Schemes (see ``docs/cameras.md``): ``sim://`` (the simulated rig), ``v4l2://`` (two V4L2
devices), ``video://`` (two video files), ``opencv://`` (any two OpenCV capture URLs, e.g. RTSP),
``file://`` (a pairs folder), ``aravis://`` (two GigE cameras, optional). Backends are imported
only when their scheme is opened, so ``hw.cameras.pairs`` needs no OpenCV capture machinery.
"""

from __future__ import annotations

import importlib
from typing import Any

from hw.cameras.base import FramePair, SourceClosed, SourceError, StereoSource
from hw.cameras.pairs import find_pairs, scan_pairs
from hw.cameras.urls import SourceUrl

__all__ = [
    "SCHEMES",
    "FramePair",
    "SourceClosed",
    "SourceError",
    "StereoSource",
    "check_url",
    "find_pairs",
    "open_source",
    "register_scheme",
    "scan_pairs",
]

#: scheme -> module holding ``open_url(url: SourceUrl, **kwargs) -> StereoSource``
SCHEMES: dict[str, str] = {
    "sim": "hw.cameras.sim",
    "v4l2": "hw.cameras.opencv",
    "video": "hw.cameras.opencv",
    "opencv": "hw.cameras.opencv",
    "file": "hw.cameras.folder",
    "aravis": "hw.cameras.gige",
}


def register_scheme(scheme: str, module: str) -> None:
    """Route ``scheme://`` to ``module``, which must define ``open_url(url, **kwargs)``."""
    SCHEMES[scheme.lower()] = module


def open_source(url: str, **kwargs: Any) -> StereoSource:
    """Open the stereo source named by ``url``.

    Args:
        url: ``scheme://targets?option=value&...``; see ``docs/cameras.md``.
        **kwargs: backend keyword arguments; they override URL options of the same meaning
            (e.g. ``steps=`` for ``sim://``, ``capture_factory=`` for the OpenCV schemes).

    Returns:
        An open source; close it (or use it as a context manager).

    Raises:
        ValueError: malformed URL, unknown scheme, unknown or bad option.
        SourceError: the URL is fine but the source cannot be opened.
    """
    parsed, module = _backend(url)
    source: StereoSource = module.open_url(parsed, **kwargs)
    return source


def check_url(url: str) -> None:
    """Check ``url`` as ``open_source`` would, without opening any camera or building a rig.

    Raises:
        ValueError: malformed URL, unknown scheme, unknown or bad option (the errors
            ``open_source`` raises before it touches a device).
    """
    parsed, module = _backend(url)
    checker = getattr(module, "check_url", None)
    if checker is not None:
        checker(parsed)


def _backend(url: str) -> tuple[SourceUrl, Any]:
    parsed = SourceUrl.parse(url)
    module_name = SCHEMES.get(parsed.scheme)
    if module_name is None:
        known = ", ".join(f"{s}://" for s in sorted(SCHEMES))
        raise ValueError(
            f"unknown camera source scheme {parsed.scheme}:// in {url!r} (known: {known})"
        )
    return parsed, importlib.import_module(module_name)
