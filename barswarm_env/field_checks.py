"""Validation of one config field from its ``dataclasses.field`` metadata.

A field's metadata says what it accepts: ``choices`` (a str among them), ``name`` (a str:
a plug-in's registered name, checked against its registry by ``check_choice`` where the
registry is known), ``params`` (None or a dataclass instance: a scenario's parameters), ``bool``,
``int``, ``per_bar`` (``half_length``: one positive number or one per bar), or a real
number, each with an optional range ``low`` / ``low_open`` / ``high`` and a ``why``
appended to the error. ``check_field`` returns the value as stored (float, int, bool,
str or a tuple of floats) or raises ``TypeError`` / ``ValueError`` naming the field,
the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any

import numpy as np


def positive(low_open: float = 0.0, high: float | None = None) -> dict[str, Any]:
    """Metadata of a real field that must be > ``low_open`` (and <= ``high``)."""
    return {"low": low_open, "low_open": True, "high": high}


def check_field(f: dataclasses.Field, value: Any, cfg: Any) -> Any:
    """``value`` of field ``f`` as stored, checked against its metadata (``cfg``: the config, for per-bar fields)."""
    meta = f.metadata
    name = f.name
    if "choices" in meta:
        return check_choice(name, value, meta["choices"])
    if meta.get("name"):
        if not isinstance(value, str):
            raise TypeError(f"{name}={value!r} is invalid: must be a str, a registered {name} name")
        return value
    if meta.get("params"):
        if value is not None and (isinstance(value, type) or not dataclasses.is_dataclass(value)):
            raise TypeError(
                f"{name}={value!r} is invalid: must be None or an instance of the scenario's parameter dataclass "
                "(Scenario.params)"
            )
        return value
    if meta.get("bool"):
        if not isinstance(value, (bool, np.bool_)):
            raise TypeError(f"{name}={value!r} is invalid: must be True or False")
        return bool(value)
    if meta.get("per_bar"):
        return _check_half_length(value, cfg.n_bars)
    if meta.get("int"):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise TypeError(f"{name}={value!r} is invalid: must be an int")
        value = int(value)
    else:
        value = _as_float(name, value)
    _check_range(name, value, meta)
    return value


def check_choice(name: str, value: Any, choices) -> str:
    """``value`` if it is a str among ``choices``; else ``TypeError`` / ``ValueError`` naming ``name``."""
    if not isinstance(value, str):
        raise TypeError(f"{name}={value!r} is invalid: must be a str, one of {choices}")
    if value not in choices:
        raise ValueError(f"{name}={value!r} is invalid: must be one of {choices}")
    return value


def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}={value!r} is invalid: must be a real number")
    try:
        value = float(value)
    except OverflowError:
        raise ValueError(f"{name}={_short(value)} is invalid: must be finite (it does not fit a float)") from None
    if not math.isfinite(value):
        raise ValueError(f"{name}={value!r} is invalid: must be finite")
    return value


def _short(value: Any, width: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= width else f"{text[: width - 12]}...({len(text)} chars)"


def _check_range(name: str, value: float, meta: dict) -> None:
    low, high = meta.get("low"), meta.get("high")
    allowed = f"> {low!r}" if meta.get("low_open") else f">= {low!r}"
    if high is not None:
        allowed = f"<= {high!r}" if low is None else f"{allowed} and <= {high!r}"
    too_low = low is not None and (value < low or (meta.get("low_open") and value == low))
    if too_low or (high is not None and value > high):
        raise ValueError(f"{name}={value!r} is invalid: must be {allowed}{meta.get('why', '')}")


def _check_half_length(value: Any, n_bars: int) -> float | tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (numbers.Real, list, tuple, np.ndarray)):
        raise TypeError(
            f"half_length={value!r} is invalid: must be a positive number or a sequence "
            f"of n_bars={n_bars} positive numbers"
        )
    if isinstance(value, numbers.Real):
        h = _as_float("half_length", value)
        _check_range("half_length", h, positive())
        return h
    values = tuple(_as_float("half_length", v) for v in np.asarray(value, dtype=object).ravel())
    if len(values) != n_bars or np.ndim(value) != 1:
        raise ValueError(
            f"half_length={value!r} is invalid: a sequence must have one value per bar "
            f"(n_bars={n_bars}), got shape {np.shape(value)}"
        )
    for v in values:
        _check_range("half_length", v, positive())
    return values
