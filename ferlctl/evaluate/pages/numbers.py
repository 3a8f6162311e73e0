"""Numbers as every page prints them: significant digits, a compact exponent for very small or large values."""

from __future__ import annotations

import math
from typing import Any

DIGITS = 3  # significant digits of every number on a page


def number(value: float, digits: int = DIGITS) -> str:
    """``value`` to ``digits`` significant digits: fixed point from 0.001 to 9999 (0.0116, 0.350, 12.3, 1234),
    otherwise mantissa and exponent (3.12e-5, 1.20e6); 0 as "0"; nan and inf as Python spells them."""
    if not math.isfinite(value):
        return str(float(value))
    if value == 0:
        return "0"
    mantissa, exponent = f"{value:.{digits - 1}e}".split("e")
    power = int(exponent)  # after rounding: 0.09996 is 0.100, power -1
    if -3 <= power <= 3:
        return f"{value:.{max(digits - 1 - power, 0)}f}"
    return f"{mantissa}e{power}"


def mean_se(summary: dict[str, Any]) -> str:
    """An aggregate (``mean``, ``sem``) as "0.00480 ± 0.00271" or "3.12e-5 ± 1.05e-6", each to its own digits."""
    return f"{number(summary['mean'])} ± {number(summary['sem'])}"


def times(ratio: float) -> str:
    """A ratio as "2.50&times;" (HTML)."""
    return f"{number(ratio)}&times;"
