"""Benchmark: frames the Live view shows per second in the browser against the pipeline's rate.

The service runs as ``vergecal serve`` in its own process on the simulated tank in water with the
rig's true refractive calibration active (every pair rectified, matched, coloured, turned into a
cloud), at half and at quarter size. Headless Chromium (Debian's ``/usr/bin/chromium`` through
Playwright, as the e2e tests) logs in as admin and opens the Live view in 1, then 3 pages at
once. Over the same span of ``--seconds`` the benchmark reads:

- produced: the pipeline's results (``processed`` of ``GET /api/live/status``, before and after);
- shown: the Live view's own count of frames whose three images were decoded and swapped in
  (``data-shown`` of the view, what its "frames shown here" line counts);
- painted: frames that reached the screen, counted in the page by a ``requestAnimationFrame``
  loop that notes each new left image at paint time;
- missed: the frames the server skipped for the page (the stream's ``client.missed``: with
  ``ack=true`` the page gets the newest frame once it has shown the last one).

A run lasts ``--seconds`` and at least ``--results`` results (a loaded machine makes few). Its
ratio is frames shown / results produced meanwhile, both read in the page (the view's count and
the result index of its newest frame), so the span's edges miscount nothing: 1.00 is a page
that shows every result.

    .venv/bin/python bench/dashboard_fps.py [--seconds 20] [--results 8] [--longest 180]
                                            [--scales 0.5,0.25] [--pages 1,3] [--fps 5]
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
from live_pipeline import water_doc_from_truth  # bench/ is on sys.path when run as a script

from backend.config import FRONTEND_DIR
from calib_store import versions
from calib_store.db import open_store
from hw.sim import SimRig

PASSWORD = "bench-admin-pw"
START_TIMEOUT_S = 120.0
PATIENCE_MS = 60_000
CHROMIUM = "/usr/bin/chromium"
ARGS = [  # as tests/frontend/browser.py: without the network flags Chromium calls Google's hosts
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
]
VIEWPORT = {"width": 1280, "height": 800}

PAINT_PROBE = """() => {
  const img = document.querySelector('[data-testid=live-left]');
  const probe = { painted: 0, last: img.currentSrc };
  const loop = () => {
    if (img.currentSrc !== probe.last && img.complete) {
      probe.painted += 1;
      probe.last = img.currentSrc;
    }
    requestAnimationFrame(loop);
  };
  requestAnimationFrame(loop);
  window.__paint = probe;
}"""
"""Counts, at each animation frame, a left image not painted before (the rAF callback runs
right before the page paints, so a changed, loaded image is on screen in that frame)."""

READ = """() => ({
  shown: Number(document.querySelector('[data-testid=view-live]').dataset.shown || 0),
  index: Number(document.querySelector('[data-testid=view-live]').dataset.index || 0),
  painted: window.__paint.painted,
  missed: Number(document.querySelector('[data-testid=live-missed]').textContent) || 0,
  now: performance.now(),
})"""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def processed(client: httpx.Client, headers: dict[str, str]) -> int:
    """The pipeline's results so far."""
    return int(client.get("/api/live/status", headers=headers).json()["processed"])


