"""Figures and reports (HTML) of single trials, batches and design studies."""

from __future__ import annotations

import math

__all__ = ["plus_minus", "sd_text"]


def _decimals(sd: float) -> int:
    """The decimals that show ``sd`` (> 0) to two significant figures (at most 12: a smaller
    sd shows as 0.000000000000)."""
    digits = min(max(1 - math.floor(math.log10(sd)), 0), 12)
    if float(f"{sd:.{digits}f}") >= 10 ** (2 - digits):     # 9.96 rounds up to 10
        digits = max(digits - 1, 0)
    return digits


def sd_text(sd: float, unit: str = "") -> str:
    """An sd alone, to two significant figures (``—`` when missing)."""
    if sd is None or not math.isfinite(sd):
        return "—"
    text = f"{sd:.{_decimals(sd)}f}" if sd > 0 else "0"
    return text + (unit if unit in ("", "°", "%") else f" {unit}")


def plus_minus(value, sd=None, digits: int = 3, unit: str = "", *, signed: bool = False
               ) -> str:
    """``value ± sd unit``, rounded by the sd: the sd to two significant figures and the value
    to the same decimal place (at most 12 decimals); without an sd (or with an sd of 0, shown
    as ``± 0``: identical trials), ``digits`` decimals. ``—`` for a missing value; ``signed``:
    with its sign always (a change)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if sd is not None and math.isfinite(sd) and sd > 0:
        digits = _decimals(sd)
    text = f"{value:+.{digits}f}" if signed else f"{value:.{digits}f}"
    if sd is not None and math.isfinite(sd):
        text += f" ± {sd:.{digits}f}" if sd > 0 else " ± 0"
    return text + (unit if unit in ("", "°", "%") else f" {unit}")
