"""The constants that the firmware (``hw/firmware/vergecal_rig/*.h``) and the Python side (the
protocol spec, the codec, the firmware simulator) both hard-code must agree. The headers are
parsed as text: no toolchain needed."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from hw.protocol import framing, spec
from hw.serial import sim_physics
from hw.serial.sim_motion import MotionConfig, StepperAxis

FIRMWARE = Path(__file__).resolve().parents[2] / "hw" / "firmware" / "vergecal_rig"

_DEFINE = re.compile(r"^#define\s+(VC_\w+)\s+(.+?)\s*(?://.*)?$", re.MULTILINE)
_CONSTEXPR = re.compile(r"^\s*constexpr\s+\w+\s+(\w+)\s*=\s*([^;]+);", re.MULTILINE)
_SUFFIX = re.compile(r"\b(\d+)(?:UL|LU|U|L)\b")


def _evaluate(expression: str, names: dict[str, int]) -> int:
    """An integer constant expression of literals, known names, + - * / and parentheses."""
    tree = ast.parse(_SUFFIX.sub(r"\1", expression).strip(), mode="eval")

    def value(node: ast.AST) -> int:
        if isinstance(node, ast.Constant) and isinstance(node.value, int):
            return node.value
        if isinstance(node, ast.Name):
            return names[node.id]
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -value(node.operand)
        if isinstance(node, ast.BinOp):
            left, right = value(node.left), value(node.right)
            if isinstance(node.op, ast.Add):
                return left + right
            if isinstance(node.op, ast.Sub):
                return left - right
            if isinstance(node.op, ast.Mult):
                return left * right
            if isinstance(node.op, ast.Div):
                return left // right  # C++ integer division (of non-negative values here)
        raise ValueError(f"cannot evaluate {expression!r}")

    return value(tree.body)


def firmware_constants() -> dict[str, int]:
    """Every integer ``constexpr`` of the firmware headers (with the default ``VC_`` values)."""
    names: dict[str, int] = {}
    for header in sorted(FIRMWARE.glob("*.h")):
        text = header.read_text(encoding="ascii")
        for match in _DEFINE.finditer(text):
            names[match.group(1)] = _evaluate(match.group(2), names)
        for match in _CONSTEXPR.finditer(text):
            try:
                names[match.group(1)] = _evaluate(match.group(2), names)
            except (KeyError, ValueError, SyntaxError):
                continue  # not an integer expression of known names (none is shared)
    return names


C = firmware_constants()


def test_the_headers_are_parsed() -> None:
    assert C["PULSE_INTERVAL_US"] == C["STEP_PERIOD_US"] // C["PULSES_PER_STEP"]
    assert {"WATCHDOG_MS", "TEL_PERIOD_MS", "MAX_LINE_BYTES", "CPU_LIMIT_DC"} <= set(C)


@pytest.mark.parametrize(
    ("firmware", "python"),
    [
        ("WATCHDOG_MS", spec.WATCHDOG_MS),
        ("TEL_PERIOD_MS", spec.TEL_PERIOD_MS),
        ("AIR_FIRST_MS", spec.AIR_FIRST_MS),
        ("AIR_START_MS", spec.AIR_START_MS),
        ("AIR_PERIOD_MS", spec.AIR_PERIOD_MS),
        ("LIMIT_ABS", spec.LIMIT_BOUND),
        ("DEFAULT_LIMIT", spec.DEFAULT_LIMITS[1]),
        ("THRESHOLD_RUN", spec.SHUTDOWN_READINGS),
        ("MAX_LINE_BYTES", framing.MAX_LINE_BYTES),
        ("MAX_ARGS", framing.MAX_ARGS),
        ("MAX_ARG_CHARS", framing.MAX_ARG_CHARS),
        ("MAX_TYPE_CHARS", framing.MAX_TYPE_CHARS),
        ("ADC_FULL_SCALE", sim_physics.ADC_COUNTS),
        ("ADC_REFERENCE_MV", round(sim_physics.ADC_REF_V * 1000)),
        ("SUPPLY_DIVIDER_RATIO", round(1.0 / sim_physics.SUPPLY_DIVIDER)),
    ],
)
def test_a_shared_constant_is_the_same_on_both_sides(firmware: str, python: int) -> None:
    assert C[firmware] == python


def test_the_default_limits_are_symmetric_on_both_sides() -> None:
    assert spec.DEFAULT_LIMITS == (-C["DEFAULT_LIMIT"], C["DEFAULT_LIMIT"])
    axis = StepperAxis(MotionConfig())
    assert (axis.lo, axis.hi) == spec.DEFAULT_LIMITS


def test_the_shutdown_thresholds_are_the_same_on_both_sides() -> None:
    firmware = {
        "cpu": C["CPU_LIMIT_DC"] / 10,  # deci-degrees C
        "ssd": C["SSD_LIMIT_DC"] / 10,
        "bat": C["BAT_LIMIT_DC"] / 10,
        "rh": float(C["RH_LIMIT_PCT"]),
    }
    assert dict(spec.SHUTDOWN_THRESHOLDS) == firmware


def test_the_simulator_steps_at_the_firmware_step_period() -> None:
    assert MotionConfig().step_period_s == pytest.approx(C["STEP_PERIOD_US"] / 1e6)
