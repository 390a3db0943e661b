"""Value checks for job configuration: a bad value is refused when the job is created, with the key
named, instead of crashing a stage halfway through."""

from __future__ import annotations

import math
from numbers import Real
from typing import Any

from core.errors import ConfigError


def number(section: str, key: str, value: Any, lo: float, hi: float, *, integer: bool = False,
           open_lo: bool = False) -> None:
    kind = "an integer" if integer else "a number"
    # NaN and infinities first: int() of them raises, and NaN passes every range comparison.
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise ConfigError(f"{section}.{key} must be {kind}, not {value!r}", section=section, key=key)
    if integer and int(value) != value:
        raise ConfigError(f"{section}.{key} must be {kind}, not {value!r}", section=section, key=key)
    ok_lo = value > lo if open_lo else value >= lo
    if not (ok_lo and value <= hi and math.isfinite(value)):
        bound = "(" if open_lo else "["
        raise ConfigError(f"{section}.{key} = {value} is outside {bound}{lo}, {hi}]", section=section, key=key)


def numbers(section: str, key: str, values: Any, lo: float, hi: float, *, open_lo: bool = False) -> None:
    if not isinstance(values, tuple | list) or not values:
        raise ConfigError(f"{section}.{key} must be a non-empty list of numbers", section=section, key=key)
    for v in values:
        number(section, key, v, lo, hi, open_lo=open_lo)
