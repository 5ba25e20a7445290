"""Rhomboid spring-linkage model of the acceleration phase (Lagrangian, one degree of freedom).

Geometry (foot F on the ground at the origin, y up, knee angle θ = angle BAF)::

    B = (0, 2L sin θ/2)         body
    A = (−L cos θ/2, L sin θ/2)  left knee,  D = (+L cos θ/2, L sin θ/2)  right knee
    link centres at the midpoints; each link turns at ±θ̇/2

Every component (joint point mass, thin uniform link, payload) sits at
``x = a·L·cos(θ/2), y = b·L·sin(θ/2)`` for constants ``a, b``. The kinetic energy is then
``½ M(θ) θ̇²`` with

    M(θ) = L²/4 · (Σ m a² · sin²(θ/2) + Σ m b² · cos²(θ/2)) + Σ I / 4,

the potential ``V = g L sin(θ/2) Σ m b + k (θ₀ − θ)²`` (two knee springs, ½k(θ₀−θ)² each),
and Lagrange's equation gives

    M θ̈ + ½ M′(θ) θ̇² = 2k(θ₀ − θ) − 2c θ̇ − ½ g L cos(θ/2) Σ m b,

with ``c`` an optional viscous damping per knee. The vertical ground reaction force is
``F_R = m_T (g + ÿ_CG)``; take-off is the first instant with ``F_R = 0``.

The lumped sums are computed from the components, so any mass distribution works; the paper's
coefficients ``m_A = 4 Σ m a²``, ``m_B = 4 Σ m b²``, ``m_C`` and ``m_D = 2 Σ m b`` follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

from .. import G_MPS2, columns as col
from ..errors import ModelError
from ..robot import RobotSpec
from .takeoff import DEFAULT_TOLERANCE_RAD, classify_takeoff

__all__ = [
    "Component",
    "components",
    "Linkage",
    "EnergyBreakdown",
    "TakeoffState",
    "LinkageResult",
    "simulate",
    "joint_positions",
]


@dataclass(frozen=True)
class Component:
    """A rigid part of the linkage at ``(a·L·cos θ/2, b·L·sin θ/2)`` from the foot.

    ``inertia_kgm2`` is about the part's own centre; parts with inertia turn at ±θ̇/2.
    """

    name: str
    mass_kg: float
    a: float
    b: float
    inertia_kgm2: float = 0.0


def components(spec: RobotSpec) -> tuple[Component, ...]:
    """The spec's parts: joints B, A, D, F (with payload) and the four thin links."""
    L = spec.segment_length_m
    upper = spec.masses_kg.upper_links / 2.0
    lower = spec.masses_kg.lower_links / 2.0
    knee = spec.knee_mass_kg / 2.0
    return (
        Component("B", spec.body_mass_kg, 0.0, 2.0),
        Component("BA", upper, -0.5, 1.5, upper * L**2 / 12.0),
        Component("BD", upper, 0.5, 1.5, upper * L**2 / 12.0),
        Component("A", knee, -1.0, 1.0),
        Component("D", knee, 1.0, 1.0),
        Component("AF", lower, -0.5, 0.5, lower * L**2 / 12.0),
        Component("DF", lower, 0.5, 0.5, lower * L**2 / 12.0),
        Component("F", spec.foot_mass_kg, 0.0, 0.0),
    )


def joint_positions(theta: np.ndarray | float, length_m: float) -> dict[str, np.ndarray]:
    """World positions (m) of B, A, D, F relative to the foot, each of shape ``(..., 2)``."""
    theta = np.asarray(theta, dtype=float)
    c, s = np.cos(theta / 2.0), np.sin(theta / 2.0)
    zero = np.zeros_like(theta)
    return {
        "B": np.stack([zero, 2.0 * length_m * s], axis=-1),
        "A": np.stack([-length_m * c, length_m * s], axis=-1),
        "D": np.stack([length_m * c, length_m * s], axis=-1),
        "F": np.stack([zero, zero], axis=-1),
    }


