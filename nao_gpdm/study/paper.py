"""The paper's own numbers, entered once: its Tables 1 and 2 (cumulative contribution rates).

Both tables are on the paper's walk-forward recording (1000 frames of a NAO, 500
trained; paper section 5), in percent for 1-6 dimensions. The study prints its
own rates beside them (:func:`compare_rates`); METHOD.md section 2 asks for the
shape (3-D above about 90 %), not the digits, since the data differ.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

__all__ = ["PAPER_RATES", "PAPER_TABLES", "compare_rates", "paper_rates"]

#: The paper's cumulative contribution rates (%) for 1-6 dimensions, walk-forward data:
#: Table 1 (PCA) and Table 2 (kernel PCA with the four plain kernels).
PAPER_RATES: Mapping[str, tuple[float, ...]] = MappingProxyType(
    {
        "pca": (51.09, 83.12, 90.74, 96.68, 99.27, 99.64),
        "linear": (52.82, 87.83, 94.58, 97.77, 99.41, 99.63),
        "polynomial": (52.17, 85.78, 94.59, 97.69, 99.29, 99.57),
        "rbf": (52.07, 86.95, 94.03, 97.31, 98.98, 99.21),
        "tanh": (52.67, 87.35, 94.58, 97.75, 99.37, 99.61),
    }
)
#: Which of the paper's tables holds each reduction's rates.
PAPER_TABLES: Mapping[str, str] = MappingProxyType(
    {
        "pca": "Table 1",
        "linear": "Table 2",
        "polynomial": "Table 2",
        "rbf": "Table 2",
        "tanh": "Table 2",
    }
)


def paper_rates(reduction: str) -> tuple[float, ...] | None:
    """The paper's rates (%) for ``reduction``, or None if its tables do not have it."""
    return PAPER_RATES.get(reduction)


def compare_rates(reduction: str, rates: Sequence[float | None]) -> list[dict[str, Any]]:
    """Our cumulative rates (fractions, 1..len) beside the paper's, per dimension.

    Each row: ``dims``, ``ours`` and ``paper`` (percent; None where one is missing)
    and ``difference`` (ours - paper, percentage points). Empty if the paper's tables
    do not have ``reduction``.
    """
    paper = paper_rates(reduction)
    if paper is None:
        return []
    rows = []
    for d, theirs in enumerate(paper, start=1):
        value = rates[d - 1] if d <= len(rates) else None
        ours = None if value is None or not math.isfinite(value) else 100.0 * float(value)
        rows.append(
            {
                "dims": d,
                "ours": ours,
                "paper": theirs,
                "difference": None if ours is None else ours - theirs,
            }
        )
    return rows
