"""Many linkage designs integrated at once (vectorised over the batch) for design sweeps.

:func:`simulate_batch` integrates the acceleration phase of :mod:`.linkage` for a batch of
designs — a :class:`~.linkage.Linkage` whose fields are arrays — with the Dormand–Prince 5(4)
Runge–Kutta pair, every design with its own step size under its own error control (designs
whose legs carry no mass have an inertia that vanishes at the straight pose, where steps must
shrink a thousandfold). The equation of motion, ground reaction and energies are the linkage
model's own (its array methods), so the physics is written once. The take-off (the first zero
of the ground reaction force) is found inside the step where the force changes sign by regula
falsi (Illinois) on partial steps; the legs straightening (θ = π) or the knee stalling
(θ̇ = 0) first is "no take-off", as in :func:`.linkage.simulate`. Designs that have finished
drop out of the arrays, so the cost follows the designs still moving.

At the default ``rtol=1e-8`` the take-off velocity and efficiency agree with the scipy model
(DOP853, rtol 1e-10) to 1e-4 relative over random designs with and without leg mass
(``tests/test_batched.py``); ``benchmarks/sweep.py`` prints the largest difference over its
10,000 designs (2.5e-8 in velocity, 4.9e-8 in efficiency when measured).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd

from .. import columns as col
from ..robot import RobotSpec
from .linkage import Linkage
from .takeoff import DEFAULT_TOLERANCE_RAD, classify_takeoff

__all__ = ["BatchResult", "simulate_batch", "stack_linkages", "NO_TAKEOFF_REASONS"]

NO_TAKEOFF_REASONS = {
    0: "",
    1: "no take-off: all of the mass is at the foot",
    2: "no take-off: the spring torque at the charged angle does not overcome the weight",
    3: "no take-off: the legs straightened (180°) first",
    4: "no take-off: the linkage stopped extending",
    5: "no take-off within the time limit",
}
"""Codes of :attr:`BatchResult.reason_code`."""

_FIELDS = [f.name for f in dataclasses.fields(Linkage)]


def stack_linkages(designs: Sequence[Linkage | RobotSpec]) -> Linkage:
    """One batch :class:`Linkage` (array fields) from scalar linkages or robot specs."""
    lks = [Linkage.from_spec(d) if isinstance(d, RobotSpec) else d for d in designs]
    return Linkage(**{f: np.array([float(getattr(lk, f)) for lk in lks]) for f in _FIELDS})


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Take-off of every design (arrays of the batch's shape, flattened to 1-D).

    Designs that never take off have ``took_off`` False, a ``reason_code`` (see
    :data:`NO_TAKEOFF_REASONS`) and NaN take-off values; their ``efficiency`` and
    ``normalised_jump_height`` are 0 (nothing is launched).
    """

    charged_angle_rad: np.ndarray
    stored_energy_J: np.ndarray
    took_off: np.ndarray
    reason_code: np.ndarray
    time_s: np.ndarray
    knee_angle_rad: np.ndarray
    knee_rate_radps: np.ndarray
    com_vy_mps: np.ndarray
    efficiency: np.ndarray
    jump_height_m: np.ndarray
    normalised_jump_height: np.ndarray
    energy_fractions: dict[str, np.ndarray]   # keyed by the ``columns`` energy names
    classification: np.ndarray               # "premature", "idealised", "delayed" or ""

    def __len__(self) -> int:
        return len(self.took_off)

    def frame(self) -> pd.DataFrame:
        """The results as a table with unit-suffixed columns."""
        data = {
            "took_off": self.took_off,
            "reason": [NO_TAKEOFF_REASONS[int(c)] for c in self.reason_code],
            "charged_angle_deg": np.degrees(self.charged_angle_rad),
            "stored_energy_J": self.stored_energy_J,
            "takeoff_time_s": self.time_s,
            "takeoff_knee_angle_deg": np.degrees(self.knee_angle_rad),
            "takeoff_knee_rate_radps": self.knee_rate_radps,
            "com_vertical_velocity_mps": self.com_vy_mps,
            "efficiency": self.efficiency,
            "jump_height_m": self.jump_height_m,
            "normalised_jump_height": self.normalised_jump_height,
            "classification": self.classification,
        }
        data.update({f"fraction_{k.removesuffix('_J')}": v
                     for k, v in self.energy_fractions.items()})
        return pd.DataFrame(data)


