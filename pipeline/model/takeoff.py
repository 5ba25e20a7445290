"""Take-off classification shared by every model and by the measurement."""

from __future__ import annotations

import math

UNCLASSIFIED = "unclassified"
"""The class of a take-off with no spring state to judge it by (a model-free marker set)."""
PREMATURE = "premature"
IDEALISED = "idealised"
DELAYED = "delayed"

DEFAULT_TOLERANCE_RAD = math.radians(1.0)
"""A take-off within ±1° of the spring's natural angle (or length) counts as idealised."""


def classify_takeoff(takeoff: float, natural: float, *,
                     tolerance: float = DEFAULT_TOLERANCE_RAD) -> str:
    """Classify a take-off by the spring's state against its natural angle or length.

    Parameters
    ----------
    takeoff, natural
        Spring angle (rad) or length (m) at take-off and at rest, in the same unit.
    tolerance
        Half-width of the idealised band, in the same unit (default 1°).

    Returns
    -------
    ``"premature"`` (spring still compressed), ``"idealised"`` or ``"delayed"`` (stretched);
    ``"unclassified"`` where the natural value is not known (NaN).
    """
    if math.isnan(natural):
        return UNCLASSIFIED
    if takeoff < natural - tolerance:
        return PREMATURE
    if takeoff > natural + tolerance:
        return DELAYED
    return IDEALISED
