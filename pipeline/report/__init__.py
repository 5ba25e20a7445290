"""Figures and reports (HTML) of single trials, batches and design studies."""

from __future__ import annotations

import math

__all__ = ["plus_minus"]


def plus_minus(value, sd=None, digits: int = 3, unit: str = "", *, signed: bool = False
               ) -> str:
    """``value ± sd unit`` with at least ``digits`` decimals, more where the sd needs them to
    show one significant figure (at most 6); ``—`` for a missing value; ``signed``: with its
    sign always (a change)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if sd is not None and math.isfinite(sd) and sd > 0:
        digits = min(max(digits, -math.floor(math.log10(sd))), max(digits, 6))
    text = f"{value:+.{digits}f}" if signed else f"{value:.{digits}f}"
    if sd is not None and math.isfinite(sd):
        text += f" ± {sd:.{digits}f}"
    return text + (unit if unit in ("", "°", "%") else f" {unit}")
