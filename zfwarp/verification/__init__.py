"""Verification problems: each compares the solver with an exact or independent answer.

A problem is a function ``(device, precision, quick) -> list[Row]``; ``quick`` selects the
smallest sizes (the pytest suite runs those). ``registry.problems()`` maps names to problems in run
order; a row is ``rows.Row``.
"""
