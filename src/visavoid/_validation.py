"""Parameter checks shared by config dataclasses, with one message template."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from visavoid.errors import ConfigError, UnknownNameError


def check_range(
    owner: str,
    name: str,
    value: float,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    kind: type | tuple[type, ...] = (int, float),
) -> None:
    """Raise ConfigError (a ValueError) unless `low <= value <= high` (or `low < value` with
    `low_open`).

    >>> check_range("PioneerConfig", "speed_max_m_s", 0.5, 0.0, low_open=True)
    >>> check_range("PioneerConfig", "speed_max_m_s", 0.0, 0.0, low_open=True)
    ... # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    visavoid.errors.ConfigError: The 'speed_max_m_s' parameter of ... (0.0, inf). Got 0.0 ...
    """
    ok = isinstance(value, kind) and not isinstance(value, bool)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value <= high
    if not ok:
        what = "an int" if kind is int else "a number"
        lo = "-inf" if low is None else repr(low)
        hi = "inf" if high is None else repr(high)
        bracket = "(" if low_open or low is None else "["
        closing = ")" if high is None else "]"
        raise ConfigError(
            f"The {name!r} parameter of {owner} must be {what} in the range "
            f"{bracket}{lo}, {hi}{closing}. Got {value!r} instead."
        )


def did_you_mean(what: str, name: str, choices: Iterable[str]) -> UnknownNameError:
    """Build the error for an unknown registry name, suggesting the closest one.

    >>> str(did_you_mean("World", "coridor", ["corridor", "office"]))
    "World `coridor` doesn't exist. Did you mean: `corridor`? Choices: corridor, office."
    """
    choices = sorted(choices)
    close = difflib.get_close_matches(name, choices, n=1)
    hint = f" Did you mean: `{close[0]}`?" if close else ""
    return UnknownNameError(f"{what} `{name}` doesn't exist.{hint} Choices: {', '.join(choices)}.")
