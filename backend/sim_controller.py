"""The built-in simulated canister controller: its URL options and its knobs while it runs.

``VERGECAL_SERIAL=sim`` starts the firmware simulator (``hw.serial.FirmwareSim``) in the service
on a pseudo-terminal; ``sim?medium=air&load=0.6&time_scale=50&leak=2`` gives it the options of
``vergecal rig simulate`` (``--medium``, ``--load``, ``--time-scale``, ``--leak``, ``--seed``)
plus ``ambient`` (degrees C). ``parse_sim_url`` checks them (``vergecal serve`` refuses a bad
one before the app starts); ``SimKnobs`` are what ``PUT /api/sim/controller`` changes while it
runs (operators train on alarms with it: docs/monitor.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from urllib.parse import parse_qs

from backend.config import SIMULATED
from hw.serial.firmware_sim import FirmwareSim

SIM_QUERY = ("medium", "load", "time_scale", "leak", "seed", "ambient")
"""The options a ``sim?...`` URL may carry."""
MIN_TIME_SCALE = 0.01
"""The slowest physics, times real time."""
MAX_TIME_SCALE = 1000.0
"""The fastest physics, times real time."""
MAX_LEAK = 600.0
"""The fastest leak, %RH per physics minute."""


@dataclass(frozen=True)
class SimOptions:
    """How the built-in simulator starts.

    Attributes:
        medium: ``water`` or ``air`` around the canister.
        load: compute load 0..1 (heats it).
        time_scale: physics time per second.
        leak: humidity rise, %RH per physics minute (0: sealed).
        seed: the random generator's seed (sensor offsets and noise).
        ambient_c: the medium's temperature, degrees C; None: 15 in water, 22 in air.
    """

    medium: str = "water"
    load: float = 0.0
    time_scale: float = 1.0
    leak: float = 0.0
    seed: int = 0
    ambient_c: float | None = None


@dataclass(frozen=True)
class SimKnobs:
    """The simulator's state that can change while it runs (each None: unchanged).

    Attributes:
        load: compute load 0..1.
        ambient_c: the medium's temperature, degrees C.
        leak: humidity rise, %RH per physics minute (0 stops it).
        rh_pct: the canister's humidity now, percent (a fresh desiccant after a leak).
        time_scale: physics time per second.
    """

    load: float | None = None
    ambient_c: float | None = None
    leak: float | None = None
    rh_pct: float | None = None
    time_scale: float | None = None


def is_simulated(url: str) -> bool:
    """True when ``url`` names the built-in simulator (``sim`` or ``sim?OPTIONS``)."""
    return url == SIMULATED or url.startswith(SIMULATED + "?")


def parse_sim_url(url: str) -> SimOptions:
    """The options of a ``sim`` or ``sim?name=value&...`` URL.

    Raises:
        ValueError: not a simulator URL, an unknown or repeated option, a value out of range.
    """
    if not is_simulated(url):
        raise ValueError(f"{url!r} is not the simulator (sim or sim?load=0.5&time_scale=10)")
    query = parse_qs(url[len(SIMULATED) + 1 :], keep_blank_values=True, strict_parsing=False)
    unknown = sorted(set(query) - set(SIM_QUERY))
    if unknown:
        raise ValueError(
            f"unknown option(s) {', '.join(unknown)} in {url!r} (known: {', '.join(SIM_QUERY)})"
        )
    repeated = sorted(name for name, values in query.items() if len(values) > 1)
    if repeated:
        raise ValueError(f"option(s) {', '.join(repeated)} given twice in {url!r}")
    given = {name: values[0] for name, values in query.items()}
    medium = given.get("medium", "water")
    if medium not in ("water", "air"):
        raise ValueError(f"medium must be water or air, not {medium!r} in {url!r}")
    try:
        seed = int(given.get("seed", "0"))
    except ValueError:
        raise ValueError(f"seed must be an integer in {url!r}") from None
    ambient = given.get("ambient")
    options = SimOptions(
        medium=medium,
        load=_number(given, "load", 0.0, url),
        time_scale=_number(given, "time_scale", 1.0, url),
        leak=_number(given, "leak", 0.0, url),
        seed=seed,
        ambient_c=None if ambient is None else _number(given, "ambient", 0.0, url),
    )
    check_knobs(
        SimKnobs(
            load=options.load,
            ambient_c=options.ambient_c,
            leak=options.leak,
            time_scale=options.time_scale,
        )
    )
    return options


def _number(given: dict[str, str], name: str, default: float, url: str) -> float:
    text = given.get(name)
    if text is None:
        return default
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{name} must be a number, not {text!r} in {url!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite in {url!r}")
    return value


def check_knobs(knobs: SimKnobs) -> None:
    """Refuse values the simulator cannot take.

    Raises:
        ValueError: load outside 0..1, a negative leak or one above ``MAX_LEAK``, a time scale
            outside ``MIN_TIME_SCALE``..``MAX_TIME_SCALE``, an ambient outside -5..60 C, a
            humidity outside 0..100 %.
    """
    checks = (
        ("load", knobs.load, 0.0, 1.0),
        ("leak", knobs.leak, 0.0, MAX_LEAK),
        ("ambient", knobs.ambient_c, -5.0, 60.0),
        ("rh_pct", knobs.rh_pct, 0.0, 100.0),
    )
    for name, value, low, high in checks:
        if value is not None and not low <= value <= high:
            raise ValueError(f"{name} must be within {low:g}..{high:g}, not {value:g}")
    scale = knobs.time_scale
    if scale is not None and not MIN_TIME_SCALE <= scale <= MAX_TIME_SCALE:
        raise ValueError(
            f"time_scale must be within {MIN_TIME_SCALE:g}..{MAX_TIME_SCALE:g}, not {scale:g}"
        )


def make_sim(options: SimOptions) -> FirmwareSim:
    """A ``FirmwareSim`` started as ``options`` say."""
    sim = FirmwareSim(
        seed=options.seed,
        medium=options.medium,
        time_scale=options.time_scale,
        ambient_c=options.ambient_c,
    )
    sim.load = options.load
    if options.leak > 0:
        sim.start_leak(options.leak)
    return sim


def knobs_of(sim: FirmwareSim) -> SimKnobs:
    """What the simulator's knobs are set to now."""
    physics = sim.physics
    return SimKnobs(
        load=sim.load,
        ambient_c=physics.ambient_c,
        leak=physics.leak_pct_per_min,
        rh_pct=physics.rh_pct,
        time_scale=sim.time_scale,
    )


def turn_knobs(sim: FirmwareSim, knobs: SimKnobs) -> SimKnobs:
    """Set the knobs given (the others stay); returns them all as they are now.

    Raises:
        ValueError: ``check_knobs`` refused a value (nothing is changed then).
    """
    check_knobs(knobs)
    if knobs.load is not None:
        sim.load = knobs.load
    if knobs.leak is not None:
        sim.start_leak(knobs.leak)
    if knobs.ambient_c is not None:
        sim.physics.ambient_c = knobs.ambient_c
    if knobs.rh_pct is not None:
        sim.physics.rh_pct = knobs.rh_pct
    if knobs.time_scale is not None:
        sim.time_scale = knobs.time_scale
    return knobs_of(sim)
