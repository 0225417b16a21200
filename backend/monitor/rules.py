"""Alarm rules on canister telemetry: thresholds with hysteresis, rate of rise, failed sensors.

Pure logic on plain numbers: ``RuleEngine.observe(t_s, values)`` takes one telemetry sample (a
value per channel, ``nan`` for a sensor that does not answer) and ``tick(t_s)`` the passing of
time, and each returns the alarms that start or end (``Transition``). Storing, pushing and the
controller's ``SHUTDOWN`` are ``backend.monitor.alarms``'s business.

Kinds of rule:

- ``above`` / ``below``: raised after ``confirm`` readings in a row at or past ``threshold``,
  cleared when a reading is back past ``threshold -/+ hysteresis`` (a value sitting at the
  threshold does not flap). A ``nan`` reading breaks a run and clears nothing (the sensor rule
  reports it).
- ``rise``: the least-squares slope of the channel over the last ``window_s`` seconds, in units
  per minute (a leak: humidity climbing), once the readings span 90 % of the window; raised at
  ``threshold`` per minute (``confirm`` evaluations in a row), cleared below ``threshold -
  hysteresis``.
- ``sensor``: the channel has read ``nan`` for ``threshold`` seconds (a sensor that stopped
  answering); cleared at its next finite reading.
- ``silence``: no sample at all for ``threshold`` seconds (the link is down or the controller
  is silent); cleared by the next sample. It has no channel.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, model_validator

CHANNELS: dict[str, str] = {
    "cpu_c": "C",
    "ssd_c": "C",
    "bat_c": "C",
    "air_c": "C",
    "rh_pct": "%",
    "supply_v": "V",
}
"""Telemetry channels a rule can watch, with their units (``TelemetrySample`` field names)."""

RISE_SPAN = 0.9
"""A ``rise`` rule is evaluated once its readings span this fraction of its window."""

Kind = Literal["above", "below", "rise", "sensor", "silence"]
Level = Literal["warning", "critical"]


class Rule(BaseModel):
    """One alarm rule (see the module docstring for each kind).

    Attributes:
        name: unique id, lower case (``cpu_warning``); the ``rule`` of the alarms it raises.
        kind: ``above``, ``below``, ``rise``, ``sensor`` or ``silence``.
        channel: the telemetry channel (``CHANNELS``); None only for ``silence``.
        level: ``warning`` or ``critical`` (critical sends the controller ``SHUTDOWN``).
        threshold: the channel's unit for above/below, its unit per minute for ``rise``,
            seconds for ``sensor`` and ``silence``.
        hysteresis: how far back past the threshold a value must come to clear (same unit).
        confirm: readings (or ``rise`` evaluations) in a row past the threshold before raising.
        window_s: the ``rise`` window, seconds.
        enabled: False keeps the rule listed but never raises.
        title: what the alarm is, for people ("CPU heat sink hot").
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = Field(pattern=r"^[a-z][a-z0-9_]{0,59}$")
    kind: Kind
    channel: str | None = None
    level: Level
    threshold: float = Field(allow_inf_nan=False)
    hysteresis: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)
    confirm: int = Field(default=1, ge=1, le=1000)
    window_s: float = Field(default=60.0, gt=0.0, le=3600.0, allow_inf_nan=False)
    enabled: bool = True
    title: str = ""

    @model_validator(mode="after")
    def _check(self) -> Rule:
        if self.kind == "silence":
            if self.channel is not None:
                raise ValueError(f"rule {self.name}: a silence rule has no channel")
        elif self.channel not in CHANNELS:
            raise ValueError(
                f"rule {self.name}: channel must be one of {', '.join(CHANNELS)}, "
                f"not {self.channel!r}"
            )
        if self.kind in ("sensor", "silence") and self.threshold <= 0:
            raise ValueError(f"rule {self.name}: a {self.kind} threshold is seconds, > 0")
        return self

    def describe(self, value: float | None) -> str:
        """A one-line message for an alarm of this rule fired by ``value``."""
        unit = CHANNELS.get(self.channel or "", "")
        title = self.title or self.name
        shown = "no reading" if value is None else f"{value:g} {unit}".strip()
        if self.kind == "above":
            return f"{title}: {shown} (limit {self.threshold:g} {unit})"
        if self.kind == "below":
            return f"{title}: {shown} (minimum {self.threshold:g} {unit})"
        if self.kind == "rise":
            return f"{title}: rising {shown}/min (limit {self.threshold:g} {unit}/min)"
        if self.kind == "sensor":
            return f"{title}: no reading for {self.threshold:g} s"
        return f"{title}: nothing from the controller for {self.threshold:g} s"

    def describe_clear(self, value: float | None) -> str:
        """A one-line message for the end of this rule's alarm, said with the clearing ``value``.

        ``"64.1 C, back under 68 C (hysteresis)"``: the reading that cleared it and the level it
        came back past (``threshold -/+ hysteresis``), not the message of the raise.
        """
        unit = CHANNELS.get(self.channel or "", "")
        shown = "" if value is None else f"{round(value, 1):g} {unit}".strip()
        if self.kind in ("above", "below", "rise"):
            sign = -1.0 if self.kind in ("above", "rise") else 1.0
            side = "over" if self.kind == "below" else "under"
            level = self.threshold + sign * self.hysteresis
            per = "/min" if self.kind == "rise" else ""
            why = " (hysteresis)" if self.hysteresis > 0 else ""
            what = f"rising {shown}{per}" if self.kind == "rise" else shown
            return f"{what}, back {side} {level:g} {unit}{per}{why}".replace("  ", " ")
        if self.kind == "sensor":
            return f"reading again: {shown}" if shown else "reading again"
        return "the controller answers again"