def _subset(lk: Linkage, idx: np.ndarray) -> Linkage:
    return Linkage(**{f: getattr(lk, f)[idx] for f in _FIELDS})


# Dormand–Prince 5(4): nodes, stages, 5th-order weights and error weights (5th − 4th)
_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
_E = (71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)


def _step(lk: Linkage, theta, rate, diss, h, scale=None):
    """One Dormand–Prince step of size ``h`` (per design): the 5th-order state, and with
    ``scale`` (the error tolerance per component) the error norm."""
    c2 = 2.0 * lk.damping_per_knee
    y = (theta, rate, diss)
    ks = []
    for i in range(7):
        if i == 0:
            yi = y
        else:
            yi = tuple(y[j] + h * sum(a * k[j] for a, k in zip(_A[i], ks) if a)
                       for j in range(3))
        if i == 6:
            new = yi          # the 5th-order solution (the last row of A is its weights)
            if scale is None:
                return new
        ks.append((yi[1], lk.acceleration(yi[0], yi[1]), c2 * yi[1] * yi[1]))
    err = np.zeros_like(theta)
    for j in range(3):
        e = h * sum(w * k[j] for w, k in zip(_E, ks) if w)
        err = np.maximum(err, np.abs(e) / scale[j](y[j], new[j]))
    return new, err


def _refine(lk: Linkage, theta, rate, diss, h, g0, g1, iterations: int = 40):
    """The partial step ``s`` in (0, h] where the ground reaction after a step of ``s``
    vanishes (Illinois regula falsi, vectorised); returns ``s`` and the state there."""
    a, b = np.zeros_like(h), h.copy()
    fa, fb = g0.copy(), g1.copy()
    side = np.zeros(h.shape, dtype=int)
    for _ in range(iterations):
        s = (a * fb - b * fa) / (fb - fa)
        s = np.where(np.isfinite(s) & (s > a) & (s < b), s, 0.5 * (a + b))
        th, w, _ = _step(lk, theta, rate, diss, s)
        fs = lk.ground_reaction(th, w)
        right = fs * fb > 0          # the root is in [a, s]
        b = np.where(right, s, b)
        a = np.where(right, a, s)
        fa_new = np.where(right, fa * np.where(side == -1, 0.5, 1.0), fs)
        fb_new = np.where(right, fs, fb * np.where(side == 1, 0.5, 1.0))
        side = np.where(right, -1, 1)
        fa, fb = fa_new, fb_new
        if np.all(b - a <= 1e-13 * h):
            break
    s = np.where(np.abs(fa) < np.abs(fb), a, b)
    return (s, *_step(lk, theta, rate, diss, s))


