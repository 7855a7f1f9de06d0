"""Parameter checks shared by every estimator and configuration (one place, one wording).

Each ``check_*`` returns the value converted to its plain Python type, or raises
:class:`~nao_gpdm.exceptions.ParameterError` with ``field`` set to the name given,
so a command line can map the error to its flag.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from numbers import Integral, Real
from typing import Any

import numpy as np

from nao_gpdm.exceptions import ParameterError

__all__ = ["check_bool", "check_choice", "check_int", "check_real", "is_int", "is_real"]


def is_int(value: Any) -> bool:
    """An integer that is not a bool (``True`` is an ``int`` in Python)."""
    return isinstance(value, Integral) and not isinstance(value, bool)


def is_real(value: Any) -> bool:
    """A finite real number that is not a bool."""
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)


def check_int(
    name: str, value: Any, minimum: int | None = None, error: type[ParameterError] = ParameterError
) -> int:
    """``value`` as an ``int`` (>= ``minimum`` when given)."""
    if not is_int(value) or (minimum is not None and value < minimum):
        bound = f" >= {minimum}" if minimum is not None else ""
        raise error(name, f"must be an integer{bound}, got {value!r}")
    return int(value)


def check_real(
    name: str,
    value: Any,
    *,
    positive: bool = False,
    minimum: float | None = None,
    optional: bool = False,
    error: type[ParameterError] = ParameterError,
) -> float | None:
    """``value`` as a finite ``float`` (> 0 with ``positive``; None allowed with ``optional``)."""
    if value is None and optional:
        return None
    if not is_real(value):
        raise error(name, f"must be a finite real number, got {value!r}")
    value = float(value)
    if positive and value <= 0.0:
        raise error(name, f"must be > 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise error(name, f"must be >= {minimum}, got {value!r}")
    return value


def check_bool(name: str, value: Any, error: type[ParameterError] = ParameterError) -> bool:
    """``value`` as a ``bool`` (numpy's bool accepted, 0 and 1 not)."""
    if not isinstance(value, bool | np.bool_):
        raise error(name, f"must be true or false, got {value!r}")
    return bool(value)


def check_choice(
    name: str, value: Any, choices: Collection[Any], error: type[ParameterError] = ParameterError
) -> Any:
    """``value`` if it is one of ``choices``."""
    if value not in choices:
        raise error(name, f"must be one of {', '.join(map(str, choices))}, got {value!r}")
    return value