def _rule(
    name: str, kind: Kind, channel: str | None, level: Level, threshold: float, **kw: object
) -> Rule:
    return Rule.model_validate(
        {"name": name, "kind": kind, "channel": channel, "level": level, "threshold": threshold}
        | kw
    )


DEFAULT_RULES: tuple[Rule, ...] = (
    # CPU heat sink: the studies' figures (60 C in water under full load, 68 C seen in a lake).
    _rule("cpu_warning", "above", "cpu_c", "warning", 60.0, hysteresis=2.0, confirm=3,
          title="CPU heat sink hot"),
    _rule("cpu_critical", "above", "cpu_c", "critical", 70.0, hysteresis=2.0, confirm=3,
          title="CPU heat sink too hot"),
    # SSD: consumer SSDs are rated to 70 C, where the controller cuts the power; ours shuts down
    # in order 5 C (six LM35 accuracies) before it.
    _rule("ssd_warning", "above", "ssd_c", "warning", 55.0, hysteresis=2.0, confirm=3,
          title="SSD hot"),
    _rule("ssd_critical", "above", "ssd_c", "critical", 65.0, hysteresis=2.0, confirm=3,
          title="SSD too hot"),
    # Batteries: lithium cells age fast above 45 C; the controller cuts at 55 C.
    _rule("bat_warning", "above", "bat_c", "warning", 45.0, hysteresis=2.0, confirm=3,
          title="batteries warm"),
    _rule("bat_critical", "above", "bat_c", "critical", 50.0, hysteresis=2.0, confirm=3,
          title="batteries too hot"),
    # Humidity: above 60 % is the studies' sign of water in the canister; the controller cuts at
    # 75 %, ours at 70 % (one DHT11 accuracy, 5 %, before it). The DHT11 reads whole percent with
    # a few percent of jitter: a 3 % hysteresis.
    _rule("rh_warning", "above", "rh_pct", "warning", 60.0, hysteresis=3.0, confirm=2,
          title="humidity high (leak?)"),
    _rule("rh_critical", "above", "rh_pct", "critical", 70.0, hysteresis=3.0, confirm=2,
          title="humidity very high (leak)"),
    _rule("rh_rise", "rise", "rh_pct", "warning", 5.0, hysteresis=2.5, confirm=3, window_s=60.0,
          title="humidity rising fast (leak?)"),
    _rule("air_warning", "above", "air_c", "warning", 45.0, hysteresis=2.0, confirm=2,
          title="canister air hot"),
    # A 3S lithium pack (12.6 V full) is nearly empty at 10.5 V.
    _rule("supply_low", "below", "supply_v", "warning", 10.5, hysteresis=0.3, confirm=5,
          title="supply voltage low"),
    # Sensors that stop answering: the LM35s report every 200 ms, the DHT11 every 2 s (and
    # reads nan for its first second after a reset).
    _rule("cpu_sensor", "sensor", "cpu_c", "warning", 3.0, title="CPU temperature sensor failed"),
    _rule("ssd_sensor", "sensor", "ssd_c", "warning", 3.0, title="SSD temperature sensor failed"),
    _rule("bat_sensor", "sensor", "bat_c", "warning", 3.0,
          title="battery temperature sensor failed"),
    _rule("dht_sensor", "sensor", "rh_pct", "warning", 6.0, title="humidity sensor failed"),
    _rule("supply_sensor", "sensor", "supply_v", "warning", 3.0,
          title="supply voltage reading failed"),
    _rule("telemetry_lost", "silence", None, "warning", 3.0, title="telemetry lost"),
)  # fmt: skip


