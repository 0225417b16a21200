"""The pipeline thread: newest pair only (drops counted), bad sources, subscribers, reloads."""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.live import LiveCalibration, LivePipeline, LiveResult, LiveSettings, store_loader
from backend.live.settings import CloudSettings
from backend.stereo.calib_file import stereo_model_from_dict
from calib_store import versions
from calib_store.db import open_store
from hw.cameras import FramePair
from tests.backend.live.helpers import pinhole_doc, shifted_pair

W, H = 320, 240
PATIENCE_S = 60.0
"""How long a test waits for the pipeline thread to get somewhere (a hang guard, not a limit)."""

NO_CLOUD = LiveSettings(cloud=CloudSettings(enabled=False))


def calibration(width: int = W, height: int = H, key: str = "v1") -> LiveCalibration:
    model = stereo_model_from_dict(pinhole_doc(width, height, fx=400.0, baseline_m=0.1))
    return LiveCalibration(model, (1,), "exact", 0, key)


def fixed(cal: LiveCalibration) -> Callable[[int | None, bool], LiveCalibration]:
    return lambda _s, _extrapolate: cal


def pair(seq: int, *, width: int = W, height: int = H, steps: Any = (0, 0)) -> FramePair:
    left, right = shifted_pair(width, height, 20, seed=seq % 3)
    return FramePair(seq, 100.0 + seq, 100.0 + seq - 0.004, left, right, steps)


def until(condition: Callable[[], bool]) -> None:
    """Wait for ``condition`` (polling); fail the test if the thread never gets there."""
    deadline = time.monotonic() + PATIENCE_S
    while not condition():
        assert time.monotonic() < deadline, "the pipeline never got there"
        time.sleep(0.005)


@pytest.fixture
def running() -> Iterator[list[LivePipeline]]:
    """Pipelines a test starts; stopped at the end."""
    started: list[LivePipeline] = []
    yield started
    for pipeline in started:
        pipeline.stop()


def start(started: list[LivePipeline], *args: Any, **kwargs: Any) -> LivePipeline:
    pipeline = LivePipeline(*args, **kwargs)
    pipeline.start()
    started.append(pipeline)
    return pipeline


class Producer:
    """A camera much faster than the pipeline: a new pair every ~1 ms in a thread."""

    def __init__(self, width: int, height: int) -> None:
        left, right = shifted_pair(width, height, 20)
        self.images = (left, right)
        self.latest: FramePair | None = FramePair(0, 0.0, 0.0, left, right, (0, 0))
        self.first_taken = threading.Event()
        self.stop = threading.Event()
        self.made = 1
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def __call__(self) -> FramePair | None:
        latest = self.latest
        if latest is not None and latest.seq == 0:
            self.first_taken.set()
        return latest

    def _run(self) -> None:
        self.first_taken.wait()
        while not self.stop.is_set():
            time.sleep(0.001)
            t = time.time()
            self.latest = FramePair(self.made, t, t, *self.images, (0, 0))
            self.made += 1


def test_only_the_newest_pair_is_processed_and_drops_are_counted(
    running: list[LivePipeline],
) -> None:
    producer = Producer(640, 480)  # SGBM over 640x480 takes tens of ms: a slow stage
    seen: list[LiveResult] = []
    pipeline = LivePipeline(producer, fixed(calibration(640, 480)), settings=NO_CLOUD)
    pipeline.subscribe(seen.append)
    pipeline.start()
    running.append(pipeline)
    until(lambda: pipeline.status().processed >= 6)
    producer.stop.set()
    producer.thread.join()
    last_seq = producer.made - 1
    until(lambda: (r := pipeline.latest()) is not None and r.seq == last_seq)
    status = pipeline.status()
    assert status.dropped > 0
    # every pair the camera made was either processed or dropped, none twice
    assert status.processed + status.dropped == last_seq + 1
    assert pipeline.latest().dropped == status.dropped  # type: ignore[union-attr]
    until(lambda: bool(seen) and seen[-1].seq == last_seq)
    seqs = [r.seq for r in seen]
    assert seqs == sorted(set(seqs))
    assert status.state == "running" and status.fps > 0
    result = seen[-1]
    assert [name for name, _ in result.stages_ms] == [
        "calibration",
        "rectify",
        "disparity",
        "colour",
    ]
    assert all(ms >= 0 for _, ms in result.stages_ms)
    assert result.total_ms >= sum(ms for _, ms in result.stages_ms) - 1e-6


def test_a_slow_subscriber_does_not_hold_the_pipeline_up(running: list[LivePipeline]) -> None:
    counter = iter(range(10**9))
    release = threading.Event()
    got: list[int] = []

    def slow(result: LiveResult) -> None:
        got.append(result.seq)
        release.wait()

    def failing(result: LiveResult) -> None:
        raise RuntimeError("a broken publisher")

    pipeline = LivePipeline(lambda: pair(next(counter)), fixed(calibration()), settings=NO_CLOUD)
    blocked = pipeline.subscribe(slow)
    broken = pipeline.subscribe(failing)
    pipeline.start()
    running.append(pipeline)
    until(lambda: pipeline.status().processed >= 10)
    assert len(got) == 1 and blocked.delivered == 0  # still inside its first call
    assert blocked.skipped > 0
    until(lambda: broken.failures >= 2)
    release.set()
    until(lambda: blocked.delivered >= 2)


