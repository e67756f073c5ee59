"""Physical constants and the declaration of a parameter's origin (given or assumed).

A robot's parameters are frozen dataclasses whose fields are declared with :func:`given` (a
value a source gives, saying where) or :func:`assumed` (a value no source gives, with a
one-line rationale); the assumptions document is generated from those declarations.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import field
from typing import Any

import numpy as np

GRAVITY = 9.81
"""Standard gravity (m/s^2)."""


def given(value: Any, source: str, unit: str = "") -> Any:
    """Declare a field whose value a source gives (``source`` says where)."""
    return field(default=value, metadata={"origin": "paper", "note": source, "unit": unit})


def assumed(value: Any, rationale: str, unit: str = "") -> Any:
    """Declare a field no source gives; ``rationale`` says why this value."""
    return field(default=value, metadata={"origin": "assumption", "note": rationale, "unit": unit})


def finite_number(value: Any) -> bool:
    """True if ``value`` is a real, finite number.

    A Python or NumPy integer or float; not a bool, not NaN or inf.
    """
    return (
        isinstance(value, numbers.Real)
        and not isinstance(value, bool | np.bool_)
        and math.isfinite(value)
    )
