"""Free flight of the linkage after take-off: foot height and knee angle, springs still acting.

With the foot at height ``y`` (x stays 0 by symmetry) every part is at
``(a L cos θ/2, y + b L sin θ/2)``, so the kinetic energy is
``½ m_T ẏ² + M₁₂(θ) ẏ θ̇ + ½ M(θ) θ̇²`` with ``M₁₂ = ½ L cos(θ/2) Σ m b`` and ``M(θ)`` of the
stance model. Lagrange's equations:

    m_T ÿ + M₁₂ θ̈ = −m_T g + ¼ L sin(θ/2) Σ m b · θ̇²
    M₁₂ ÿ + M θ̈  = 2k(θ₀ − θ) − 2c θ̇ − ½ g L cos(θ/2) Σ m b − ½ M′(θ) θ̇²

(the first says the CoM falls freely). With a knee stop (the default) the legs cannot pass the
straight pose: at θ = π a perfectly elastic stop reverses θ̇ (there ``M₁₂ = 0``, so ``ẏ`` is
unchanged and energy is kept); without one the knees pass each other and θ exceeds π.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import ModelError
from .linkage import Linkage

__all__ = ["FlightSolution", "fly"]


@dataclass(frozen=True, eq=False)
class FlightSolution:
    """Piecewise-smooth flight from ``t0`` to ``t_end``; call it for ``(y, θ, ẏ, θ̇)``."""

    linkage: Linkage
    t0: float
    t_end: float
    stops_s: tuple[float, ...]       # instants of the straight-pose stop
    landed: bool                     # the foot came back to the ground before t_end
    pieces: list = field(repr=False)  # (t_start, t_stop, OdeSolution)

    def __call__(self, t) -> np.ndarray:
        """State ``[y_foot_m, knee_angle_rad, y_foot_rate_mps, knee_rate_radps]`` at ``t``.

        ``t`` is a scalar or 1-D array within ``[t0, t_end]``; result shape ``(4,)`` or ``(4, n)``.
        """
        t = np.asarray(t, dtype=float)
        flat = np.atleast_1d(t)
        out = np.empty((4, flat.size))
        starts = np.array([p[0] for p in self.pieces])
        idx = np.clip(np.searchsorted(starts, flat, side="right") - 1, 0, len(self.pieces) - 1)
        for i in np.unique(idx):
            sel = idx == i
            out[:, sel] = self.pieces[i][2](flat[sel])
        return out[:, 0] if t.ndim == 0 else out

    def energy(self, t, charged_angle_rad: float) -> np.ndarray:
        """Mechanical energy (J) at ``t``, GPE from the charged pose on the ground."""
        y, th, yd, thd = self(t)
        lk = self.linkage
        m12 = 0.5 * lk.length_m * np.cos(th / 2) * lk.sum_mb
        ke = 0.5 * lk.total_mass_kg * yd**2 + m12 * yd * thd + 0.5 * lk.inertia(th) * thd**2
        gpe = lk.g * (lk.total_mass_kg * y + lk.length_m * lk.sum_mb
                      * (np.sin(th / 2) - math.sin(charged_angle_rad / 2)))
        return ke + gpe + lk.stiffness_per_knee * (lk.natural_angle_rad - th) ** 2


def _rhs(lk: Linkage):
    L, G, mt, g = lk.length_m, float(lk.sum_mb), float(lk.total_mass_kg), lk.g
    L2_4, a2, b2 = L * L / 4.0, float(lk.sum_ma2), float(lk.sum_mb2)
    i4, dm = float(lk.sum_inertia) / 4.0, L * L / 8.0 * (float(lk.sum_ma2) - float(lk.sum_mb2))
    k2, th0, c2 = 2.0 * lk.stiffness_per_knee, lk.natural_angle_rad, 2.0 * lk.damping_per_knee
    sin, cos = math.sin, math.cos

    def rhs(t, q):
        th, yd, thd = float(q[1]), float(q[2]), float(q[3])
        s, c = sin(0.5 * th), cos(0.5 * th)
        m12, m22 = 0.5 * L * c * G, L2_4 * (a2 * s * s + b2 * c * c) + i4
        f1 = -mt * g + 0.25 * L * s * G * thd * thd
        f2 = k2 * (th0 - th) - c2 * thd - 0.5 * g * L * G * c - 0.5 * dm * sin(th) * thd * thd
        det = mt * m22 - m12 * m12
        return (yd, thd, (m22 * f1 - m12 * f2) / det, (mt * f2 - m12 * f1) / det)
    return rhs


def _never(t, q):
    return 1.0


def fly(linkage: Linkage, *, t0: float, knee_angle_rad: float, knee_rate_radps: float,
        t_end: float, rtol: float = 1e-11, max_stops: int = 10_000,
        knee_stop: bool = True) -> FlightSolution:
    """Integrate the flight from take-off (foot on the ground, at rest) to ``t_end``.

    Stops early, with ``landed=True``, if the foot comes back down to the ground.
    """
    lk = linkage
    rhs = _rhs(lk)

    def straight(t, q):
        return q[1] - math.pi

    def landing(t, q):  # 1 nm below the ground: not triggered by round-off at take-off
        return q[0] + 1e-9

    straight.terminal, straight.direction = True, 1
    landing.terminal, landing.direction = True, -1
    pieces, stops = [], []
    t, q = t0, np.array([0.0, knee_angle_rad, 0.0, knee_rate_radps])
    landed = False
    while t < t_end:
        sol = solve_ivp(rhs, (t, t_end), q, method="DOP853", dense_output=True,
                        events=(straight if knee_stop else _never, landing), rtol=rtol,
                        atol=(1e-12, 1e-12, 1e-10, 1e-9))
        if sol.status == -1:
            raise ModelError(f"the flight model cannot be integrated ({sol.message}): its "
                             "values are far outside what a robot has")
        t_stop = float(sol.t[-1])
        pieces.append((t, t_stop, sol.sol))
        if sol.status == 0:
            break
        if len(sol.t_events[1]):
            landed, t = True, t_stop
            break
        q = sol.y_events[0][0].copy()
        q[1] = math.pi
        q[3] = -abs(q[3])  # elastic stop: M12 = 0 at θ = π, so only θ̇ reverses
        stops.append(t_stop)
        t = t_stop
        if len(stops) > max_stops:
            raise RuntimeError("flight integration: the straight-pose stop chatters")
    return FlightSolution(lk, t0, t if landed else t_end, tuple(stops), landed, pieces)