def test_garbage_errors_and_a_stopping_source(running: list[LivePipeline]) -> None:
    mode = {"now": "none"}
    good = [pair(0), pair(1), pair(0, steps=(0, 0))]
    left, right = good[0].left, good[0].right
    garbage: dict[str, Any] = {
        "string": "not a pair",
        "float": FramePair(5, 1.0, 1.0, left.astype(np.float32), right.astype(np.float32)),
        "shapes": FramePair(6, 1.0, 1.0, left, right[:-1]),
        "channels": FramePair(7, 1.0, 1.0, np.dstack([left, left[:, :, :1]]), right),
        "list": FramePair(8, 1.0, 1.0, left.tolist(), right),
        "steps": FramePair(9, 1.0, 1.0, left, right, ("a", "b")),  # type: ignore[arg-type]
        "empty": FramePair(10, 1.0, 1.0, left[:0], right[:0]),
    }

    def source() -> Any:
        now = mode["now"]
        if now == "none":
            return None
        if now == "raise":
            raise OSError("camera unplugged")
        if now in garbage:
            return garbage[now]
        return good[int(now)]

    pipeline = start(running, source, fixed(calibration()), settings=NO_CLOUD, stale_after_s=0.2)
    until(lambda: pipeline.status().detail == "the source has no pair")
    assert pipeline.status().state == "waiting" and pipeline.latest() is None
    mode["now"] = "0"
    first = pipeline.wait_result(after=0, timeout=PATIENCE_S)
    assert first is not None and first.seq == 0 and first.rectified
    assert first.skew_ms == pytest.approx(4.0)  # t_left - t_right
    # the same pair again: nothing new, and after a while the status says the camera stopped
    until(lambda: pipeline.status().detail.startswith("no new pair for"))
    assert pipeline.status().state == "waiting" and pipeline.status().processed == 1
    mode["now"] = "raise"
    until(lambda: pipeline.status().source_errors >= 2)
    assert pipeline.status().state == "error"
    assert pipeline.status().detail == "the source failed: camera unplugged"
    for count, name in enumerate(garbage, start=1):
        mode["now"] = name
        until(lambda count=count: pipeline.status().garbage == count)  # type: ignore[misc]
        assert pipeline.status().state == "error"
        assert pipeline.status().detail.startswith("garbage from the source: ")
    mode["now"] = "1"
    second = pipeline.wait_result(after=first.index, timeout=PATIENCE_S)
    assert second is not None and second.seq == 1 and second.index == 2
    assert pipeline.status().state == "running"
    # the source reopened: its seq starts again at 0, which is not counted as a drop
    mode["now"] = "2"
    third = pipeline.wait_result(after=second.index, timeout=PATIENCE_S)
    assert third is not None and third.seq == 0 and third.dropped == 0


def test_without_a_calibration_the_raw_images_are_shown(running: list[LivePipeline]) -> None:
    raw = pair(0)
    pipeline = start(running, lambda: raw)
    result = pipeline.wait_result(timeout=PATIENCE_S)
    assert result is not None and not result.rectified
    assert result.left is raw.left and result.disparity is None and result.cloud is None
    assert result.calibration.how == "none"
    assert result.stats()["warnings"] == ["no calibration source"]


def test_settings_change_while_running(running: list[LivePipeline]) -> None:
    counter = iter(range(10**9))
    pipeline = start(running, lambda: pair(next(counter)), fixed(calibration()), settings=NO_CLOUD)
    before = pipeline.wait_result(timeout=PATIENCE_S)
    assert before is not None and before.search is not None
    assert before.search.num_disparities == 80
    with pytest.raises(ValueError, match="multiple of 16"):
        pipeline.update_settings(matcher={"num_disparities": 20})
    pipeline.update_settings(
        matcher={"algorithm": "bm", "block_size": 15, "num_disparities": 32, "min_disparity": 0},
        cloud={"enabled": True, "max_points": 100},
    )

    def changed() -> bool:
        r = pipeline.latest()
        return r is not None and r.search is not None and r.search.num_disparities == 32

    until(changed)
    after = pipeline.wait_result(after=pipeline.latest().index, timeout=PATIENCE_S)  # type: ignore[union-attr]
    assert after is not None and after.cloud is not None and len(after.cloud.points_m) <= 100
    assert np.nanmedian(after.disparity[:, 60:]) == pytest.approx(20, abs=0.2)  # type: ignore[index]


