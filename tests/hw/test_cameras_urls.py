"""The URL dispatcher of ``hw.cameras`` and URL option parsing."""

from __future__ import annotations

import importlib.util
import re

import pytest

from hw.cameras import SCHEMES, SourceError, open_source
from hw.cameras.urls import SourceUrl


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("", "malformed"),
        ("just/a/path", "malformed"),
        ("://nothing", "malformed"),
        ("nosuch://0,1", "unknown camera source scheme nosuch://"),
        ("v4l2://0", "expected 2 comma-separated"),
        ("v4l2://0,1,2", "expected 2 comma-separated"),
        ("v4l2://0,", "expected 2 comma-separated"),
        ("video://a.avi", "expected 2 comma-separated"),
        ("v4l2://0,1?bogus=1", "unknown option(s) bogus"),
        ("v4l2://0,1?max_skew_ms=fast", "max_skew_ms must be a number"),
        ("v4l2://0,1?timeout=-1", "timeout=-1.0 must be >="),
        ("v4l2://0,1?fourcc=MJPEG", "fourcc must be 4 characters"),
        ("v4l2://0,1?api=directshow", "api='directshow' must be one of"),
        ("v4l2://0,1?fps=1&fps=2", "given twice"),
        ("opencv://?left=rtsp://a/x", "needs both left= and right="),
        ("opencv://0,1", "takes its cameras as ?left=...&right="),
        ("file://", "expected a folder path"),
        ("file:///tmp?loop=maybe", "loop must be 1 or 0"),
        ("sim://?target=teapot", "target='teapot' must be one of"),
        ("sim://?medium=oil", "medium='oil' must be one of"),
        ("sim://?scale=0", "scale=0.0 must be >="),
        ("sim://?verge_steps=a,b", "verge_steps must be n or left,right"),
        ("sim://0,1", "sim:// takes options only"),
        ("aravis://one", "expected 2 comma-separated"),
    ],
)
def test_bad_urls_raise_value_error_with_a_clear_message(url: str, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        open_source(url)


def test_unknown_scheme_lists_the_known_ones() -> None:
    with pytest.raises(ValueError) as info:
        open_source("usb://0,1")
    for scheme in SCHEMES:
        assert f"{scheme}://" in str(info.value)


def test_url_splitting_keeps_targets_and_decodes_options() -> None:
    url = SourceUrl.parse("opencv://?left=rtsp%3A%2F%2Fcam%2Fs%3Fa%3D1&right=2&timeout=1.5")
    assert url.scheme == "opencv"
    assert url.get_str("left") == "rtsp://cam/s?a=1"
    assert url.get_float("timeout", 5.0) == 1.5
    paths = SourceUrl.parse("VIDEO:///a%2Cb/left.avi,/c/right.avi")
    assert paths.scheme == "video"
    assert paths.split_targets(2, what="paths") == ["/a,b/left.avi", "/c/right.avi"]


def test_missing_devices_raise_source_error_not_opencv_errors() -> None:
    with pytest.raises(SourceError, match="left camera 97: cannot open"):
        open_source("v4l2://97,98")
    with pytest.raises(SourceError, match="left camera /dev/nonexistent0: cannot open"):
        open_source("v4l2:///dev/nonexistent0,/dev/nonexistent1")
    with pytest.raises(SourceError, match=r"left video /nonexistent/left\.avi: no such file"):
        open_source("video:///nonexistent/left.avi,/nonexistent/right.avi")


@pytest.mark.skipif(importlib.util.find_spec("gi") is not None, reason="PyGObject is installed")
def test_aravis_without_aravis_says_what_to_install() -> None:
    with pytest.raises(SourceError, match=r"gir1\.2-aravis-0\.8"):
        open_source("aravis://0,1")
