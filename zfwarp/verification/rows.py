"""A verification row: one check of one problem, its error against the exact answer, the tolerance
(with the error measured when the tolerance was set) and whether it passed; and the observed order
of convergence, fitted by least squares over a problem's resolutions.

A check at one resolution is a row whose ``order`` is the two-point order from the resolution
before. A fitted order is a row of its own (resolution ``fit ...``): its ``order`` is the
least-squares slope, its ``error`` the distance of that slope from the expected order, its
``tolerance`` the band allowed about it, and its ``study`` holds what the fit was made of.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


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
    measured: float | None = None  # the error this check gave when its tolerance was set (the registry)
    study: dict | None = None  # a fitted order: resolutions, errors, tolerances, two-point orders, the fit

    def as_json(self) -> dict:
        return asdict(self)


def observed_order(errors: list[float], resolutions: list[float]) -> list[float | None]:
    """Order between each resolution and the one before: log(e0/e1) / log(n1/n0)."""
    orders: list[float | None] = [None]
    for (e0, n0), (e1, n1) in zip(zip(errors, resolutions), zip(errors[1:], resolutions[1:])):
        orders.append(math.log(e0 / e1) / math.log(n1 / n0) if e0 > 0 and e1 > 0 else None)
    return orders


def fit_order(errors: list[float], resolutions: list[float]) -> tuple[float, float]:
    """Least-squares order over every resolution: p in log e = c - p log n (n proportional to 1/h),
    and the RMS distance of the log errors from that line (0 for errors exactly on a power law)."""
    x = np.log(np.asarray(resolutions, float))
    y = np.log(np.asarray(errors, float))
    slope, intercept = np.polyfit(x, y, 1)
    return float(-slope), float(np.sqrt(np.mean((y - (slope * x + intercept)) ** 2)))


def convergence(name: str, device: str, precision: str, quantity: str, labels: list[str], resolutions: list[float],
                errors: list[float], notes: list[str], bound, tag: str = "") -> list[Row]:
    """One row a resolution, its error against ``bound(label)`` (a registry ``Bound``), and one for
    the order fitted over all of them, which must lie within ``bound(fit label)`` (an ``Order``).

    ``resolutions`` are proportional to 1/h (cells across, steps): the fitted order is positive for
    an error that falls as h does. ``tag`` tells the fit apart from another over the same resolutions."""
    errors = [float(e) for e in errors]
    rows = []
    for label, err, order, note in zip(labels, errors, observed_order(errors, resolutions), notes):
        b = bound(label)
        rows.append(Row(name, device, precision, label, err, b.tolerance, order, err <= b.tolerance, note, b.measured))
    fitted, residual = fit_order(errors, resolutions)
    fit_label = " ".join(["fit " + ",".join(f"{n:g}" for n in resolutions)] + ([tag] if tag else []))
    band = bound(fit_label)
    deviation = abs(fitted - band.expected)
    two_point = [r.order for r in rows[1:]]
    study = {"quantity": quantity, "resolutions": labels, "inverse_h": list(resolutions), "errors": errors,
             "tolerances": [r.tolerance for r in rows], "measured_errors": [r.measured for r in rows],
             "fitted_order": fitted, "fit_residual": residual, "two_point_orders": two_point,
             "expected_order": band.expected, "order_within": band.within, "measured_order": band.measured}
    rows.append(Row(name, device, precision, fit_label, deviation, band.within, fitted, deviation <= band.within,
                    f"{quantity}: least-squares order {fitted:.3f} (log residual {residual:.1e}; two-point "
                    f"{', '.join(f'{p:.2f}' for p in two_point)}); expected {band.expected:g} +- {band.within:g}",
                    abs(band.measured - band.expected), study))
    return rows