class RulesFile(BaseModel):
    """A rules file: changes to the defaults by name, new rules, and rules to drop.

    Attributes:
        rules: each entry names a rule; for a default rule only the fields to change are
            needed (``{"name": "cpu_warning", "threshold": 62}``), a new rule gives them all.
        replace_defaults: start from no rules instead of ``DEFAULT_RULES``.
    """

    model_config = ConfigDict(extra="forbid")

    rules: list[dict[str, object]] = Field(default_factory=list)
    replace_defaults: bool = False


class RulesError(ValueError):
    """A rules file that cannot be read or does not validate; the message says where."""


def merge_rules(base: Iterable[Rule], changes: Sequence[Mapping[str, object]]) -> list[Rule]:
    """``base`` with ``changes`` applied by name (new names appended), every rule validated.

    Raises:
        RulesError: an entry without a name, a duplicate, or a rule that does not validate.
    """
    rules = {rule.name: rule for rule in base}
    seen: set[str] = set()
    for index, change in enumerate(changes):
        name = change.get("name")
        if not isinstance(name, str):
            raise RulesError(f"rule {index + 1}: needs a name")
        if name in seen:
            raise RulesError(f"rule {name}: given twice")
        seen.add(name)
        current = rules[name].model_dump() if name in rules else {}
        try:
            rules[name] = Rule.model_validate(current | dict(change))
        except ValidationError as exc:
            raise RulesError(f"rule {name}: {_first_error(exc)}") from None
    return list(rules.values())


def load_rules(path: Path | None) -> list[Rule]:
    """The rules in force: ``DEFAULT_RULES`` changed by the JSON or YAML file at ``path``.

    Raises:
        RulesError: the file is missing, unreadable, or its rules do not validate.
    """
    if path is None:
        return list(DEFAULT_RULES)
    try:
        document = yaml.safe_load(Path(path).read_text(encoding="utf-8"))  # JSON is YAML too
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise RulesError(f"alarm rules {path}: {exc}") from None
    try:
        parsed = TypeAdapter(RulesFile).validate_python(document or {})
    except ValidationError as exc:
        raise RulesError(f"alarm rules {path}: {_first_error(exc)}") from None
    base = () if parsed.replace_defaults else DEFAULT_RULES
    try:
        return merge_rules(base, parsed.rules)
    except RulesError as exc:
        raise RulesError(f"alarm rules {path}: {exc}") from None


def _first_error(exc: ValidationError) -> str:
    error = exc.errors()[0]
    where = ".".join(str(part) for part in error["loc"])
    return f"{where}: {error['msg']}" if where else str(error["msg"])


@dataclass(frozen=True)
class Transition:
    """An alarm condition that started or ended.

    Attributes:
        rule: the rule.
        active: True when the condition started (raise), False when it ended (clear).
        value: the reading that decided it (units per minute for ``rise``; None if none).
        t_s: the time of that reading, seconds.
    """

    rule: Rule
    active: bool
    value: float | None
    t_s: float

    @property
    def message(self) -> str:
        """What happened, for people: the raise's reading and limit, or the clearing reading."""
        if self.active:
            return self.rule.describe(self.value)
        return self.rule.describe_clear(self.value)


class _Evaluator:
    """The state of one rule; subclasses decide when it starts and ends."""

    def __init__(self, rule: Rule) -> None:
        self.rule = rule
        self.active = False
        self._run = 0

    def observe(self, t_s: float, value: float) -> Transition | None:
        return None

    def tick(self, t_s: float, last_sample_s: float | None) -> Transition | None:
        return None

    def _confirmed(self, t_s: float, past: bool, value: float) -> Transition | None:
        """Count a reading past the threshold toward ``confirm``; raise when it is reached."""
        self._run = self._run + 1 if past else 0
        if not self.active and self._run >= self.rule.confirm:
            return self._set(True, value, t_s)
        return None

    def _set(self, active: bool, value: float | None, t_s: float) -> Transition:
        self.active = active
        self._run = 0
        return Transition(self.rule, active, value, t_s)