def start_service(data: Path, scale: float, fps: float) -> tuple[subprocess.Popen[bytes], str]:
    """``vergecal serve`` on free ports, the true calibration active in ``data``."""
    store = open_store(data)
    try:
        truth = SimRig(medium="water", target="scene", image_scale=scale).truth()
        with store.transaction() as session:
            version = versions.save_version(
                session, "default", "stereo", "water", water_doc_from_truth(truth),
                created_by="bench", verge_steps=0,
            )  # fmt: skip
            versions.activate(session, version, by="bench", approve=True)
    finally:
        store.close()
    port = free_port()
    env = {
        **os.environ,
        "VERGECAL_DATA_DIR": str(data),
        "VERGECAL_ADMIN_PASSWORD": PASSWORD,
        "VERGECAL_VIEWER_PORT": str(free_port()),
        "VERGECAL_CAMERAS": f"sim://?target=scene&medium=water&scale={scale}&fps={fps}",
    }
    server = subprocess.Popen(
        [str(Path(sys.executable).parent / "vergecal"), "serve", "--port", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return server, f"http://127.0.0.1:{port}"


def wait_ready(client: httpx.Client, server: subprocess.Popen[bytes]) -> dict[str, str]:
    """Until the service answers and the pipeline has made a few results; the admin's headers."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        try:
            if client.get("/api/health").status_code == 200:
                break
        except httpx.TransportError:
            pass
        if time.monotonic() > deadline or server.poll() is not None:
            raise RuntimeError("the service did not start")
        time.sleep(0.2)
    login = client.post("/api/auth/login", json={"username": "admin", "password": PASSWORD})
    headers = {"Authorization": f"Bearer {login.json()['access_token']}"}
    while processed(client, headers) < 3:  # warm: rectification maps, the cloud worker
        if time.monotonic() > deadline:
            raise RuntimeError("the live pipeline made no results")
        time.sleep(0.2)
    return headers


def open_live(browser: Any, base: str) -> Any:
    """A page of its own context, logged in as admin, on the Live view with frames arriving."""
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    page.set_default_timeout(PATIENCE_MS)
    page.goto(base + "/")
    page.get_by_label("User").fill("admin")
    page.get_by_label("Password").fill(PASSWORD)
    page.get_by_role("button", name="Log in").click()
    page.wait_for_function(
        "() => Number(document.querySelector('[data-testid=view-live]')?.dataset.shown) >= 2"
    )
    page.evaluate(PAINT_PROBE)
    return page


def measure(
    pages: list[Any], client: httpx.Client, headers: dict[str, str], args: argparse.Namespace
) -> tuple[float, list[dict[str, float]]]:
    """At least ``args.seconds`` and ``args.results`` results (at most ``args.longest`` s): the
    pipeline's results per second, and per page its rates (per s of the browser's clock), its
    frames shown per result produced meanwhile (the page's newest result index before and
    after: no frame at the span's edges miscounted) and the frames the server skipped for it."""
    time.sleep(2.0)  # the probes' first frames
    before = [page.evaluate(READ) for page in pages]
    produced0, t0 = processed(client, headers), time.monotonic()
    while True:
        time.sleep(1.0)
        produced1, t1 = processed(client, headers), time.monotonic()
        enough = t1 - t0 >= args.seconds and produced1 - produced0 >= args.results
        if enough or t1 - t0 >= args.longest:
            break
    after = [page.evaluate(READ) for page in pages]
    rate = (produced1 - produced0) / (t1 - t0)
    rates = []
    for a, b in zip(before, after, strict=True):
        span = (b["now"] - a["now"]) / 1000.0  # the browser's own clock
        results = max(b["index"] - a["index"], 1)
        rates.append(
            {
                "shown": (b["shown"] - a["shown"]) / span,
                "ratio": (b["shown"] - a["shown"]) / results,
                "painted": (b["painted"] - a["painted"]) / results,
                "results": b["index"] - a["index"],
                "missed": b["missed"] - a["missed"],
            }
        )
    return rate, rates


def each(rates: list[dict[str, float]], key: str, form: str) -> str:
    """One figure of every page, formatted, in a line."""
    return " ".join(format(r[key], form) for r in rates)


def run_size(browser: Any, scale: float, args: argparse.Namespace) -> None:
    """Both page counts at one image size, printed."""
    with tempfile.TemporaryDirectory() as tmp:
        server, base = start_service(Path(tmp) / "var", scale, args.fps)
        try:
            with httpx.Client(base_url=base, timeout=60) as client:
                headers = wait_ready(client, server)
                size = f"{round(1292 * scale)}x{round(964 * scale)}"
                print(f"\n{size} (scale {scale:g}), cameras at {args.fps:g} fps")
                for n in args.pages:
                    pages = [open_live(browser, base) for _ in range(n)]
                    try:
                        rate, rates = measure(pages, client, headers, args)
                    finally:
                        for page in pages:
                            page.context.close()
                    print(
                        f"  {n} page{'s' if n > 1 else ' '}: pipeline {rate:.2f} results/s; "
                        f"shown {each(rates, 'shown', '.2f')} /s; "
                        f"shown/produced {each(rates, 'ratio', '.2f')} "
                        f"over {each(rates, 'results', '.0f')} results; "
                        f"painted {each(rates, 'painted', '.2f')}; "
                        f"missed {each(rates, 'missed', '.0f')}"
                    )
        finally:
            server.terminate()
            server.wait(30)


def main() -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="shortest span of a run")
    parser.add_argument("--results", type=int, default=8, help="fewest results in a run")
    parser.add_argument("--longest", type=float, default=180.0, help="longest span of a run, s")
    parser.add_argument("--scales", default="0.5,0.25", help="simulated image scales")
    parser.add_argument("--pages", default="1,3", help="browser pages at once, per run")
    parser.add_argument("--fps", type=float, default=5.0, help="simulated camera rate")
    args = parser.parse_args()
    args.pages = [int(n) for n in args.pages.split(",")]
    executable = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    if executable is None:
        print(f"skipped: no {CHROMIUM} (scripts/system-deps.sh installs Debian's chromium)")
        return 0  # make bench goes on with the others
    if not (FRONTEND_DIR / "index.html").is_file():
        print(f"skipped: the dashboard is not built ({FRONTEND_DIR}): run make frontend")
        return 0
    from playwright.sync_api import sync_playwright

    print(
        f"Live view in headless Chromium against the pipeline, runs of {args.seconds:g} s and "
        f"{args.results} results at least (shown/produced: frames shown in the page per result "
        f"produced meanwhile; painted: reached the screen, per result)"
    )
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=executable, args=ARGS)
        try:
            for scale in (float(s) for s in args.scales.split(",")):
                run_size(browser, scale, args)
        finally:
            browser.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
