"""Inverted baton: a point mass on a massless rod, pivoting on the ground on a torsion spring.

The rod of length ``d`` is at angle θ from the ground, charged flat (θ = 0) against a spring of
stiffness ``k_r`` and natural angle θ_i. With the pivot on the ground,

    m d² θ̈ = k_r (θ_i − θ) − m g d cos θ,
    F_R = (k_r (θ_i − θ)/d) cos θ + m g sin² θ − m d θ̇² sin θ       (vertical ground reaction).

Energy gives θ̇ as a closed form of θ,

    ½ m d² θ̇² = ½ k_r θ_i² − ½ k_r (θ_i − θ)² − m g d sin θ,

so the take-off angle is the first root of ``F_R(θ, θ̇(θ))`` and the take-off time is the
quadrature ``∫ dθ / θ̇``. Centripetal force makes the take-off premature when the spring is stiff.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

from .. import G_MPS2, columns as col
from .pair import PairModel
from .takeoff import DEFAULT_TOLERANCE_RAD, classify_takeoff

__all__ = ["Baton", "BatonTakeoff", "takeoff_closed_form", "simulate", "BatonRobot"]


@dataclass(frozen=True)
class Baton:
    mass_kg: float
    length_m: float
    stiffness_Nm_per_rad: float
    natural_angle_rad: float
    g: float = G_MPS2

    @classmethod
    def from_normalised(cls, normalised_stiffness: float, natural_angle_rad: float, *,
                        mass_kg: float = 1.0, length_m: float = 1.0) -> "Baton":
        """Build from k_r/(m g d) and the natural angle."""
        return cls(mass_kg, length_m, normalised_stiffness * mass_kg * G_MPS2 * length_m,
                   natural_angle_rad)

    @property
    def stored_energy_J(self) -> float:
        return 0.5 * self.stiffness_Nm_per_rad * self.natural_angle_rad**2

    def rate_squared(self, theta):
        """θ̇² (rad²/s²) at angle θ from energy conservation."""
        k, ti, m, d, g = (self.stiffness_Nm_per_rad, self.natural_angle_rad, self.mass_kg,
                          self.length_m, self.g)
        return (k * ti**2 - k * (ti - theta) ** 2 - 2 * m * g * d * np.sin(theta)) / (m * d * d)

    def acceleration(self, theta):
        k, ti, m, d, g = (self.stiffness_Nm_per_rad, self.natural_angle_rad, self.mass_kg,
                          self.length_m, self.g)
        return (k * (ti - theta) - m * g * d * np.cos(theta)) / (m * d * d)

    def ground_reaction(self, theta, rate):
        """Vertical ground reaction force (N)."""
        k, ti, m, d, g = (self.stiffness_Nm_per_rad, self.natural_angle_rad, self.mass_kg,
                          self.length_m, self.g)
        return (k * (ti - theta) / d * np.cos(theta) + m * g * np.sin(theta) ** 2
                - m * d * rate * rate * np.sin(theta))


@dataclass(frozen=True)
class BatonTakeoff:
    time_s: float
    angle_rad: float
    rate_radps: float
    com_vy_mps: float
    efficiency: float
    classification: str


def _takeoff(b: Baton, t: float, theta: float, rate: float, tolerance: float) -> BatonTakeoff:
    vy = b.length_m * math.cos(theta) * rate
    return BatonTakeoff(t, theta, rate, vy, 0.5 * b.mass_kg * vy**2 / b.stored_energy_J,
                        classify_takeoff(theta, b.natural_angle_rad, tolerance=tolerance))


def takeoff_closed_form(b: Baton, *, tolerance_rad: float = DEFAULT_TOLERANCE_RAD,
                        n_scan: int = 20001) -> BatonTakeoff | None:
    """Take-off from the energy integral: first root of F_R(θ), time by quadrature.

    Returns ``None`` when the spring cannot lift the rod, or the rod stalls (θ̇ → 0) or falls
    flat on the other side without leaving the ground.
    """
    if b.acceleration(0.0) <= 0.0:
        return None
    grid = np.linspace(0.0, math.pi, n_scan)[1:]
    w2 = b.rate_squared(grid)

    def f(theta):
        return b.ground_reaction(theta, math.sqrt(max(b.rate_squared(theta), 0.0)))

    fr = b.ground_reaction(grid, np.sqrt(np.clip(w2, 0.0, None)))
    stall = np.flatnonzero(w2 <= 0.0)
    lift = np.flatnonzero(fr <= 0.0)
    if not len(lift) or (len(stall) and stall[0] <= lift[0]):
        return None
    j = lift[0]
    lo = grid[j - 1] if j else 1e-12
    theta = brentq(f, lo, grid[j], xtol=1e-14, rtol=1e-14)
    # substitute θ = u² to remove the 1/√θ singularity of dθ/θ̇ at release
    t, _ = quad(lambda u: 2.0 * u / math.sqrt(b.rate_squared(u * u)) if u > 0 else
                2.0 / math.sqrt(2.0 * b.acceleration(0.0)),
                0.0, math.sqrt(theta), epsabs=1e-13, epsrel=1e-12, limit=200)
    return _takeoff(b, t, theta, math.sqrt(b.rate_squared(theta)), tolerance_rad)


def simulate(b: Baton, *, t_max_s: float = 10.0, n_samples: int = 400,
             tolerance_rad: float = DEFAULT_TOLERANCE_RAD,
             rtol: float = 1e-11) -> tuple[BatonTakeoff | None, pd.DataFrame]:
    """Integrate θ̈ numerically to F_R = 0; time series ``t_s, knee_angle_rad, knee_rate_radps,
    grf_N`` (θ is the rod angle)."""
    def rhs(t, y):
        return (y[1], b.acceleration(y[0]))

    def grf(t, y):
        return b.ground_reaction(y[0], y[1])

    def stalled(t, y):
        return y[1]

    grf.terminal, grf.direction = True, -1
    stalled.terminal, stalled.direction = True, -1
    if b.acceleration(0.0) <= 0.0:  # the spring cannot lift the rod off the ground
        return None, pd.DataFrame({col.T: [0.0], col.KNEE_ANGLE: [0.0], col.KNEE_RATE: [0.0],
                                   col.GRF: [b.ground_reaction(0.0, 0.0)]})
    sol = solve_ivp(rhs, (0.0, t_max_s), (0.0, 0.0), method="DOP853", events=(grf, stalled),
                    dense_output=True, rtol=rtol, atol=1e-13)
    took_off = len(sol.t_events[0]) > 0
    t_end = float(sol.t_events[0][0]) if took_off else float(sol.t[-1])
    t = np.linspace(0.0, t_end, n_samples)
    theta, rate = sol.sol(t)
    ts = pd.DataFrame({col.T: t, col.KNEE_ANGLE: theta, col.KNEE_RATE: rate,
                       col.GRF: b.ground_reaction(theta, rate)})
    if not took_off:
        return None, ts
    th, w = sol.y_events[0][0]
    return _takeoff(b, t_end, float(th), float(w), tolerance_rad), ts


# ------------------------------------------------------------------------------------------
# the baton of a spec: a foot's mass, any charge, viscous damping, and the flight
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BatonRobot(PairModel):
    """The baton of a spec (:class:`pipeline.robot.BatonSpec`): a body mass at B on a massless
    rod of length ``d`` turning about its foot F on the ground on a torsion spring. The rod's
    angle θ from the ground (the stroke; B on the ``side`` it was charged towards, +1: +x)
    obeys, with the foot on the ground,

        m_B d² θ̈ = k_r (θ_i − θ) − c θ̇ − m_B g d cos θ,
        F_R = m_B d (θ̈ cos θ − θ̇² sin θ) + m_T g          (vertical ground reaction),

    from rest at the charged angle; the foot leaves when ``F_R`` reaches 0 (with ``m_F = 0``
    and the rod charged flat this is :class:`Baton`, whose closed forms it meets). In flight
    the foot, a point mass, holds no torque: the two masses turn about the freely falling CoM
    at the take-off's rate."""

    body_kg: float
    foot_kg: float
    stiffness_Nm_per_rad: float
    natural_angle_rad: float
    rod_length_m: float
    damping_Nms_per_rad: float = 0.0
    side: float = 1.0
    g: float = G_MPS2

    columns = ("rod_angle_rad", "rod_rate_radps")
    FITTED = ("stiffness_Nm_per_rad", "damping_Nms_per_rad", "natural_angle_rad")

    @classmethod
    def from_spec(cls, spec, **changes) -> "BatonRobot":
        base = dict(body_kg=spec.body_kg, foot_kg=spec.foot_kg,
                    stiffness_Nm_per_rad=spec.stiffness_Nm_per_rad,
                    natural_angle_rad=spec.natural_angle_rad, rod_length_m=spec.rod_length_m,
                    damping_Nms_per_rad=spec.damping_Nms_per_rad)
        return cls(**{**base, **changes})

    @property
    def natural(self) -> float:
        return self.natural_angle_rad

    @property
    def tolerance(self) -> float:
        return DEFAULT_TOLERANCE_RAD

    @property
    def damped(self) -> bool:
        return self.damping_Nms_per_rad > 0

    def as_paper_baton(self) -> Baton:
        """The paper's baton of this one (its body's mass alone, no damping)."""
        return Baton(self.body_kg, self.rod_length_m, self.stiffness_Nm_per_rad,
                     self.natural_angle_rad, self.g)

    def spring_energy_J(self, angle_rad):
        return 0.5 * self.stiffness_Nm_per_rad * (self.natural_angle_rad - angle_rad) ** 2

    def acceleration(self, angle_rad, rate_radps):
        d = self.rod_length_m
        torque = self.stiffness_Nm_per_rad * (self.natural_angle_rad - angle_rad) \
            - self.damping_Nms_per_rad * rate_radps
        return (torque - self.body_kg * self.g * d * np.cos(angle_rad)) / (self.body_kg * d * d)

    def grf_N(self, angle_rad, rate_radps):
        d = self.rod_length_m
        acc = self.acceleration(angle_rad, rate_radps)
        return self.body_kg * d * (acc * np.cos(angle_rad) - rate_radps**2 * np.sin(angle_rad)) \
            + self.total_kg * self.g

    def relative(self, angle_rad):
        d = self.rod_length_m
        return (self.side * d * np.cos(angle_rad), d * np.sin(angle_rad))

    def relative_rate(self, angle_rad, rate_radps):
        d = self.rod_length_m
        return (-self.side * d * np.sin(angle_rad) * rate_radps,
                d * np.cos(angle_rad) * rate_radps)

    def flight_acceleration(self, angle_rad, rate_radps):
        return 0.0

    def fit_scale(self) -> np.ndarray:
        """The fitted parameters' scales: the stiffness, the damping that takes a tenth of the
        spring's torque at the push's rate, and 0.1 rad of natural angle."""
        k, inertia = self.stiffness_Nm_per_rad, self.body_kg * self.rod_length_m**2
        return np.array([k, 0.1 * k * math.sqrt(inertia / k), 0.1])

    def fit_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        k = self.stiffness_Nm_per_rad
        return np.array([0.05 * k, 0.0, 1e-3]), np.array([20.0 * k, np.inf, math.pi])
