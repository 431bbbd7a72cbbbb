"""Checks of configuration values, shared by every config dataclass and settings argument.

Every layer may import this module (it imports nothing of irmarl): the game, randomization
and LLM configs, the envs' constructor settings and the trainer's ``Args`` all raise the
same :class:`ConfigError`, which names the field, and the CLI prints it as one line.

What counts as a config error: a setting chosen before anything runs (a config field, a
constructor option such as ``num_envs`` or ``backend``, a command-line value). Data passed
while running (the actions of a step, poses, reputations) is the caller's responsibility
and raises a plain ``ValueError`` naming the argument, with a traceback to the call.
"""

from __future__ import annotations

import math
from typing import Any, Iterable


class ConfigError(ValueError):
    """A config field has a bad value. ``field`` names it."""

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f"{field}: {message}")


def _range_text(low, high, low_open: bool, high_open: bool) -> str:
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
    if low is not None:
        return f"{'>' if low_open else '>='} {low}"
    return f"{'<' if high_open else '<='} {high}"


def _check_range(name: str, value, low, high, low_open: bool, high_open: bool) -> None:
    too_low = low is not None and (value <= low if low_open else value < low)
    too_high = high is not None and (value >= high if high_open else value > high)
    if too_low or too_high:
        raise ConfigError(name, f"must be {_range_text(low, high, low_open, high_open)}, got {value}")


def check_int(name: str, value: Any, low: int | None = None, high: int | None = None) -> int:
    """An integer (not a bool) in [low, high]; either bound may be None (unbounded)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(name, f"must be an integer, got {value!r}")
    _check_range(name, value, low, high, False, False)
    return value


def check_number(name: str, value: Any, low: float | None = None, high: float | None = None, *,
                 low_open: bool = False, high_open: bool = False) -> float:
    """A finite int or float (not a bool) between low and high; ``low_open`` / ``high_open``
    exclude that end (``check_number("gamma", g, 0, 1, low_open=True)`` is (0, 1])."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(name, f"must be a finite number, got {value!r}")
    _check_range(name, value, low, high, low_open, high_open)
    return value


def check_bool(name: str, value: Any) -> bool:
    """True or False (1, 0 and strings are refused: they hide typos in configs)."""
    if not isinstance(value, bool):
        raise ConfigError(name, f"must be a bool (true or false), got {value!r}")
    return value


def check_choice(name: str, value: Any, choices: Iterable[Any]) -> Any:
    """One of ``choices``."""
    choices = tuple(choices)
    if value not in choices:
        raise ConfigError(name, f"must be one of {choices}, got {value!r}")
    return value


def check_str(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ConfigError(name, f"must be a string, got {value!r}")
    return value


__all__ = ["ConfigError", "check_bool", "check_choice", "check_int", "check_number", "check_str"]
