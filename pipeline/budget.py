"""Why a trial falls short of the model: the loss budget.

The gap between the nominal model (the spec, started from the nominal charge) and the measured
take-off is split into named parts by re-simulating the linkage model with one difference
switched on at a time:

* **spring** — the fitted stiffness and natural angle instead of the spec's;
* **damping** — the fitted viscous loss instead of the spec's;
* **charge** — the fitted model's start angle instead of the nominal charge (the spec's
  ``charged_angle_deg`` where it gives one, else the measured charged angle, so that the part
  is only the fit's small correction of it);
* **residual** — the measured value less the model with all three switched on: what the fitted
  model does not explain (measurement error and what the model leaves out).

The three model parts are Shapley values: each is its difference averaged over the six orders
in which the three can be switched on, so the split does not depend on an order and the parts
add up exactly to the gap. Their standard deviations come from the fit's covariance of
stiffness, natural angle, damping and start angle (first-order propagation, the derivatives by
finite differences); the residual's adds the measured value's sd.

The efficiency of every model state is its vertical CoM kinetic energy at take-off over the
energy the *spec's* spring stores at that state's charge: the measured efficiency is defined so
(the true spring is what is unknown), and a softer spring then shows as the loss it is.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from .fit import FitResult
from .model.linkage import Linkage, simulate
from .robot import RobotSpec
from .summary import BudgetLine, Estimate, LossBudget

__all__ = ["FACTORS", "BUDGET_QUANTITIES", "loss_budget", "part_gradients", "budget_lines",
           "ModelState", "ModelParts", "model_parts", "nominal_state", "shapley", "NoTakeoff"]

FACTORS = ("spring", "damping", "charge")
"""The model differences the budget switches on, in the order the parts are listed."""
BUDGET_QUANTITIES = ("efficiency", "com_vertical_velocity_mps", "takeoff_knee_angle_deg")
"""The take-off values the budget splits."""
STEP_SDS = 0.5
"""Finite-difference step of each parameter for the parts' sds, in its standard deviations."""


@dataclass(frozen=True)
class ModelState:
    """The model's parameters: stiffness and damping per knee, natural and charged angle."""

    stiffness_per_knee: float
    natural_angle_rad: float
    damping_per_knee: float
    charged_angle_rad: float

    def vector(self) -> np.ndarray:
        return np.array([self.stiffness_per_knee, self.natural_angle_rad,
                         self.damping_per_knee, self.charged_angle_rad])

    @classmethod
    def of(cls, v: np.ndarray) -> "ModelState":
        return cls(*map(float, v))


class NoTakeoff(Exception):
    """A model state that does not leave the ground: its take-off values do not exist."""


def _takeoff_values(spec: RobotSpec, state: ModelState) -> np.ndarray:
    """The take-off values (:data:`BUDGET_QUANTITIES`) of the model in ``state``."""
    lk = Linkage.from_spec(spec, stiffness_per_knee=state.stiffness_per_knee,
                           natural_angle_rad=state.natural_angle_rad,
                           damping_per_knee=max(state.damping_per_knee, 0.0))
    res = simulate(lk, charged_angle_rad=state.charged_angle_rad)
    if not res.took_off:
        raise NoTakeoff(res.reason)
    to = res.takeoff
    ke = 0.5 * spec.total_mass_kg * to.com_vy_mps ** 2
    return np.array([ke / spec.elastic_energy_J(state.charged_angle_rad), to.com_vy_mps,
                     to.knee_angle_deg])


def shapley(value: Callable[[frozenset], np.ndarray], players: tuple[str, ...]
            ) -> dict[str, np.ndarray]:
    """Each player's Shapley value of ``value`` (a function of the set of players switched
    on, each value an array): its marginal contribution averaged over every order."""
    cache: dict[frozenset, np.ndarray] = {}

    def v(s: frozenset) -> np.ndarray:
        if s not in cache:
            cache[s] = value(s)
        return cache[s]

    orders = list(itertools.permutations(players))
    out = {p: 0.0 for p in players}
    for order in orders:
        on: frozenset = frozenset()
        for p in order:
            out[p] = out[p] + (v(on | {p}) - v(on)) / len(orders)
            on = on | {p}
    return out


@dataclass(frozen=True)
class ModelParts:
    """The model's take-off values (:data:`BUDGET_QUANTITIES`, arrays in that order) at the
    start state and with every factor switched on, and each factor's Shapley part."""

    start: np.ndarray
    end: np.ndarray
    parts: dict[str, np.ndarray]


SWITCHED = {"spring": [0, 1], "damping": [2], "charge": [3]}
"""Which of a :class:`ModelState`'s parameters each factor switches."""