@dataclass(frozen=True)
class Linkage:
    """Lumped dynamics of a rhomboid linkage standing on its foot.

    Fields may be numpy arrays of one shape (a batch of designs); every method broadcasts.
    Build it with :meth:`from_spec`.
    """

    length_m: float
    stiffness_per_knee: float
    natural_angle_rad: float
    damping_per_knee: float
    total_mass_kg: float
    sum_ma2: float          # Σ m a²  (kg)
    sum_mb2: float          # Σ m b²  (kg)
    sum_mb: float           # Σ m b   (kg)
    sum_inertia: float      # Σ I     (kg m²)
    g: float = G_MPS2

    @classmethod
    def from_spec(cls, spec: RobotSpec, *, stiffness_per_knee: float | None = None,
                  natural_angle_rad: float | None = None,
                  damping_per_knee: float | None = None) -> "Linkage":
        """Lump the spec's components; spring parameters may be overridden (for fitting)."""
        parts = components(spec)
        return cls(
            length_m=spec.segment_length_m,
            stiffness_per_knee=(spec.stiffness_per_knee_Nm_per_rad
                                if stiffness_per_knee is None else stiffness_per_knee),
            natural_angle_rad=(spec.natural_angle_rad
                               if natural_angle_rad is None else natural_angle_rad),
            damping_per_knee=(spec.damping_per_knee_Nms_per_rad
                              if damping_per_knee is None else damping_per_knee),
            total_mass_kg=sum(p.mass_kg for p in parts),
            sum_ma2=sum(p.mass_kg * p.a**2 for p in parts),
            sum_mb2=sum(p.mass_kg * p.b**2 for p in parts),
            sum_mb=sum(p.mass_kg * p.b for p in parts),
            sum_inertia=sum(p.inertia_kgm2 for p in parts),
            g=G_MPS2 * math.cos(spec.lean_rad),       # gravity along the robot's axis
        )

    # -- equation of motion -------------------------------------------------------------
    def inertia(self, theta):
        """Generalised inertia M(θ) (kg m²)."""
        s, c = np.sin(theta / 2.0), np.cos(theta / 2.0)
        return (self.length_m**2 / 4.0 * (self.sum_ma2 * s * s + self.sum_mb2 * c * c)
                + self.sum_inertia / 4.0)

    def inertia_derivative(self, theta):
        """dM/dθ (kg m²/rad)."""
        return self.length_m**2 / 8.0 * (self.sum_ma2 - self.sum_mb2) * np.sin(theta)

    def spring_torque(self, theta, rate=0.0):
        """Generalised force of both knee springs and dampers (N m)."""
        return (2.0 * self.stiffness_per_knee * (self.natural_angle_rad - theta)
                - 2.0 * self.damping_per_knee * rate)

    def gravity_torque(self, theta):
        """dGPE/dθ (N m)."""
        return 0.5 * self.g * self.length_m * self.sum_mb * np.cos(theta / 2.0)

    def acceleration(self, theta, rate):
        """Knee angular acceleration θ̈ (rad/s²) from Lagrange's equation."""
        return ((self.spring_torque(theta, rate) - self.gravity_torque(theta)
                 - 0.5 * self.inertia_derivative(theta) * rate * rate) / self.inertia(theta))

    # -- centre of mass and ground reaction ---------------------------------------------
    def com_height(self, theta):
        """CoM height above the foot (m)."""
        return self.length_m * np.sin(theta / 2.0) * self.sum_mb / self.total_mass_kg

    def com_velocity(self, theta, rate):
        """Vertical CoM velocity (m/s)."""
        return 0.5 * self.length_m * np.cos(theta / 2.0) * rate * self.sum_mb / self.total_mass_kg

    def com_acceleration(self, theta, rate, acc=None):
        """Vertical CoM acceleration (m/s²); ``acc`` defaults to the equation of motion."""
        if acc is None:
            acc = self.acceleration(theta, rate)
        return (0.5 * self.length_m * self.sum_mb / self.total_mass_kg
                * (np.cos(theta / 2.0) * acc - 0.5 * np.sin(theta / 2.0) * rate * rate))

    def ground_reaction(self, theta, rate):
        """Vertical ground reaction force on the foot (N), m_T (g + ÿ_CG)."""
        return self.total_mass_kg * (self.g + self.com_acceleration(theta, rate))

    def scalar_dynamics(self):
        """Fast plain-float versions of :meth:`acceleration` and :meth:`ground_reaction`.

        Returns ``(acceleration(θ, θ̇), ground_reaction(θ, θ̇))`` for a scalar linkage; the
        integrators call them thousands of times, where numpy's per-call cost dominates.
        """
        L2_4 = self.length_m**2 / 4.0
        a2, b2 = float(self.sum_ma2), float(self.sum_mb2)
        i4 = float(self.sum_inertia) / 4.0
        dm = self.length_m**2 / 8.0 * (a2 - b2)
        k2, th0, c2 = 2.0 * self.stiffness_per_knee, self.natural_angle_rad, \
            2.0 * self.damping_per_knee
        grav = 0.5 * self.g * self.length_m * self.sum_mb
        mt, g = float(self.total_mass_kg), self.g
        com = 0.5 * self.length_m * self.sum_mb / mt
        sin, cos = math.sin, math.cos

        def acceleration(theta: float, rate: float) -> float:
            s, c = sin(0.5 * theta), cos(0.5 * theta)
            inertia = L2_4 * (a2 * s * s + b2 * c * c) + i4
            return (k2 * (th0 - theta) - c2 * rate - grav * c
                    - 0.5 * dm * sin(theta) * rate * rate) / inertia

        def ground_reaction(theta: float, rate: float) -> float:
            acc = acceleration(theta, rate)
            return mt * (g + com * (cos(0.5 * theta) * acc - 0.5 * sin(0.5 * theta) * rate * rate))

        return acceleration, ground_reaction

    # -- energies -------------------------------------------------------------------------
    def stored_energy(self, charged_angle_rad):
        """Elastic energy of both springs at the charged angle (J)."""
        return self.stiffness_per_knee * (self.natural_angle_rad - charged_angle_rad) ** 2

    def energies(self, theta, rate, charged_angle_rad, dissipated=0.0) -> dict[str, np.ndarray]:
        """Energy breakdown (J) keyed by the ``columns`` energy names; GPE from the charged pose."""
        s, c = np.sin(theta / 2.0), np.cos(theta / 2.0)
        L2w2 = self.length_m**2 * rate * rate
        ke_y = L2w2 / 8.0 * self.sum_mb2 * c * c
        ke_y_com = L2w2 / 8.0 * self.sum_mb**2 / self.total_mass_kg * c * c
        out = {
            col.GPE: self.g * self.length_m * self.sum_mb * (s - np.sin(charged_angle_rad / 2.0)),
            col.EPE: self.stiffness_per_knee * (self.natural_angle_rad - theta) ** 2,
            col.KE_X: L2w2 / 8.0 * self.sum_ma2 * s * s,
            col.KE_Y_COM: ke_y_com,
            col.KE_Y_REL: ke_y - ke_y_com,
            col.KE_ROT: self.sum_inertia / 8.0 * rate * rate,
            col.DISSIPATED: dissipated + 0.0 * theta,
        }
        out[col.TOTAL] = sum(out[k] for k in col.ENERGY_COLUMNS)
        return out