def test_a_newly_activated_version_is_picked_up(
    tmp_path: Path, running: list[LivePipeline]
) -> None:
    store = open_store(tmp_path / "var")
    try:
        ids = []
        for baseline in (0.1, 0.2):
            with store.transaction() as session:
                doc = pinhole_doc(W, H, fx=400.0, baseline_m=baseline)
                v = versions.save_version(
                    session, "tank", "stereo", "air", doc, created_by="lab", verge_steps=0
                )
                ids.append(v.id)
        with store.transaction() as session:
            versions.activate(session, ids[0], by="lab", approve=True)
        counter = iter(range(10**9))
        steps = {"now": (0, 0)}
        pipeline = start(
            running,
            lambda: pair(next(counter), steps=steps["now"]),
            store_loader(store, "tank", "air"),
            settings=LiveSettings(cloud=CloudSettings(enabled=False), reload_interval_s=3600),
        )
        first = pipeline.wait_result(timeout=PATIENCE_S)
        assert first is not None and first.calibration.version_ids == (ids[0],)
        assert first.calibration.how == "exact" and first.baseline_m == pytest.approx(0.1)
        with store.transaction() as session:
            versions.activate(session, ids[1], by="lab", approve=True)
        pipeline.reload()  # what the activation route calls; the interval would do it too
        until(lambda: pipeline.latest().calibration.version_ids == (ids[1],))  # type: ignore[union-attr]
        assert pipeline.latest().baseline_m == pytest.approx(0.2)  # type: ignore[union-attr]
        # a new verge position is a new choice at once, without waiting for the interval
        steps["now"] = (-2, -2)
        until(lambda: pipeline.latest().calibration.how == "other_position")  # type: ignore[union-attr]
        assert pipeline.latest().warnings == (  # type: ignore[union-attr]
            f"calibration for S=0 used at S=-2 (version {ids[1]})",
        )
        # and the interval alone picks up a change
        pipeline.update_settings(reload_interval_s=0.05)
        with store.transaction() as session:
            versions.activate(session, ids[0], by="lab")
        until(lambda: pipeline.latest().calibration.version_ids == (ids[0],))  # type: ignore[union-attr]
    finally:
        for pipeline in running:
            pipeline.stop()
        store.close()


def test_results_are_read_only_and_encode_as_jpeg(running: list[LivePipeline]) -> None:
    raw = pair(0)
    pipeline = start(running, lambda: raw, fixed(calibration()), settings=NO_CLOUD)
    result = pipeline.wait_result(timeout=PATIENCE_S)
    assert result is not None and result.disparity is not None
    with pytest.raises(ValueError, match="read-only"):
        result.disparity[0, 0] = 1.0
    for name in ("left", "right", "disparity"):
        data = result.jpeg(name)
        assert data is not None and data[:2] == b"\xff\xd8"
    with pytest.raises(ValueError, match="image must be one of"):
        result.jpeg("cloud")


def test_the_same_pair_in_new_objects_is_processed_once(running: list[LivePipeline]) -> None:
    raw = pair(7)
    calls = []

    def source() -> FramePair:
        calls.append(1)
        return dataclasses.replace(raw)  # a new object each call, the same pair

    pipeline = start(running, source, fixed(calibration()), settings=NO_CLOUD, stale_after_s=0.2)
    until(lambda: pipeline.status().detail.startswith("no new pair for"))
    assert pipeline.status().processed == 1 and pipeline.status().dropped == 0
    assert len(calls) > 2


@dataclasses.dataclass(frozen=True)
class Faults:
    bad_frames: int = 0
    failures: int = 0
    detail: str = ""


def test_a_camera_failing_every_retry_is_logged_once_and_its_recovery_once(
    running: list[LivePipeline], caplog: pytest.LogCaptureFixture
) -> None:
    failed = "v4l2:///dev/video9,/dev/video10: left camera /dev/video9: cannot open; retrying"
    faults = {"now": Faults()}
    latest: dict[str, FramePair | None] = {"pair": None}
    caplog.set_level("INFO", logger="backend.live.pipeline")
    pipeline = start(
        running,
        lambda: latest["pair"],
        fixed(calibration()),
        settings=NO_CLOUD,
        faults=lambda: faults["now"],
    )
    for retry in range(1, 6):  # the runtime reopens the cameras: one more failure each time
        faults["now"] = Faults(failures=retry, detail=failed)
        until(lambda retry=retry: pipeline.status().source_errors == retry)  # type: ignore[misc]
        until(lambda: pipeline.status().detail == "the source has no pair")  # between retries
    other = "v4l2:///dev/video9,/dev/video10: the source ended; retrying"
    faults["now"] = Faults(failures=6, detail=other)  # failing another way: one more line
    until(lambda: pipeline.status().source_errors == 6)
    latest["pair"] = pair(0)
    until(lambda: pipeline.status().state == "running")
    lines = [(r.levelname, r.getMessage()) for r in caplog.records if "live pipeline:" in r.msg]
    assert lines == [
        ("WARNING", f"live pipeline: the cameras: {failed}"),
        ("WARNING", f"live pipeline: the cameras: {other}"),
        ("INFO", "live pipeline: running again (pair 0 with calibration v1)"),
    ]