def model_parts(spec: RobotSpec, start: ModelState, end: ModelState) -> ModelParts:
    """The Shapley parts of the change from the model in ``start`` to the model in ``end``.

    Raises :class:`NoTakeoff` if a model on the way does not leave the ground."""
    a, b = start.vector(), end.vector()

    def value(on: frozenset) -> np.ndarray:
        v = a.copy()
        for name in on:
            v[SWITCHED[name]] = b[SWITCHED[name]]
        return _takeoff_values(spec, ModelState.of(v))

    return ModelParts(value(frozenset()), value(frozenset(FACTORS)), shapley(value, FACTORS))


def loss_budget(spec: RobotSpec, fitted: FitResult, measured: Mapping[str, tuple[float, float]],
                *, measured_charge_rad: float, measured_charge_sd_rad: float = 0.0
                ) -> LossBudget | str:
    """The loss budget of a trial, or why there is none (a string).

    ``measured`` maps each of :data:`BUDGET_QUANTITIES` to its measured ``(value, sd)``;
    ``measured_charge_rad`` is the measured charged angle (the nominal charge where the spec
    gives none) and ``measured_charge_sd_rad`` its sd: the fitted start angle is not known
    better than that (the fit's own sd leaves out the markers' systematic error).
    """
    cov = fitted.covariance
    if cov is None or not np.all(np.isfinite(cov)):
        return "the fit gives no covariance of its parameters"
    cov = cov.copy()
    if measured_charge_sd_rad ** 2 > cov[3, 3]:
        scale = measured_charge_sd_rad / math.sqrt(cov[3, 3]) if cov[3, 3] > 0 else 0.0
        cov[3, :] *= scale      # its correlations kept
        cov[:, 3] *= scale
        cov[3, 3] = measured_charge_sd_rad ** 2
    given = spec.charged_angle_rad is not None
    start = nominal_state(spec, spec.charged_angle_rad if given else measured_charge_rad)
    end = ModelState(fitted.stiffness_per_knee.value, fitted.natural_angle.value,
                     fitted.damping_per_knee.value, fitted.charged_angle_rad)
    try:
        at = model_parts(spec, start, end)
        grads = part_gradients(lambda v: model_parts(spec, start, ModelState.of(v)),
                               end.vector(), at, cov)
    except NoTakeoff as exc:
        return f"a model between the spec and the fit does not take off ({exc})"
    return LossBudget(lines=budget_lines(measured, at, grads, cov), nominal_charge_given=given)


def part_gradients(parts_at: Callable[[np.ndarray], ModelParts], end: np.ndarray,
                   at: ModelParts, cov: np.ndarray) -> dict[str, np.ndarray]:
    """Each part's (and the fully switched model's, ``"end"``) gradient in the fitted
    parameters ``end`` (forward differences of :data:`STEP_SDS` of each one's sd in ``cov``;
    the damping only upwards from 0), for the first-order propagation of the fit's
    covariance: ``parts_at(v)`` are the parts with the fit at ``v``. Raises what it does."""
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    grads = {name: np.zeros((len(at.end), len(end))) for name in (*FACTORS, "end")}
    for i in range(len(end)):
        if sd[i] <= 0:
            continue
        step = np.zeros(len(end))
        step[i] = STEP_SDS * sd[i]
        moved = parts_at(end + step)
        grads["end"][:, i] = (moved.end - at.end) / step[i]
        for name in FACTORS:
            grads[name][:, i] = (moved.parts[name] - at.parts[name]) / step[i]
    return grads


def budget_lines(measured: Mapping[str, tuple[float, float]], at: ModelParts,
                 grads: dict[str, np.ndarray], cov: np.ndarray) -> dict[str, BudgetLine]:
    """The budget's lines, one per value of ``measured`` (its ``(value, sd)``, in the order
    of the parts' arrays): the nominal model's value, each part with its sd, and the residual
    (measured less the fully switched model, with both sds)."""
    lines = {}
    for q, name in enumerate(measured):
        value, value_sd = measured[name]
        model_sd = {f: math.sqrt(max(float(grads[f][q] @ cov @ grads[f][q]), 0.0))
                    for f in (*FACTORS, "end")}
        out = {f: Estimate(float(at.parts[f][q]), model_sd[f]) for f in FACTORS}
        out["residual"] = Estimate(float(value - at.end[q]), math.hypot(value_sd, model_sd["end"]))
        lines[name] = BudgetLine(nominal=float(at.start[q]), measured=float(value), parts=out)
    return lines


def nominal_state(spec: RobotSpec, charged_angle_rad: float) -> ModelState:
    """The spec's spring and damping, from ``charged_angle_rad``."""
    return ModelState(spec.stiffness_per_knee_Nm_per_rad, spec.natural_angle_rad,
                      spec.damping_per_knee_Nms_per_rad, charged_angle_rad)
