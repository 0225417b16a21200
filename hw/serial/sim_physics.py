"""Canister physics of the firmware simulator: heating, a leak, the supply, and their sensors.

Each temperature sensor sits on a first-order thermal node: it relaxes toward
``T_env + R * P`` with time constant ``tau = C * R`` (seconds), where ``T_env`` is the water (or
air) around the canister, ``R`` the thermal resistance to it (C/W, lower in water), ``C`` the node's
heat capacity (J/K) and ``P`` its heat input (W) from the compute load and the motors. The numbers
are chosen to match ARCHITECTURE.md's domain facts (60 C on the CPU heat sink in water under full
load, 72 C in air after 15 minutes) and are documented in ``docs/serial.md``. The sensors add the
LM35 and DHT11 errors and quantisation. Time here is *physics* time: the simulator scales it by
``time_scale``.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

LM35_V_PER_C = 0.010
"""LM35 output, volts per degree C."""
ADC_REF_V = 1.1
"""The ATmega328P's internal reference (``analogReference(INTERNAL)``)."""
ADC_COUNTS = 1024
SUPPLY_DIVIDER = 1.0 / 16.0
"""Supply voltage divider ratio into A3: 150 kOhm over 10 kOhm, as the firmware's
``SUPPLY_DIVIDER_RATIO`` (12 V reads 0.75 V; full scale 17.6 V)."""

SENSORS = ("cpu", "ssd", "bat", "air")
"""Thermal nodes, in ``TEL`` order: three LM35 (CPU heat sink, SSD, batteries) and the DHT11 air."""


@dataclass(frozen=True)
class ThermalNode:
    """One first-order thermal node.

    Attributes:
        heat_capacity_j_per_k: lumped heat capacity, J/K.
        r_water_c_per_w: thermal resistance to the surroundings in water, C/W.
        r_air_c_per_w: thermal resistance to the surroundings in air, C/W.
        idle_w: heat input with the computer on and idle, W.
        load_w: extra heat input at full compute load (load = 1), W.
        motor_w: extra heat input per running stepper motor, W.
    """

    heat_capacity_j_per_k: float
    r_water_c_per_w: float
    r_air_c_per_w: float
    idle_w: float
    load_w: float
    motor_w: float = 0.0

    def resistance(self, medium: str) -> float:
        """Thermal resistance to the surroundings in ``medium`` ("water" or "air"), C/W."""
        return self.r_water_c_per_w if medium == "water" else self.r_air_c_per_w

    def power_w(self, load: float, motors: int, *, powered: bool) -> float:
        """Heat input, W, for compute ``load`` in 0..1 and ``motors`` running steppers."""
        compute = self.idle_w + load * self.load_w if powered else 0.0
        return compute + motors * self.motor_w


DEFAULT_NODES = {
    # i7 canister: about 10 W idle to 65 W at full load (43-92 W measured).
    # Water: 15 + 65 * 0.69 = 60 C at full load; air: 22 + 65 * 0.99 = 86 C steady state and
    # 22 + 64.4 * (1 - exp(-900 / 600)) = 72 C after 15 minutes (tau = 606 * 0.99 = 600 s).
    "cpu": ThermalNode(606.0, 0.69, 0.99, idle_w=10.0, load_w=55.0),
    "ssd": ThermalNode(100.0, 4.2, 6.0, idle_w=1.5, load_w=4.5),
    "bat": ThermalNode(400.0, 5.0, 7.0, idle_w=0.5, load_w=1.5, motor_w=1.0),
    "air": ThermalNode(300.0, 0.3, 0.5, idle_w=12.0, load_w=60.0, motor_w=1.5),
}


@dataclass(frozen=True)
class SupplyModel:
    """The canister battery as a voltage source with an internal resistance.

    Attributes:
        open_circuit_v: battery voltage with no load, V.
        internal_ohm: internal plus wiring resistance, ohms.
        idle_a: current drawn by the idle computer, A.
        load_a: extra current at full compute load, A.
        motor_a: current per running stepper motor, A.
    """

    open_circuit_v: float = 12.6
    internal_ohm: float = 0.12
    idle_a: float = 0.9
    load_a: float = 4.6
    motor_a: float = 0.5

    def voltage(self, load: float, motors: int, *, powered: bool) -> float:
        """Supply voltage, V, under compute ``load`` (0..1) with ``motors`` steppers running."""
        current = (self.idle_a + load * self.load_a if powered else 0.0) + motors * self.motor_a
        return self.open_circuit_v - self.internal_ohm * current


@dataclass(frozen=True)
class AirReading:
    """One DHT11 reading (``nan`` for both when the sensor does not answer).

    Attributes:
        air_c: air temperature, whole degrees C.
        rh_pct: relative humidity, whole percent.
    """

    air_c: float
    rh_pct: float


NO_AIR_READING = AirReading(math.nan, math.nan)
"""What the controller reports before its first DHT11 reading."""


@dataclass(frozen=True)
class Readings:
    """One reading of every sensor, as the firmware reports them (``nan`` for a failed sensor).

    Attributes:
        cpu_c, ssd_c, bat_c: LM35 temperatures, degrees C, quantised to the ADC (0.107 C).
        air_c: DHT11 air temperature, whole degrees C.
        rh_pct: DHT11 relative humidity, whole percent.
        supply_v: supply voltage through the divider, V.
    """

    cpu_c: float
    ssd_c: float
    bat_c: float
    air_c: float
    rh_pct: float
    supply_v: float


