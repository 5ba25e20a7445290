"""Robots of two masses: a body B and a foot F joined by a spring, one coordinate between
them (the stroke ``q``: a prismatic hopper's spring length, a baton's rod angle).

:class:`PairModel` integrates any such robot the same way, given its kind's dynamics
(:meth:`~PairModel.acceleration` with the foot on the ground, the vertical ground reaction
:meth:`~PairModel.grf_N`, B's place relative to F, :meth:`~PairModel.relative`, and the
stroke's acceleration in flight): the stance from rest at the charged stroke to the instant the
ground reaction reaches zero (:meth:`~PairModel.stance`), the flight's stroke about the freely
falling CoM (:meth:`~PairModel.flight`), and the foot's rise after the take-off
(:meth:`~PairModel.foot_rise`: the shape the measured lift-off is fitted with). Positions are
in the robot's frame: ``x`` across its axis, ``y`` along it (up), the foot standing at 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

from .. import columns as col
from .takeoff import classify_takeoff

__all__ = ["PairModel", "PairStance", "PairTakeoff"]


@dataclass(frozen=True)
class PairTakeoff:
    """Where a :class:`PairModel` leaves the ground: the time after the release (s), the
    stroke and its rate (in the stroke's unit), the CoM's velocity along and across the robot's
    axis (m/s) and its rise from the charged pose (m), the efficiency (the CoM's kinetic energy
    along the axis over the stored energy), the class, and the stored energy in parts:
    ``gpe`` (the CoM's rise), ``ke_y_com`` (the efficiency), ``ke_x_com``, ``epe_residual``
    (the spring's), ``ke_relative`` (the masses' motion about the CoM) and ``dissipated`` (by
    the damping)."""

    time_s: float
    stroke: float
    rate: float
    com_vy_mps: float
    com_vx_mps: float
    com_rise_m: float
    efficiency: float
    classification: str
    energy_fractions: dict = field(default_factory=dict)


@dataclass(frozen=True)
class PairStance:
    """The stance from the release: the stroke and its rate at any time after it
    (``solution(tau) -> (stroke, rate)``, held where it ends), the take-off (``None``: the
    foot never lifts, ``reason`` says why), a time series from the release to the end
    (``t_s`` after the release, the stroke's column and its rate's, ``com_vy_mps``) and the
    stored energy (J)."""

    solution: Callable
    end_s: float
    takeoff: PairTakeoff | None
    reason: str | None = None
    timeseries: pd.DataFrame | None = field(default=None, repr=False)
    stored_energy_J: float = math.nan

    @property
    def took_off(self) -> bool:
        return self.takeoff is not None


class PairModel:
    """The dynamics every robot of two masses shares. A subclass is a frozen dataclass with
    ``body_kg``, ``foot_kg`` and ``g`` (gravity along its axis) that defines its kind's
    :attr:`columns` and :meth:`acceleration`, :meth:`grf_N`, :meth:`relative`,
    :meth:`relative_rate`, :meth:`spring_energy_J`, :meth:`flight_acceleration`,
    :attr:`natural`, :attr:`tolerance`, :attr:`damped` and the fitted parameters
    (:attr:`FITTED`, :meth:`fit_vector`, :meth:`with_fit`, :meth:`fit_scale`,
    :meth:`fit_bounds`)."""

    columns: tuple[str, str] = ("stroke", "stroke_rate")
    FITTED: tuple[str, ...] = ()

    @property
    def total_kg(self) -> float:
        return self.body_kg + self.foot_kg

    @property
    def body_fraction(self) -> float:
        return self.body_kg / self.total_kg

    def stored_energy_J(self, charged: float) -> float:
        return self.spring_energy_J(charged)

    # -- the stance -------------------------------------------------------------------------
    def stance(self, charged: float, *, t_max_s: float = 1.0, rtol: float = 1e-10
               ) -> PairStance:
        """Integrate the stance from rest at the stroke ``charged`` to the take-off (or
        ``t_max_s``, or where the stroke stalls and turns back)."""
        q0 = float(charged)
        if self.grf_N(q0, 0.0) <= 0.0:
            raise ValueError("the robot is off the ground when charged")
        stroke_col, rate_col = self.columns
        if self.acceleration(q0, 0.0) <= 0.0:          # it stays where the latch held it
            def held(tau):
                tau = np.asarray(tau, float)
                return np.full(tau.shape, q0), np.zeros(tau.shape)
            series = pd.DataFrame({col.T: [0.0], stroke_col: [q0], rate_col: [0.0],
                                   col.COM_VY: [0.0]})
            return PairStance(held, 0.0, None, "no take-off: the charged spring cannot lift "
                              "the body (its push is below the body's weight)", series,
                              self.stored_energy_J(q0))

        def rhs(_, y):
            return (y[1], self.acceleration(y[0], y[1]))

        def lift(_, y):
            return self.grf_N(y[0], y[1])

        def stall(t, y):
            return y[1] if t > 0 else 1.0

        lift.terminal, lift.direction = True, -1
        stall.terminal, stall.direction = True, -1
        sol = solve_ivp(rhs, (0.0, t_max_s), (q0, 0.0), method="DOP853", events=(lift, stall),
                        dense_output=True, rtol=rtol, atol=(1e-12, 1e-10))
        end = float(sol.t[-1])
        dense = sol.sol

        def solution(tau):
            return dense(np.clip(np.asarray(tau, float), 0.0, end))

        t = np.linspace(0.0, end, 400)
        q, rate = solution(t)
        vy = self.body_fraction * self.relative_rate(q, rate)[1]
        series = pd.DataFrame({col.T: t, stroke_col: q, rate_col: rate, col.COM_VY: vy})
        energy = self.stored_energy_J(q0)
        if not len(sol.t_events[0]):
            stalled = len(sol.t_events[1]) > 0
            reason = ("no take-off: the spring stalls and the robot falls back before the "
                      "foot lifts" if stalled else
                      f"no take-off: the foot does not lift within {t_max_s:g} s (the "
                      "charged spring cannot lift the robot)")
            return PairStance(solution, end, None, reason, series, energy)
        q_to, rate_to = (float(v) for v in sol.y_events[0][0])
        return PairStance(solution, end, self._takeoff(end, q_to, rate_to, q0), None, series,
                          energy)

    def _takeoff(self, t: float, q: float, rate: float, charged: float) -> PairTakeoff:
        fb, mt = self.body_fraction, self.total_kg
        vx, vy = (fb * v for v in self.relative_rate(q, rate))
        rise = fb * (self.relative(q)[1] - self.relative(charged)[1])
        energy = self.stored_energy_J(charged)
        vbx, vby = self.relative_rate(q, rate)
        parts = {"gpe": mt * self.g * rise, "ke_y_com": 0.5 * mt * vy**2,
                 "ke_x_com": 0.5 * mt * vx**2, "epe_residual": self.spring_energy_J(q),
                 "ke_relative": 0.5 * self.body_kg * (vbx**2 + vby**2)
                 - 0.5 * mt * (vx**2 + vy**2)}
        parts["dissipated"] = max(energy - sum(parts.values()), 0.0) if self.damped else 0.0
        return PairTakeoff(t, q, rate, float(vy), float(vx), float(rise),
                           float(0.5 * mt * vy**2 / energy),
                           classify_takeoff(q, self.natural, tolerance=self.tolerance),
                           {k: float(v / energy) for k, v in parts.items()})

    # -- the flight -------------------------------------------------------------------------
    def flight(self, stroke: float, rate: float, t_end_s: float) -> Callable:
        """The stroke and its rate in flight ``tau`` s after a take-off at ``(stroke,
        rate)``: a function ``tau -> (stroke, rate)``."""
        sol = solve_ivp(lambda _, y: (y[1], self.flight_acceleration(y[0], y[1])),
                        (0.0, max(t_end_s, 1e-6)), (stroke, rate), method="DOP853",
                        dense_output=True, rtol=1e-10, atol=(1e-12, 1e-10))
        end = float(sol.t[-1])
        return lambda tau: sol.sol(np.clip(np.asarray(tau, float), 0.0, end))

    def foot_rise(self, takeoff: PairTakeoff, duration_s: float
                  ) -> Callable[[np.ndarray], np.ndarray]:
        """The foot's height along the axis ``tau`` s after the take-off (0 for τ ≤ 0): the
        CoM's fall less B's share of the stroke's geometry about it."""
        fb = self.body_fraction
        swing = self.flight(takeoff.stroke, takeoff.rate, duration_s)
        y0 = self.relative(takeoff.stroke)[1]

        def rise(tau: np.ndarray) -> np.ndarray:
            tau = np.asarray(tau, float)
            out = np.zeros(tau.shape)
            up = tau > 0
            if up.any():
                q, _ = swing(np.minimum(tau[up], duration_s))
                t = tau[up]
                out[up] = fb * (y0 - self.relative(q)[1]) + takeoff.com_vy_mps * t \
                    - 0.5 * self.g * t * t
            return out
        return rise

    def fitted(self, values: np.ndarray) -> "PairModel":
        """This model with its :attr:`FITTED` parameters set to ``values``."""
        return replace(self, **dict(zip(self.FITTED, (float(v) for v in values))))

    def fit_vector(self) -> np.ndarray:
        return np.array([getattr(self, name) for name in self.FITTED], float)