def simulate_batch(linkage: Linkage, charged_angle_rad, *, rtol: float = 1e-8,
                   t_max_s: float = 2.0, tolerance_rad: float = DEFAULT_TOLERANCE_RAD
                   ) -> BatchResult:
    """Integrate every design of ``linkage`` (array fields) from rest at its charged angle
    (scalar or array, broadcast) to take-off; see the module notes."""
    arrays = np.broadcast_arrays(*[np.asarray(getattr(linkage, f), dtype=float)
                                   for f in _FIELDS],
                                 np.asarray(charged_angle_rad, dtype=float))
    arrays = [np.ascontiguousarray(a).ravel() for a in arrays]
    lk = Linkage(**dict(zip(_FIELDS, arrays[:-1])))
    theta0 = arrays[-1]
    if np.any((theta0 <= 0) | (theta0 >= math.pi)):
        raise ValueError("charged angles must be in (0, pi)")
    n = len(theta0)
    stored = lk.stored_energy(theta0)
    code = np.zeros(n, dtype=int)
    out_t, out_th, out_w, out_d = (np.full(n, np.nan) for _ in range(4))

    inertia = lk.inertia(theta0)
    foot_only = (lk.sum_mb <= 1e-12 * lk.total_mass_kg) | (inertia <= 0)
    code[foot_only] = 1
    weak = ~foot_only & (lk.spring_torque(theta0) - lk.gravity_torque(theta0) <= 0)
    code[weak] = 2
    idx = np.flatnonzero(code == 0)
    sub = _subset(lk, idx)
    th, w, d = theta0[idx].copy(), np.zeros(len(idx)), np.zeros(len(idx))
    t = np.zeros(len(idx))
    g = sub.ground_reaction(th, w)
    # the first step: a small part of the spring's time scale √(M/2k)
    h = 1e-3 * np.sqrt(inertia[idx] / (2.0 * sub.stiffness_per_knee))
    energy_scale = np.maximum(stored[idx], 1e-300)

    def tolerances(e_scale):
        return (lambda a, b: 1e-12 + rtol * np.maximum(np.abs(a), np.abs(b)),
                lambda a, b: 1e-9 + rtol * np.maximum(np.abs(a), np.abs(b)),
                lambda a, b: 1e-12 * e_scale + rtol * np.maximum(np.abs(a), np.abs(b)))

    for _ in range(1_000_000):
        if not len(idx):
            break
        (th1, w1, d1), err = _step(sub, th, w, d, h, tolerances(energy_scale))
        accept = err <= 1.0
        # the step controller (safety 0.9, growth between 0.2 and 5)
        with np.errstate(divide="ignore", invalid="ignore"):
            factor = np.clip(0.9 * np.where(err > 0, err, 1e-10) ** -0.2, 0.2, 5.0)
        factor = np.where(np.isfinite(factor), factor, 0.2)
        g1 = np.where(accept, sub.ground_reaction(th1, w1), g)
        crossed = accept & (g1 <= 0)
        finished = accept & (crossed | (th1 >= math.pi) | (w1 <= 0) | (t + h > t_max_s))
        if finished.any():
            fin = np.flatnonzero(finished)
            final = [th1[fin], w1[fin], d1[fin], t[fin] + h[fin]]
            reason = np.where(th1[fin] >= math.pi, 3, np.where(w1[fin] <= 0, 4, 5))
            cr = np.flatnonzero(crossed[fin])
            if len(cr):
                k = fin[cr]
                s, ths, ws, ds = _refine(_subset(sub, k), th[k], w[k], d[k], h[k], g[k], g1[k])
                first = (ths < math.pi) & (ws > 0)   # the force vanished before the rest
                for arr, val in zip(final, (ths, ws, ds, t[k] + s)):
                    arr[cr] = np.where(first, val, arr[cr])
                reason[cr] = np.where(first, 0, reason[cr])
            where = idx[fin]
            code[where] = reason
            out_th[where], out_w[where], out_d[where], out_t[where] = final
        keep = np.flatnonzero(~finished)
        th = np.where(accept, th1, th)[keep]
        w = np.where(accept, w1, w)[keep]
        d = np.where(accept, d1, d)[keep]
        g = g1[keep]
        t = np.where(accept, t + h, t)[keep]
        h = (h * factor)[keep]
        energy_scale = energy_scale[keep]
        if len(keep) < len(idx):
            idx = idx[keep]
            sub = _subset(sub, keep)

    ok = code == 0
    vy = np.where(ok, lk.com_velocity(out_th, out_w), np.nan)
    energies = lk.energies(out_th, out_w, theta0, out_d)
    fractions = {k: np.where(ok, energies[k] / stored, np.nan) for k in col.ENERGY_COLUMNS}
    efficiency = np.where(ok, fractions[col.KE_Y_COM], 0.0)
    height = np.where(ok, vy * vy / (2.0 * lk.g), 0.0)
    classification = np.array(
        [classify_takeoff(a, b, tolerance=tolerance_rad) if o else ""
         for a, b, o in zip(out_th, lk.natural_angle_rad, ok)], dtype=object)
    return BatchResult(
        charged_angle_rad=theta0, stored_energy_J=stored, took_off=ok, reason_code=code,
        time_s=np.where(ok, out_t, np.nan), knee_angle_rad=np.where(ok, out_th, np.nan),
        knee_rate_radps=np.where(ok, out_w, np.nan), com_vy_mps=vy, efficiency=efficiency,
        jump_height_m=height, normalised_jump_height=height / (2.0 * lk.length_m),
        energy_fractions=fractions, classification=classification)
