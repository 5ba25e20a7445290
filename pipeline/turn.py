"""How far the robot turns out of the camera's plane, from its links' known length.

A robot that turns about its own B–F axis by ψ (a twist the push gives it) shows each link's
component across that axis foreshortened by cos ψ and its component along the axis whole, so
for every link of length L

    across² / cos²ψ + along² = L².

The scale is set by the standing robot (:mod:`pipeline.calibrate`), so the turn is measured
from the pose the robot stood in: ``Y = 1/cos²ψ`` is 1 there. From the release on, ``Y`` is
fitted as a quadratic in time (a turn that grows steadily, from rest or from a turned stance)
to every frame's links by least squares: one equation per frame (its four links summed), the
frames weighted alike. Near the straight pose a link's across-component vanishes and its frame
says little, as it should.

The fit's sd holds the frames' scatter (their correlation from frame to frame counted) and
what the scale's own sd does to it: a scale off by δ makes every link look ``(1 + δ)`` long,
which, as the pose opens, the fit would read as a turn.

Where the turn at the take-off stands out of its sd (:data:`SIGNIFICANT_SD`), the analysis
measures the clip again with the joints put back square-on (:func:`pipeline.geometry.unturned`):
the knee angle (which the foreshortening inflates) and the CoM's horizontal motion are then
the robot's own; its height is not changed by a turn about the vertical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import axis_components, unturned
from .summary import Estimate

__all__ = ["Turn", "measure_turn", "square_on", "SIGNIFICANT_SD", "FLIGHT_FRAMES", "LARGE_DEG"]

SIGNIFICANT_SD = 3.0
"""A turn at the take-off this many of its sds above none is corrected for."""
FLIGHT_FRAMES = 15
"""The fit runs this many frames past the take-off (the turn goes on in flight)."""
LARGE_DEG = 15.0
"""Beyond this turn at the take-off a warning says so: the correction takes the robot as seen
from afar (each joint's distance from the camera the same), which a turn that large undoes."""
MIN_ACROSS = 0.2
"""Links whose across-component is below this fraction of their length (near the straight
pose) are left out of the fit: their frame cannot tell a turn."""


@dataclass(frozen=True)
class Turn:
    """``Y(τ) = 1/cos²ψ = 1 + c₁τ + c₂τ²`` from the release (``τ`` s after frame
    ``start_frame``), with the coefficients' covariance."""

    start_frame: float           # the release
    fps: float
    coef: np.ndarray             # (c₁, c₂)
    cov: np.ndarray              # 2×2
    frames_fitted: int

    def _y(self, frame: float) -> tuple[float, float]:
        tau = max(frame - self.start_frame, 0.0) / self.fps
        g = np.array([tau, tau * tau])
        return 1.0 + float(g @ self.coef), math.sqrt(max(float(g @ self.cov @ g), 0.0))

    def cos(self, n_frames: int) -> np.ndarray:
        """cos ψ of every frame (1 up to the release; at most 1: a fit that reads links
        longer than they are is no turn)."""
        y = np.array([self._y(k)[0] for k in range(n_frames)])
        return 1.0 / np.sqrt(np.maximum(y, 1.0))

    def angle(self, frame: float) -> Estimate:
        """ψ (deg) at ``frame``, and its sd: half the width of what ``Y ± sd`` maps to (near
        no turn ψ goes as √(Y − 1), so a symmetric sd in Y is not one in ψ)."""
        y, sd = self._y(frame)

        def psi(v: float) -> float:
            return math.degrees(math.acos(1.0 / math.sqrt(max(v, 1.0))))

        return Estimate(psi(y), 0.5 * (psi(y + sd) - psi(y - sd)), "deg")

    def significant(self, frame: float) -> bool:
        """Does the turn at ``frame`` stand out of its sd (:data:`SIGNIFICANT_SD`)?"""
        y, sd = self._y(frame)
        return y - 1.0 > SIGNIFICANT_SD * sd


def measure_turn(world: np.ndarray, length_m: float, start_frame: float, end_frame: float,
                 fps: float, scale_sd_rel: float = 0.0) -> Turn | None:
    """:class:`Turn` fitted over frames ``start_frame`` … ``end_frame`` of ``world`` ``(n, 4,
    2)`` m; ``None`` where fewer than 8 frames show it."""
    from .kinematics import correlation_factor

    end = min(int(end_frame), len(world))
    frames = np.arange(int(math.ceil(start_frame)), end)
    if len(frames) < 8:
        return None
    across, along = axis_components(world[frames])
    keep = np.isfinite(across) & np.isfinite(along) & (across >= MIN_ACROSS * length_m)
    a2, v2 = np.where(keep, across**2, 0.0), np.where(keep, along**2, 0.0)
    count = keep.sum(axis=1)
    rows = count > 0
    if rows.sum() < 8:
        return None
    tau = (frames[rows] - start_frame) / fps
    u2 = a2[rows].sum(axis=1)
    X = np.stack([u2 * tau, u2 * tau**2], axis=1)
    rhs = count[rows] * length_m**2 - v2[rows].sum(axis=1) - u2
    coef, *_ = np.linalg.lstsq(X, rhs, rcond=None)
    resid = rhs - X @ coef
    var = float(resid @ resid) / max(len(rhs) - 2, 1)
    inv = np.linalg.inv(X.T @ X)
    cov = inv * var * correlation_factor(resid)
    # the scale's sd: every link (1 + δ) long; what the fit makes of it
    shifted, *_ = np.linalg.lstsq(X, rhs - 2.0 * scale_sd_rel * (u2 + v2[rows].sum(axis=1)),
                                  rcond=None)
    d = shifted - coef
    return Turn(float(start_frame), float(fps), coef, cov + np.outer(d, d), int(rows.sum()))


def square_on(world: np.ndarray, turn: Turn) -> np.ndarray:
    """The joints put back square-on by the fitted turn (:func:`unturned`)."""
    return unturned(world, turn.cos(len(world)))
