"""Alarm rules on plain numbers: thresholds with hysteresis and confirmation, rate of rise,
failed sensors, silence, and the rules file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from backend.monitor.rules import (
    DEFAULT_RULES,
    Rule,
    RuleEngine,
    RulesError,
    Transition,
    load_rules,
    merge_rules,
    rise_per_min,
)
from hw.protocol import spec


def rule(**fields: object) -> Rule:
    base: dict[str, object] = {"name": "r", "kind": "above", "channel": "cpu_c", "level": "warning"}
    return Rule.model_validate(base | fields)


def run(engine: RuleEngine, channel: str, values: list[float], *, dt: float = 0.2) -> list[str]:
    """Feed ``values`` one sample each; the transitions as "+name@i" / "-name@i"."""
    out = []
    for i, value in enumerate(values):
        for t in engine.observe(i * dt, {channel: value}):
            out.append(f"{'+' if t.active else '-'}{t.rule.name}@{i}")
    return out


def test_a_value_sitting_at_the_threshold_raises_once_and_does_not_flap() -> None:
    engine = RuleEngine([rule(threshold=60.0, hysteresis=2.0)])
    noisy = [59.9, 60.0, 59.9, 60.1, 59.0, 60.0, 58.5, 59.9]
    assert run(engine, "cpu_c", noisy) == ["+r@1"]
    assert engine.active() == ["r"]


def test_it_clears_only_below_threshold_minus_hysteresis() -> None:
    engine = RuleEngine([rule(threshold=60.0, hysteresis=2.0)])
    assert run(engine, "cpu_c", [61.0, 58.0, 57.99, 59.0, 60.0]) == ["+r@0", "-r@2", "+r@4"]


def test_confirm_needs_readings_in_a_row_and_nan_breaks_the_run() -> None:
    engine = RuleEngine([rule(threshold=70.0, confirm=3)])
    assert run(engine, "cpu_c", [71.0, 71.0, math.nan, 71.0, 71.0, 69.0, 71.0, 71.0, 71.0]) == [
        "+r@8"
    ]


def test_nan_does_not_clear_an_active_threshold() -> None:
    engine = RuleEngine([rule(threshold=60.0)])
    assert run(engine, "cpu_c", [65.0, math.nan, math.nan]) == ["+r@0"]
    assert engine.active() == ["r"]


def test_below_rule_mirrors_above() -> None:
    engine = RuleEngine([rule(kind="below", channel="supply_v", threshold=10.5, hysteresis=0.3)])
    assert run(engine, "supply_v", [12.0, 10.5, 10.7, 10.81, 10.0]) == ["+r@1", "-r@3", "+r@4"]


def test_rise_per_min_is_the_least_squares_slope() -> None:
    t = np.arange(0.0, 60.0, 0.2)
    readings = list(zip(t.tolist(), (35.0 + 6.0 * t / 60.0).tolist(), strict=True))
    assert rise_per_min(readings, 60.0) == pytest.approx(6.0)
    assert rise_per_min(readings[:100], 60.0) is None  # 20 s of a 60 s window: too soon


def test_a_leak_is_caught_by_its_rate_long_before_the_level() -> None:
    """DHT11-like readings: whole percent, +-1.5 % jitter, a new reading every 2 s."""
    rng = np.random.default_rng(1)
    engine = RuleEngine(
        [
            rule(name="rise", kind="rise", channel="rh_pct", threshold=5.0, hysteresis=2.5,
                 confirm=3, window_s=60.0),
            rule(name="level", channel="rh_pct", threshold=60.0, hysteresis=3.0),
        ]
    )  # fmt: skip
    events: list[tuple[str, bool, float]] = []
    reading = 35.0
    for i in range(int(360 / 0.2)):  # 6 minutes at 5 Hz, a leak of 8 %/min from minute 2
        t = i * 0.2
        true = 35.0 + max(t - 120.0, 0.0) * 8.0 / 60.0
        if i % 10 == 0:
            reading = float(round(true + rng.uniform(-1.5, 1.5)))
        events += [(x.rule.name, x.active, t) for x in engine.observe(t, {"rh_pct": reading})]
    raised = {name: t for name, active, t in events if active}
    assert not [e for e in events if e[2] < 120.0]  # no false alarm from the jitter
    assert 120.0 < raised["rise"] < 180.0  # within a minute of the start of the leak
    assert raised["rise"] + 60.0 < raised["level"]  # 60 % comes 3 minutes into the leak
    assert not [e for e in events if not e[1]]  # still leaking: nothing cleared


def test_rise_clears_when_the_humidity_settles() -> None:
    engine = RuleEngine([rule(kind="rise", channel="rh_pct", threshold=5.0, hysteresis=2.5,
                              window_s=30.0)])  # fmt: skip
    out = []
    for i in range(int(150 / 0.5)):
        t = i * 0.5
        value = 40.0 + min(t, 60.0) * 10.0 / 60.0  # 10 %/min for a minute, then flat
        out += [(x.active, t) for x in engine.observe(t, {"rh_pct": value})]
    assert [a for a, _ in out] == [True, False]
    assert 27.0 <= out[0][1] <= 28.0  # as soon as the readings span 90 % of the window
    assert 60.0 < out[1][1] < 90.0


def test_a_sensor_that_reads_nan_for_long_enough_raises_and_its_next_reading_clears() -> None:
    engine = RuleEngine([rule(kind="sensor", threshold=3.0)])
    values = [40.0] + [math.nan] * 15 + [40.0]  # 0.2 s apart: nan from 0.2 s to 3.0 s
    assert run(engine, "cpu_c", values) == []  # 2.8 s of nan: not yet
    engine = RuleEngine([rule(kind="sensor", threshold=3.0)])
    values = [40.0] + [math.nan] * 16 + [40.0]  # nan 0.2 .. 3.2 s
    assert run(engine, "cpu_c", values) == ["+r@16", "-r@17"]


def test_the_dht11_nan_before_its_first_reading_is_no_sensor_failure() -> None:
    """The controller reports ``rh=nan`` until its first DHT11 reading, 1.02 s after reset."""
    engine = RuleEngine([r for r in DEFAULT_RULES if r.name == "dht_sensor"])
    first_s = (spec.AIR_FIRST_MS + spec.AIR_START_MS) / 1000.0
    values = [math.nan if i * 0.2 < first_s else 35.0 for i in range(50)]
    assert run(engine, "rh_pct", values) == []


def test_silence_raises_after_its_time_and_the_next_sample_clears_it() -> None:
    engine = RuleEngine([Rule(name="quiet", kind="silence", level="warning", threshold=3.0)])
    assert engine.tick(100.0) == []  # nothing heard yet: not a silence
    engine.observe(100.0, {})
    assert engine.tick(102.9) == []
    (raised,) = engine.tick(103.0)
    assert raised.active and raised.rule.name == "quiet"
    assert engine.tick(110.0) == []  # once
    (cleared,) = engine.observe(110.2, {})
    assert not cleared.active


def test_a_missing_channel_counts_as_nan() -> None:
    engine = RuleEngine([rule(kind="sensor", threshold=1.0)])
    assert [t.active for i in range(7) for t in engine.observe(i * 0.2, {})] == [True]


def test_an_adopted_alarm_is_cleared_by_readings_not_raised_again() -> None:
    engine = RuleEngine([rule(threshold=60.0, hysteresis=2.0)])
    assert engine.assume_active("r") and not engine.assume_active("nope")
    assert run(engine, "cpu_c", [65.0, 66.0, 50.0]) == ["-r@2"]


def test_disabled_rules_never_raise() -> None:
    engine = RuleEngine([rule(threshold=60.0, enabled=False)])
    assert run(engine, "cpu_c", [99.0] * 5) == []


def test_transition_messages_say_value_and_limit() -> None:
    (t,) = RuleEngine([rule(threshold=60.0, title="CPU hot")]).observe(0.0, {"cpu_c": 61.5})
    assert isinstance(t, Transition)
    assert t.message == "CPU hot: 61.5 C (limit 60 C)"


def test_a_clear_message_says_the_clearing_value_and_the_level_it_came_back_past() -> None:
    engine = RuleEngine([rule(threshold=70.0, hysteresis=2.0, confirm=1)])
    engine.observe(0.0, {"cpu_c": 71.0})
    (cleared,) = engine.observe(1.0, {"cpu_c": 64.13})
    assert not cleared.active
    assert cleared.message == "64.1 C, back under 68 C (hysteresis)"
    low = Rule(name="low", kind="below", channel="supply_v", level="warning", threshold=10.5,
               hysteresis=0.3)  # fmt: skip
    assert low.describe_clear(10.9) == "10.9 V, back over 10.8 V (hysteresis)"
    rise = Rule(name="r", kind="rise", channel="rh_pct", level="warning", threshold=5.0,
                hysteresis=2.5)  # fmt: skip
    assert rise.describe_clear(1.04) == "rising 1 %/min, back under 2.5 %/min (hysteresis)"
    sensor = Rule(name="s", kind="sensor", channel="cpu_c", level="warning", threshold=3.0)
    assert sensor.describe_clear(30.0) == "reading again: 30 C"
    silence = Rule(name="q", kind="silence", level="warning", threshold=3.0)
    assert silence.describe_clear(None) == "the controller answers again"


def test_default_rules_sit_below_the_controllers_own_shutdown() -> None:
    controller = dict(spec.SHUTDOWN_THRESHOLDS)
    by_name = {r.name: r for r in DEFAULT_RULES}
    assert by_name["cpu_warning"].threshold == 60.0 and by_name["cpu_critical"].threshold == 70.0
    assert by_name["rh_warning"].threshold == 60.0
    for name, channel in (("cpu", "cpu_c"), ("ssd", "ssd_c"), ("bat", "bat_c"), ("rh", "rh_pct")):
        critical = by_name[f"{name}_critical"]
        assert critical.channel == channel and critical.level == "critical"
        assert critical.threshold < controller[name]
        assert by_name[f"{name}_warning"].threshold < critical.threshold
    assert len(by_name) == len(DEFAULT_RULES)


def test_rules_are_validated() -> None:
    with pytest.raises(ValueError, match="channel must be one of"):
        rule(channel="cpu", threshold=1.0)
    with pytest.raises(ValueError, match="silence rule has no channel"):
        rule(kind="silence", threshold=3.0)
    with pytest.raises(ValueError):
        rule(threshold=math.nan)
    with pytest.raises(ValueError):
        rule(threshold=1.0, hysteresis=-1.0)
    with pytest.raises(ValueError):
        rule(threshold=1.0, level="fatal")
    with pytest.raises(ValueError, match="seconds"):
        rule(kind="sensor", threshold=0.0)
    with pytest.raises(RulesError, match="unique"):
        RuleEngine([rule(threshold=1.0), rule(threshold=2.0)])


def test_a_rules_file_changes_defaults_by_name_adds_and_disables(tmp_path: Path) -> None:
    path = tmp_path / "rules.yaml"
    path.write_text(
        "rules:\n"
        "  - {name: cpu_warning, threshold: 62}\n"
        "  - {name: rh_rise, enabled: false}\n"
        "  - {name: air_cold, kind: below, channel: air_c, level: warning, threshold: 2}\n"
    )
    rules = {r.name: r for r in load_rules(path)}
    assert rules["cpu_warning"].threshold == 62.0
    assert rules["cpu_warning"].hysteresis == 2.0  # the rest of the default stays
    assert not rules["rh_rise"].enabled
    assert rules["air_cold"].kind == "below"
    assert len(rules) == len(DEFAULT_RULES) + 1
    json_path = tmp_path / "rules.json"
    json_path.write_text(json.dumps({"replace_defaults": True, "rules": [
        {"name": "only", "kind": "above", "channel": "cpu_c", "level": "critical",
         "threshold": 75}]}))  # fmt: skip
    assert [r.name for r in load_rules(json_path)] == ["only"]
    assert load_rules(None) == list(DEFAULT_RULES)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("rules: [{threshold: 3}]", "needs a name"),
        ("rules: [{name: cpu_warning}, {name: cpu_warning}]", "given twice"),
        ("rules: [{name: cpu_warning, threshold: hot}]", "cpu_warning: threshold"),
        ("rules: [{name: new_rule, threshold: 3}]", "new_rule: kind"),
        ("rules: [{name: cpu_warning, colour: red}]", "colour"),
        ("rulez: []", "rulez"),
        ("rules: [", "rules.yaml"),
    ],
)
def test_a_bad_rules_file_is_refused_with_where(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "rules.yaml"
    path.write_text(text)
    with pytest.raises(RulesError, match=message):
        load_rules(path)
    with pytest.raises(RulesError, match=r"missing\.yaml"):
        load_rules(tmp_path / "missing.yaml")


def test_merge_rules_keeps_order_and_appends_new() -> None:
    merged = merge_rules(DEFAULT_RULES[:2], [{"name": "x", "kind": "silence", "level": "warning",
                                              "threshold": 5}])  # fmt: skip
    assert [r.name for r in merged] == ["cpu_warning", "cpu_critical", "x"]