@dataclass(frozen=True)
class EnergyBreakdown:
    """Where the stored energy is at one instant (J)."""

    gpe_J: float
    epe_J: float
    ke_x_J: float
    ke_y_com_J: float
    ke_y_relative_J: float
    ke_rot_J: float
    dissipated_J: float = 0.0

    @property
    def total_J(self) -> float:
        return (self.gpe_J + self.epe_J + self.ke_x_J + self.ke_y_com_J + self.ke_y_relative_J
                + self.ke_rot_J + self.dissipated_J)

    def fractions(self, stored_energy_J: float) -> dict[str, float]:
        """Fractions of the stored energy, keyed as in ``summary.json``."""
        return {
            "gpe": self.gpe_J / stored_energy_J,
            "ke_y_com": self.ke_y_com_J / stored_energy_J,
            "epe_residual": self.epe_J / stored_energy_J,
            "ke_x": self.ke_x_J / stored_energy_J,
            "ke_y_relative": self.ke_y_relative_J / stored_energy_J,
            "ke_rot": self.ke_rot_J / stored_energy_J,
            "dissipated": self.dissipated_J / stored_energy_J,
        }

    @classmethod
    def from_columns(cls, energies: dict) -> "EnergyBreakdown":
        return cls(
            gpe_J=float(energies[col.GPE]), epe_J=float(energies[col.EPE]),
            ke_x_J=float(energies[col.KE_X]), ke_y_com_J=float(energies[col.KE_Y_COM]),
            ke_y_relative_J=float(energies[col.KE_Y_REL]), ke_rot_J=float(energies[col.KE_ROT]),
            dissipated_J=float(energies[col.DISSIPATED]),
        )


