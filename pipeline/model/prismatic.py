"""Prismatic jumper: a sprung body mass on a massless linear spring over an unsprung foot.

The body B rises by ``y`` from the charged state, where the spring of natural length ``d`` is
fully compressed (stored energy ½kd², peak charging force ``F_max = kd − m_B g``). With the
foot on the ground,

    m_B ÿ = k (d − y) − m_B g,         F_R = k (d − y) + m_F g,

so with ω = √(k/m_B) and ``P = kd − m_B g``:  ``y = P/k (1 − cos ωt)``, ``ẏ = P/√(k m_B) sin ωt``,
``ÿ = P/m_B cos ωt``. Take-off (F_R = 0) is at ``y_to = d + m_F g / k`` and

    t_to   = √(m_B/k) · arccos(−m_T g / (kd − m_B g))
    ẏ_to²  = [kd (kd − 2 m_B g) − m_F g² (2 m_B + m_F)] / (k m_B)
    ẏ_CG,to = (m_B / m_T) ẏ_to,     ε = m_T ẏ_CG,to² / (k d²)

(derived here: the printed forms of the arccos argument and of the ``2 m_B ± m_F`` term differ).
Take-off needs ``F_max ≥ m_T g`` (α ≥ 1) and a body mass; otherwise the foot never lifts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

from .. import G_MPS2, columns as col
from .pair import PairModel
from .takeoff import classify_takeoff

__all__ = ["Prismatic", "PrismaticTakeoff", "takeoff_closed_form", "simulate", "Hopper"]

LENGTH_TOLERANCE = 1e-3
"""Idealised band of the classification, as a fraction of the natural length."""


@dataclass(frozen=True)
class Prismatic:
    """Body mass, foot mass (kg), spring stiffness (N/m) and natural length (m)."""

    body_kg: float
    foot_kg: float
    stiffness_N_per_m: float
    natural_length_m: float
    g: float = G_MPS2

    @classmethod
    def from_ratios(cls, *, force_to_weight: float, body_mass_fraction: float,
                    total_mass_kg: float = 1.0, natural_length_m: float = 1.0) -> "Prismatic":
        """Build from α = F_max/(m_T g) and m_B/m_T (the spring gives F_max at full charge)."""
        if not 0.0 <= body_mass_fraction <= 1.0:
            raise ValueError(f"body_mass_fraction must be in [0, 1], got {body_mass_fraction!r}")
        m_b = body_mass_fraction * total_mass_kg
        k = (force_to_weight * total_mass_kg * G_MPS2 + m_b * G_MPS2) / natural_length_m
        return cls(m_b, total_mass_kg - m_b, k, natural_length_m)

    @property
    def total_kg(self) -> float:
        return self.body_kg + self.foot_kg

    @property
    def peak_force_N(self) -> float:
        return self.stiffness_N_per_m * self.natural_length_m - self.body_kg * self.g

    @property
    def force_to_weight(self) -> float:
        return self.peak_force_N / (self.total_kg * self.g)

    @property
    def stored_energy_J(self) -> float:
        return 0.5 * self.stiffness_N_per_m * self.natural_length_m**2

    def no_takeoff_reason(self) -> str | None:
        """Why this design cannot leave the ground, or ``None`` if it can."""
        if self.body_kg <= 0.0:
            return "no take-off: all of the mass is at the foot"
        if self.peak_force_N < self.total_kg * self.g:
            return ("no take-off: the peak spring force is below the total weight "
                    f"(force-to-weight ratio {self.force_to_weight:.3g} < 1)")
        return None


@dataclass(frozen=True)
class PrismaticTakeoff:
    time_s: float
    body_y_m: float
    body_vy_mps: float
    com_vy_mps: float
    efficiency: float
    classification: str


def takeoff_closed_form(p: Prismatic) -> PrismaticTakeoff | None:
    """The take-off state from the closed forms, or ``None`` if it never takes off."""
    if p.no_takeoff_reason() is not None:
        return None
    k, d, mb, mf, g = p.stiffness_N_per_m, p.natural_length_m, p.body_kg, p.foot_kg, p.g
    mt = mb + mf
    t_to = math.sqrt(mb / k) * math.acos(-mt * g / (k * d - mb * g))
    y_to = d + mf * g / k
    vb = math.sqrt((k * d * (k * d - 2 * mb * g) - mf * g**2 * (2 * mb + mf)) / (k * mb))
    vcg = mb / mt * vb
    eff = mb / (mt * k**2 * d**2) * (k * d * (k * d - 2 * mb * g) - mf * g**2 * (2 * mb + mf))
    return PrismaticTakeoff(t_to, y_to, vb, vcg, eff,
                            classify_takeoff(y_to, d, tolerance=LENGTH_TOLERANCE * d))


def simulate(p: Prismatic, *, t_max_s: float | None = None, n_samples: int = 400,
             rtol: float = 1e-11) -> tuple[PrismaticTakeoff | None, pd.DataFrame]:
    """Integrate the equation of motion numerically up to take-off (F_R = 0).

    Returns the take-off state (``None`` if the foot never lifts within ``t_max_s``, default
    ten spring periods) and a time series with columns ``t_s, body_y_m, com_vy_mps,
    com_ay_mps2, grf_N``.
    """
    k, d, mb, mf, g = p.stiffness_N_per_m, p.natural_length_m, p.body_kg, p.foot_kg, p.g
    mt = mb + mf
    if mb <= 0.0:
        return None, pd.DataFrame({col.T: [0.0], col.BODY_Y: [0.0], col.COM_VY: [0.0],
                                   col.COM_AY: [0.0], col.GRF: [mt * g]})
    period = 2 * math.pi * math.sqrt(mb / k)
    t_max = 10 * period if t_max_s is None else t_max_s

    def rhs(t, y):
        return (y[1], (k * (d - y[0]) - mb * g) / mb)

    def grf(t, y):
        return k * (d - y[0]) + mf * g

    grf.terminal, grf.direction = True, -1
    sol = solve_ivp(rhs, (0.0, t_max), (0.0, 0.0), method="DOP853", events=grf,
                    dense_output=True, rtol=rtol, atol=1e-13 * d)
    took_off = len(sol.t_events[0]) > 0
    t_end = float(sol.t_events[0][0]) if took_off else t_max
    t = np.linspace(0.0, t_end, n_samples)
    y, v = sol.sol(t)
    acc_b = (k * (d - y) - mb * g) / mb
    ts = pd.DataFrame({col.T: t, col.BODY_Y: y, col.COM_VY: mb / mt * v,
                       col.COM_AY: mb / mt * acc_b, col.GRF: k * (d - y) + mf * g})
    if not took_off:
        return None, ts
    y_to, v_to = sol.y_events[0][0]
    vcg = mb / mt * v_to
    return (PrismaticTakeoff(t_end, float(y_to), float(v_to), float(vcg),
                             mt * vcg**2 / (k * d**2),
                             classify_takeoff(y_to, d, tolerance=LENGTH_TOLERANCE * d)), ts)


# ------------------------------------------------------------------------------------------
# the hopper of a spec: any charge, viscous damping, and the flight
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Hopper(PairModel):
    """The prismatic hopper of a spec (:class:`pipeline.robot.PrismaticSpec`): with the foot on
    the ground the spring's length ``s`` (B–F, the stroke) obeys

        m_B s̈ = k (d − s) − c ṡ − m_B g,        F_R = k (d − s) − c ṡ + m_F g,

    from rest at the charged length; the foot leaves when ``F_R`` reaches 0. In flight the CoM
    falls freely and the two masses swing on the spring about it,
    ``μ s̈ = k (d − s) − c ṡ`` (μ = m_B m_F / m_T). With ``c = 0`` and the spring charged to
    ``s_c`` this is :class:`Prismatic` of natural length ``d − s_c``
    (:meth:`undamped_equivalent`), whose closed forms it meets. ``g`` is gravity along B–F
    (g·cos(lean) for a robot on a leaning guide)."""

    body_kg: float
    foot_kg: float
    stiffness_N_per_m: float
    natural_length_m: float
    damping_Ns_per_m: float = 0.0
    g: float = G_MPS2

    columns = ("spring_length_m", "spring_rate_mps")
    FITTED = ("stiffness_N_per_m", "damping_Ns_per_m")

    @classmethod
    def from_spec(cls, spec, **changes) -> "Hopper":
        base = dict(body_kg=spec.body_kg, foot_kg=spec.foot_kg,
                    stiffness_N_per_m=spec.stiffness_N_per_m,
                    natural_length_m=spec.natural_length_m,
                    damping_Ns_per_m=spec.damping_Ns_per_m,
                    g=G_MPS2 * math.cos(spec.lean_rad))
        return cls(**{**base, **changes})

    @property
    def natural(self) -> float:
        return self.natural_length_m

    @property
    def tolerance(self) -> float:
        return LENGTH_TOLERANCE * self.natural_length_m

    @property
    def damped(self) -> bool:
        return self.damping_Ns_per_m > 0

    def spring_energy_J(self, length_m):
        return 0.5 * self.stiffness_N_per_m * (self.natural_length_m - length_m) ** 2

    def undamped_equivalent(self, charged_length_m: float) -> Prismatic:
        """The paper's model of this hopper charged to ``charged_length_m`` (no damping)."""
        return Prismatic(self.body_kg, self.foot_kg, self.stiffness_N_per_m,
                         self.natural_length_m - charged_length_m, self.g)

    def _push(self, length_m, rate_mps):
        return self.stiffness_N_per_m * (self.natural_length_m - length_m) \
            - self.damping_Ns_per_m * rate_mps

    def acceleration(self, length_m, rate_mps):
        return self._push(length_m, rate_mps) / self.body_kg - self.g

    def grf_N(self, length_m, rate_mps):
        """The vertical ground reaction (N) with the foot on the ground."""
        return self._push(length_m, rate_mps) + self.foot_kg * self.g

    def relative(self, length_m):
        return (np.zeros(np.shape(length_m)), np.asarray(length_m, float))

    def relative_rate(self, length_m, rate_mps):
        return (np.zeros(np.shape(rate_mps)), np.asarray(rate_mps, float))

    def flight_acceleration(self, length_m, rate_mps):
        if self.foot_kg <= 0.0:                # a massless foot: the spring pushes no more
            return 0.0
        return self._push(length_m, rate_mps) / (self.body_kg * self.foot_kg / self.total_kg)

    def fit_scale(self) -> np.ndarray:
        """The fitted parameters' scales: the stiffness, and the damping that takes a tenth
        of the spring's force at the push's speed."""
        k = self.stiffness_N_per_m
        return np.array([k, 0.1 * k * math.sqrt(self.body_kg / k)])

    def fit_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        k = self.stiffness_N_per_m
        return np.array([0.05 * k, 0.0]), np.array([20.0 * k, np.inf])
