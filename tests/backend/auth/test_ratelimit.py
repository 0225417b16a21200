"""The failed log-in limiter on a clock of the test's own (no waiting)."""

from __future__ import annotations

from backend.auth.ratelimit import FailureLimiter


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_a_key_is_blocked_at_the_limit_until_its_oldest_failure_leaves_the_window() -> None:
    clock = Clock()
    limiter = FailureLimiter(3, 60.0, clock=clock)
    for _ in range(2):
        limiter.fail(["user:ann"])
        clock.now += 10
    assert limiter.retry_after_s(["user:ann"]) == 0
    limiter.fail(["user:ann"])  # failures at 100, 110, 120
    assert limiter.retry_after_s(["user:ann"]) == 40  # at 120: the one at 100 leaves at 160
    clock.now = 159.5
    assert limiter.retry_after_s(["user:ann"]) == 1
    clock.now = 160.0
    assert limiter.retry_after_s(["user:ann"]) == 0


def test_keys_are_counted_apart_and_any_blocked_key_blocks() -> None:
    clock = Clock()
    limiter = FailureLimiter(2, 60.0, clock=clock)
    limiter.fail(["user:ann", "addr:a"])
    limiter.fail(["user:bob", "addr:a"])
    assert limiter.retry_after_s(["user:ann", "addr:b"]) == 0
    assert limiter.retry_after_s(["user:carl", "addr:a"]) == 60


def test_forget_clears_a_key_and_stale_keys_are_dropped() -> None:
    clock = Clock()
    limiter = FailureLimiter(1, 10.0, clock=clock)
    limiter.fail(["user:ann"])
    limiter.forget(["user:ann"])
    assert limiter.retry_after_s(["user:ann"]) == 0
    limiter.fail(["user:bob"])
    clock.now += 11
    assert limiter.retry_after_s(["user:bob"]) == 0
    assert not limiter._failures  # the table does not grow with old keys