@dataclass(frozen=True)
class TakeoffState:
    """The linkage at the instant its ground reaction force reaches zero."""

    time_s: float
    knee_angle_rad: float
    knee_rate_radps: float
    com_height_m: float
    com_vy_mps: float
    body_height_m: float
    classification: str
    stored_energy_J: float
    characteristic_length_m: float
    energy: EnergyBreakdown
    g: float = G_MPS2

    @property
    def knee_angle_deg(self) -> float:
        return math.degrees(self.knee_angle_rad)

    @property
    def efficiency(self) -> float:
        """Elastic-kinetic efficiency: vertical CoM kinetic energy / stored energy."""
        return self.energy.ke_y_com_J / self.stored_energy_J

    @property
    def jump_height_m(self) -> float:
        """CoM rise after take-off, v²/2g."""
        return self.com_vy_mps**2 / (2.0 * self.g)

    @property
    def normalised_jump_height(self) -> float:
        """h/d with d = 2L."""
        return self.jump_height_m / self.characteristic_length_m


@dataclass(frozen=True, eq=False)
class LinkageResult:
    """The acceleration phase from release to take-off (or to where it stopped).

    ``timeseries`` columns: ``t_s, knee_angle_rad, knee_rate_radps, knee_acc_radps2, body_y_m,
    com_y_m, com_vy_mps, com_ay_mps2, grf_N`` and the energy columns ``gpe_J, epe_J, ke_x_J,
    ke_y_com_J, ke_y_rel_J, ke_rot_J, dissipated_J, total_J``; its last row is the final state.
    """

    charged_angle_rad: float
    stored_energy_J: float
    takeoff: TakeoffState | None
    reason: str | None
    timeseries: pd.DataFrame = field(repr=False)
    solution: object = field(default=None, repr=False)
    """Dense solution ``t → [θ, θ̇, dissipated]`` over the phase (``None`` if nothing moved)."""

    @property
    def took_off(self) -> bool:
        return self.takeoff is not None

    @property
    def final(self) -> pd.Series:
        """The furthest state reached (the take-off state when it took off)."""
        return self.timeseries.iloc[-1]


