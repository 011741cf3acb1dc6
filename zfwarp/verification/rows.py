"""A verification row: one problem at one resolution, its error against the exact answer, the
tolerance, the observed order and whether it passed."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


@dataclass
class Row:
    name: str
    device: str
    precision: str
    resolution: str
    error: float
    tolerance: float
    order: float | None
    passed: bool
    note: str = ""

    def as_json(self) -> dict:
        return asdict(self)


def observed_order(errors: list[float], resolutions: list[int]) -> list[float | None]:
    """Order between each resolution and the one before: log(e0/e1) / log(n1/n0)."""
    orders: list[float | None] = [None]
    for (e0, n0), (e1, n1) in zip(zip(errors, resolutions), zip(errors[1:], resolutions[1:])):
        orders.append(math.log(e0 / e1) / math.log(n1 / n0) if e0 > 0 and e1 > 0 else None)
    return orders