class _Threshold(_Evaluator):
    def observe(self, t_s: float, value: float) -> Transition | None:
        if math.isnan(value):
            self._run = 0
            return None
        sign = 1.0 if self.rule.kind == "above" else -1.0
        if self.active:
            back = sign * (value - self.rule.threshold) < -self.rule.hysteresis
            return self._set(False, value, t_s) if back else None
        return self._confirmed(t_s, sign * (value - self.rule.threshold) >= 0.0, value)


class _Rise(_Evaluator):
    def __init__(self, rule: Rule) -> None:
        super().__init__(rule)
        self._window: deque[tuple[float, float]] = deque()

    def observe(self, t_s: float, value: float) -> Transition | None:
        if math.isnan(value):
            return None
        self._window.append((t_s, value))
        while self._window and self._window[0][0] < t_s - self.rule.window_s:
            self._window.popleft()
        slope = rise_per_min(self._window, self.rule.window_s)
        if slope is None:
            return None
        if self.active:
            back = slope < self.rule.threshold - self.rule.hysteresis
            return self._set(False, slope, t_s) if back else None
        return self._confirmed(t_s, slope >= self.rule.threshold, slope)


def rise_per_min(readings: Sequence[tuple[float, float]], window_s: float) -> float | None:
    """The least-squares slope of (time s, value) readings, value units per minute.

    Returns:
        None until the readings span ``RISE_SPAN`` of ``window_s``.
    """
    if len(readings) < 2 or readings[-1][0] - readings[0][0] < RISE_SPAN * window_s:
        return None
    table = np.asarray(readings, dtype=np.float64)
    t = table[:, 0] - table[:, 0].mean()
    v = table[:, 1] - table[:, 1].mean()
    return float((t @ v) / (t @ t) * 60.0)


class _Sensor(_Evaluator):
    def __init__(self, rule: Rule) -> None:
        super().__init__(rule)
        self._nan_since: float | None = None

    def observe(self, t_s: float, value: float) -> Transition | None:
        if not math.isnan(value):
            self._nan_since = None
            return self._set(False, value, t_s) if self.active else None
        if self._nan_since is None:
            self._nan_since = t_s
        if not self.active and t_s - self._nan_since >= self.rule.threshold:
            return self._set(True, None, t_s)
        return None


class _Silence(_Evaluator):
    def observe(self, t_s: float, value: float) -> Transition | None:
        return self._set(False, None, t_s) if self.active else None

    def tick(self, t_s: float, last_sample_s: float | None) -> Transition | None:
        if self.active or last_sample_s is None:
            return None  # nothing heard yet: the controller's health check says so
        if t_s - last_sample_s >= self.rule.threshold:
            return self._set(True, None, t_s)
        return None


_EVALUATORS: dict[str, type[_Evaluator]] = {
    "above": _Threshold,
    "below": _Threshold,
    "rise": _Rise,
    "sensor": _Sensor,
    "silence": _Silence,
}


class RuleEngine:
    """The state of every enabled rule, fed with telemetry samples and the clock.

    Args:
        rules: the rules in force (names unique).
    """

    def __init__(self, rules: Iterable[Rule]) -> None:
        self.rules = list(rules)
        names = [rule.name for rule in self.rules]
        if len(set(names)) != len(names):
            raise RulesError("rule names must be unique")
        self._evaluators = [_EVALUATORS[rule.kind](rule) for rule in self.rules if rule.enabled]
        self._last_sample_s: float | None = None

    def observe(self, t_s: float, values: Mapping[str, float]) -> list[Transition]:
        """One telemetry sample at ``t_s`` seconds; a missing channel counts as ``nan``."""
        self._last_sample_s = t_s
        out = []
        for evaluator in self._evaluators:
            channel = evaluator.rule.channel
            value = math.nan if channel is None else float(values.get(channel, math.nan))
            transition = evaluator.observe(t_s, value)
            if transition is not None:
                out.append(transition)
        return out

    def tick(self, t_s: float) -> list[Transition]:
        """The clock at ``t_s`` seconds (for ``silence`` rules), with or without a sample."""
        out = []
        for evaluator in self._evaluators:
            transition = evaluator.tick(t_s, self._last_sample_s)
            if transition is not None:
                out.append(transition)
        return out

    def assume_active(self, name: str) -> bool:
        """Mark a rule's condition as holding (an alarm left open by an earlier run).

        The next readings then clear it, or keep it, without raising it a second time.

        Returns:
            False when no enabled rule has that name.
        """
        for evaluator in self._evaluators:
            if evaluator.rule.name == name:
                evaluator.active = True
                return True
        return False

    def active(self) -> list[str]:
        """Names of the rules whose condition holds now."""
        return [e.rule.name for e in self._evaluators if e.active]