def simulate(model: RobotSpec | Linkage, *, charged_angle_rad: float,
             t_max_s: float = 2.0, sample_interval_s: float = 1e-4,
             tolerance_rad: float = DEFAULT_TOLERANCE_RAD,
             stop_at_stall: bool = True, rtol: float = 1e-10) -> LinkageResult:
    """Integrate the acceleration phase from rest at the charged angle to take-off.

    Parameters
    ----------
    model
        A robot spec or a (scalar) :class:`Linkage`.
    charged_angle_rad
        Knee angle at release, in (0, π).
    t_max_s
        Give up (no take-off) after this long.
    sample_interval_s
        Spacing of the returned time series; the final state is always its last row.
    tolerance_rad
        Idealised band for the classification.
    stop_at_stall
        End the phase when the knee stops extending (the default); ``False`` follows the
        linkage oscillating on the ground up to ``t_max_s`` (rendering a failed jump).

    Returns
    -------
    LinkageResult
        ``takeoff`` is ``None`` with a ``reason`` when the robot never leaves the ground: all its
        mass at the foot, a spring too weak to lift it, the legs straightening or stalling first.
    """
    lk = Linkage.from_spec(model) if isinstance(model, RobotSpec) else model
    theta0 = float(charged_angle_rad)
    if not 0.0 < theta0 < math.pi:
        raise ValueError(f"charged_angle_rad must be in (0, pi), got {theta0!r}")
    stored = float(lk.stored_energy(theta0))
    d = 2.0 * lk.length_m

    def frame(t, theta, rate, diss) -> pd.DataFrame:
        t, theta, rate, diss = map(np.atleast_1d, (t, theta, rate, diss))
        with np.errstate(divide="ignore", invalid="ignore"):  # a massless linkage: NaN
            acc = lk.acceleration(theta, rate)
            com_ay = lk.com_acceleration(theta, rate, acc)
        data = {
            col.T: t, col.KNEE_ANGLE: theta, col.KNEE_RATE: rate, col.KNEE_ACC: acc,
            col.BODY_Y: 2.0 * lk.length_m * np.sin(theta / 2.0),
            col.COM_Y: lk.com_height(theta), col.COM_VY: lk.com_velocity(theta, rate),
            col.COM_AY: com_ay,
            col.GRF: lk.total_mass_kg * (lk.g + com_ay),
        }
        data.update(lk.energies(theta, rate, theta0, diss))
        return pd.DataFrame(data)

    moving_inertia = float(lk.inertia(theta0))
    if lk.sum_mb <= 1e-12 * lk.total_mass_kg or moving_inertia <= 0.0:
        return LinkageResult(theta0, stored, None,
                             "no take-off: all of the mass is at the foot, so the springs do no "
                             "work on the centre of mass", frame(0.0, theta0, 0.0, 0.0))
    if lk.spring_torque(theta0) - lk.gravity_torque(theta0) <= 0.0:
        return LinkageResult(theta0, stored, None,
                             "no take-off: the spring torque at the charged angle does not "
                             "overcome the weight", frame(0.0, theta0, 0.0, 0.0))

    accel, grf = lk.scalar_dynamics()
    c2 = 2.0 * float(lk.damping_per_knee)

    def rhs(t, y):
        theta, rate = float(y[0]), float(y[1])
        return (rate, accel(theta, rate), c2 * rate * rate)

    def grf_zero(t, y):
        return grf(float(y[0]), float(y[1]))

    def straight(t, y):
        return y[0] - math.pi

    def stalled(t, y):
        return y[1]

    for ev, direction in ((grf_zero, -1), (straight, 1), (stalled, -1)):
        ev.terminal, ev.direction = True, direction
    stalled.terminal = stop_at_stall

    t_eval = np.arange(0.0, t_max_s, sample_interval_s)
    sol = solve_ivp(rhs, (0.0, t_max_s), (theta0, 0.0, 0.0), method="DOP853",
                    t_eval=t_eval, events=(grf_zero, straight, stalled), dense_output=True,
                    rtol=rtol, atol=(1e-12, 1e-10, 1e-12 * max(stored, 1e-12)))
    if sol.status == -1:
        where = f"robot spec {model.source}: " if getattr(model, "source", None) else ""
        raise ModelError(f"{where}the linkage model cannot be integrated ({sol.message}): "
                         "its values are far outside what a robot has")
    hit = [i for i, te in enumerate(sol.t_events) if len(te) and (i != 2 or stop_at_stall)]
    if hit:
        i = hit[0]
        t_end, y_end = float(sol.t_events[i][0]), sol.y_events[i][0]
    else:
        t_end, y_end = float(sol.t[-1]), sol.y[:, -1]
    keep = sol.t < t_end
    ts = pd.concat([frame(sol.t[keep], *sol.y[:, keep]), frame(t_end, *y_end)],
                   ignore_index=True)
    theta_end, rate_end = float(y_end[0]), float(y_end[1])
    if not hit or hit[0] != 0:
        where = f"at knee angle {math.degrees(theta_end):.1f}° after {t_end * 1e3:.1f} ms"
        reason = {1: f"no take-off: the legs straightened (180°) first, {where}",
                  2: f"no take-off: the linkage stopped extending {where}"}.get(
            hit[0] if hit else -1, f"no take-off within {t_max_s:g} s ({where})")
        return LinkageResult(theta0, stored, None, reason, ts, sol.sol)

    last = ts.iloc[-1]
    energy = EnergyBreakdown.from_columns(last)
    takeoff = TakeoffState(
        time_s=t_end, knee_angle_rad=theta_end, knee_rate_radps=rate_end,
        com_height_m=float(last[col.COM_Y]), com_vy_mps=float(last[col.COM_VY]),
        body_height_m=float(last[col.BODY_Y]),
        classification=classify_takeoff(theta_end, lk.natural_angle_rad,
                                        tolerance=tolerance_rad),
        stored_energy_J=stored, characteristic_length_m=d, energy=energy, g=lk.g,
    )
    return LinkageResult(theta0, stored, takeoff, None, ts, sol.sol)
