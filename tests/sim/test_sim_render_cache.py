"""The process-wide camera ray cache: bounded, shared, and safe for sessions on several threads."""

from __future__ import annotations

import threading
from typing import Any

import pytest

from hw.sim import render
from hw.sim.camera import PinholeCamera
from hw.sim.rig import RigDescription

RIG = RigDescription()


def _camera(scale: float) -> PinholeCamera:
    base = PinholeCamera(K=RIG.K("left"), dist=RIG.dist("left"), image_size=RIG.image_size)
    return base.scaled(scale)


def _rays(camera: PinholeCamera) -> render.CameraRays:
    return render.camera_rays(camera, medium="air", rig=RIG, supersample=1)


@pytest.fixture
def small_cache(monkeypatch: pytest.MonkeyPatch) -> dict[Any, render.CameraRays]:
    cache: dict[Any, render.CameraRays] = {}
    monkeypatch.setattr(render, "_RAY_CACHE", cache)
    monkeypatch.setattr(render, "RAY_CACHE_SIZE", 1)
    return cache


def test_a_miss_on_another_thread_keeps_the_cache_bounded(
    small_cache: dict[Any, render.CameraRays], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Thread A computes set a while the main thread computes and stores set b: when A stores a,
    the cache still holds at most ``RAY_CACHE_SIZE`` sets (eviction happens at insertion)."""
    slow, fast, old = _camera(0.02), _camera(0.03), _camera(0.04)
    _rays(old)
    compute = render._compute_rays
    entered, release = threading.Event(), threading.Event()

    def held(camera: PinholeCamera, **kwargs: Any) -> render.CameraRays:
        if camera is slow:
            entered.set()
            release.wait()
        return compute(camera, **kwargs)

    monkeypatch.setattr(render, "_compute_rays", held)
    result: list[render.CameraRays] = []
    thread = threading.Thread(target=lambda: result.append(_rays(slow)))
    thread.start()
    entered.wait()
    fast_rays = _rays(fast)
    release.set()
    thread.join()
    assert len(small_cache) == 1
    assert result[0].shape[:2] == (slow.image_size[1], slow.image_size[0])
    assert fast_rays.shape[:2] == (fast.image_size[1], fast.image_size[0])


def test_two_threads_computing_one_set_share_the_first_stored(
    small_cache: dict[Any, render.CameraRays], monkeypatch: pytest.MonkeyPatch
) -> None:
    camera = _camera(0.02)
    compute = render._compute_rays
    both_inside = threading.Barrier(2)

    def together(camera: PinholeCamera, **kwargs: Any) -> render.CameraRays:
        both_inside.wait()  # neither has stored its set yet
        return compute(camera, **kwargs)

    monkeypatch.setattr(render, "_compute_rays", together)
    results: list[render.CameraRays] = []
    threads = [threading.Thread(target=lambda: results.append(_rays(camera))) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(results) == 2 and results[0] is results[1]
    assert list(small_cache.values()) == [results[0]]


def test_the_least_recently_used_set_is_evicted(
    small_cache: dict[Any, render.CameraRays], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(render, "RAY_CACHE_SIZE", 2)
    a, b, c = _camera(0.02), _camera(0.03), _camera(0.04)
    rays_a = _rays(a)
    _rays(b)
    assert _rays(a) is rays_a  # a hit: a is now the most recently used
    _rays(c)  # evicts b
    assert _rays(a) is rays_a
    assert [key[2] for key in small_cache] == [c.image_size, a.image_size]
    assert not rays_a.directions.flags.writeable