def adc_counts(volts: float) -> int:
    """The 10-bit ADC code for ``volts`` on the 1.1 V internal reference (clamped to 0..1023)."""
    return min(max(int(volts / ADC_REF_V * ADC_COUNTS), 0), ADC_COUNTS - 1)


def lm35_celsius(counts: int) -> float:
    """Degrees C from an LM35's ADC code, as the firmware computes it."""
    return counts * ADC_REF_V / ADC_COUNTS / LM35_V_PER_C


class CanisterPhysics:
    """Thermal nodes, humidity, supply voltage and sensors of one canister, on physics time.

    Args:
        rng: the simulator's seeded random generator (sensor offsets and noise).
        medium: "water" or "air" around the canister.
        ambient_c: temperature of that water or air, degrees C.
        rh_pct: relative humidity inside the sealed canister at the start, percent.
        nodes: thermal nodes by sensor name (defaults: ``DEFAULT_NODES``).
        supply: the battery model.
        cold_start: start every node at ``ambient_c`` (the computer just switched on) instead of
            at its idle equilibrium.
    """

    def __init__(
        self,
        rng: random.Random,
        *,
        medium: str = "water",
        ambient_c: float = 15.0,
        rh_pct: float = 35.0,
        nodes: dict[str, ThermalNode] | None = None,
        supply: SupplyModel | None = None,
        cold_start: bool = False,
    ) -> None:
        if medium not in ("water", "air"):
            raise ValueError(f"medium must be 'water' or 'air', not {medium!r}")
        self._rng = rng
        self.medium = medium
        self.ambient_c = ambient_c
        self.nodes = dict(DEFAULT_NODES if nodes is None else nodes)
        self.supply = supply or SupplyModel()
        self.load = 0.0
        self.powered = True
        self.failed: set[str] = set()
        """Sensors that do not answer and read ``nan``: "cpu", "ssd", "bat", "dht", "v"."""
        self.rh_pct = rh_pct
        self.leak_pct_per_min = 0.0
        self.temps_c = {
            name: ambient_c if cold_start else self.steady_state_c(name, motors=0)
            for name in SENSORS
        }
        # Fixed per-sensor errors, drawn once: LM35 +-0.5 of its +-0.8 C; DHT11 +-1 C, +-3 %.
        self._offset = {name: rng.uniform(-0.5, 0.5) for name in ("cpu", "ssd", "bat")}
        self._offset["air"] = rng.uniform(-1.0, 1.0)
        self._offset["rh"] = rng.uniform(-3.0, 3.0)

    def steady_state_c(self, name: str, *, motors: int = 0) -> float:
        """The temperature node ``name`` relaxes toward under the current load, degrees C."""
        node = self.nodes[name]
        power = node.power_w(self.load, motors, powered=self.powered)
        return self.ambient_c + node.resistance(self.medium) * power

    def time_constant_s(self, name: str) -> float:
        """Time constant of node ``name`` in the current medium, seconds."""
        node = self.nodes[name]
        return node.heat_capacity_j_per_k * node.resistance(self.medium)

    def advance(self, dt_s: float, *, motors: int) -> None:
        """Advance the physics by ``dt_s`` physics seconds with ``motors`` steppers running."""
        if dt_s <= 0.0:
            return
        for name in SENSORS:
            target = self.steady_state_c(name, motors=motors)
            # Exact solution of the first-order model over dt: stable for any step.
            alpha = 1.0 - math.exp(-dt_s / self.time_constant_s(name))
            self.temps_c[name] += (target - self.temps_c[name]) * alpha
        self.rh_pct = min(100.0, self.rh_pct + self.leak_pct_per_min * dt_s / 60.0)

    def read(self, *, motors: int, air: AirReading) -> Readings:
        """Read the LM35s and the supply now, with noise and quantisation (``nan`` when failed).

        Args:
            motors: steppers running (they load the supply).
            air: the latest DHT11 reading (``read_air``), reported with them as the controller
                does: it reads the DHT11 every 2 s, the rest every ``TEL``.
        """
        cpu, ssd, bat = (self._read_lm35(name) for name in ("cpu", "ssd", "bat"))
        volts = self.supply.voltage(self.load, motors, powered=self.powered)
        volts += self._rng.gauss(0.0, 0.01)
        counts = adc_counts(volts * SUPPLY_DIVIDER)
        supply_v = counts * ADC_REF_V / ADC_COUNTS / SUPPLY_DIVIDER
        if "v" in self.failed:
            supply_v = math.nan
        return Readings(cpu, ssd, bat, air.air_c, air.rh_pct, supply_v)

    def read_air(self) -> AirReading:
        """One DHT11 reading now, whole degrees and percent with its errors (``nan`` if failed)."""
        air = self._read_dht(self.temps_c["air"], "air", noise=0.5)
        rh = self._read_dht(self.rh_pct, "rh", noise=1.5)
        return AirReading(air, min(max(rh, 0.0), 100.0))

    def _read_lm35(self, name: str) -> float:
        if name in self.failed:
            return math.nan
        noise = min(max(self._rng.gauss(0.0, 0.1), -0.3), 0.3)
        celsius = max(self.temps_c[name] + self._offset[name] + noise, 0.0)  # no negative output
        return lm35_celsius(adc_counts(celsius * LM35_V_PER_C))

    def _read_dht(self, true: float, name: str, *, noise: float) -> float:
        if "dht" in self.failed:
            return math.nan  # one DHT11 gives both values: when it fails, both read nan
        jitter = self._rng.uniform(-noise, noise)
        return float(round(true + self._offset[name] + jitter))
