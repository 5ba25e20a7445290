"""Design studies: where to put the mass, and how much a stronger spring helps.

Each preset computes the table behind one of the paper's design figures with the batched
simulator (:func:`pipeline.model.batched.simulate_batch`) or the closed-form models:

``prismatic``  the prismatic jumper's CoM velocity, acceleration and ground reaction against
               time for body-mass fractions 1 and 0.1 at α = 10
``baton``      the baton's angle and ground-reaction components for k_r/mgd = 4.5, 5.5, 10
``payload``    efficiency, h/d and the energy split against body-mass fraction: the robot
               with a payload shared between body and foot, and massless legs with the same
               total mass at body and foot, or at body and knees
``force``      efficiency against force-to-weight ratio for the robot's mass distribution, its
               knee mass moved to the body or the foot, and the bounds (all mass at the body,
               all at the foot)
``height``     h/d against force-to-weight ratio with the ideal- and linear-spring bounds, and
               the robot with its inertia removed (all mass at the body)

and :func:`what_if` answers "what if" for a robot: a part's mass moved elsewhere (``knees:body``)
and the springs scaled. Every function returns a :class:`pandas.DataFrame` with unit-suffixed
columns; the figures are in :mod:`pipeline.report.sweep`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np
import pandas as pd

from . import columns as col
from .model import baton as baton_model, prismatic as prismatic_model
from .model.batched import simulate_batch, stack_linkages
from .model.bounds import (force_to_weight_ratio, ideal_spring_height, linear_spring_height,
                           stiffness_for_force_to_weight)
from .robot import MASS_KEYS, Masses, Payload, RobotSpec

__all__ = ["PRESETS", "MOVABLE", "prismatic", "baton", "payload", "force", "height",
           "what_if", "designs_table", "parse_move", "move_mass"]

DEFAULT_CHARGED_DEG = 25.0
MOVABLE = MASS_KEYS + ("links",)
"""Parts whose mass ``what_if`` can move: the spec's mass-budget entries, ``links`` for all
four links."""


def designs_table(designs: Sequence[RobotSpec], charged_angle_rad, **columns) -> pd.DataFrame:
    """Simulate the designs at once; the take-off table with ``columns`` in front."""
    result = simulate_batch(stack_linkages(designs), charged_angle_rad)
    table = result.frame()
    front = pd.DataFrame({
        **columns,
        "body_mass_fraction": [d.body_mass_fraction for d in designs],
        "total_mass_kg": [d.total_mass_kg for d in designs],
        "stiffness_per_knee_Nm_per_rad": [d.stiffness_per_knee_Nm_per_rad for d in designs],
        "force_to_weight": [force_to_weight_ratio(d, float(a)) for d, a in
                            zip(designs, np.broadcast_to(charged_angle_rad, len(designs)))],
    })
    return pd.concat([front, table], axis=1)


def _massless_legs(spec: RobotSpec, total_kg: float, body_fraction: float, other: str
                   ) -> RobotSpec:
    """All ``total_kg`` at the body and ``other`` ("foot" or "knees"); links without mass."""
    masses = dict.fromkeys(MASS_KEYS, 0.0)
    masses["body"] = body_fraction * total_kg
    masses[other] = (1.0 - body_fraction) * total_kg
    return spec.replace(masses_kg=Masses(**masses), payload_kg=Payload())


# ------------------------------------------------------------------------------------------
# presets
# ------------------------------------------------------------------------------------------
def prismatic(*, force_to_weight: float = 10.0, fractions: Sequence[float] = (1.0, 0.1),
              total_mass_kg: float = 1.0, natural_length_m: float = 0.3,
              samples: int = 400) -> pd.DataFrame:
    """Time series of the prismatic jumper (closed forms checked by integration) for each
    body-mass fraction: CoM velocity and acceleration, ground reaction, spring extension."""
    frames = []
    for f in fractions:
        p = prismatic_model.Prismatic.from_ratios(force_to_weight=force_to_weight,
                                                  body_mass_fraction=f,
                                                  total_mass_kg=total_mass_kg,
                                                  natural_length_m=natural_length_m)
        to, ts = prismatic_model.simulate(p, n_samples=samples)
        frames.append(pd.DataFrame({
            "body_mass_fraction": f, "force_to_weight": force_to_weight,
            col.T: ts[col.T], "com_vy_mps": ts[col.COM_VY],
            "com_ay_g": ts[col.COM_AY] / p.g,
            "grf_weights": ts[col.GRF] / (p.total_kg * p.g),
            "spring_extension_per_length": ts[col.BODY_Y] / natural_length_m,
            "takeoff_time_s": to.time_s if to else math.nan,
            "efficiency": to.efficiency if to else 0.0,
            "classification": to.classification if to else "",
        }))
    return pd.concat(frames, ignore_index=True)


def baton(*, stiffnesses: Sequence[float] = (4.5, 5.5, 10.0), natural_angle_deg: float = 30.0,
          samples: int = 400) -> pd.DataFrame:
    """Time series of the baton for each normalised stiffness k_r/mgd: angle, rate and the
    three components of the ground reaction (spring, gravity, centripetal)."""
    frames = []
    for k in stiffnesses:
        b = baton_model.Baton.from_normalised(k, math.radians(natural_angle_deg))
        to, ts = baton_model.simulate(b, n_samples=samples)
        th, w = ts[col.KNEE_ANGLE].to_numpy(), ts[col.KNEE_RATE].to_numpy()
        weight = b.mass_kg * b.g
        frames.append(pd.DataFrame({
            "normalised_stiffness": k, "natural_angle_deg": natural_angle_deg,
            col.T: ts[col.T], "angle_deg": np.degrees(th), "rate_radps": w,
            "grf_spring_weights": b.stiffness_Nm_per_rad * (b.natural_angle_rad - th)
            / b.length_m * np.cos(th) / weight,
            "grf_gravity_weights": np.sin(th) ** 2,
            "grf_centripetal_weights": -b.mass_kg * b.length_m * w * w * np.sin(th) / weight,
            "grf_weights": ts[col.GRF] / weight,
            "takeoff_time_s": to.time_s if to else math.nan,
            "takeoff_angle_deg": math.degrees(to.angle_rad) if to else math.nan,
            "classification": to.classification if to else "no take-off",
        }))
    return pd.concat(frames, ignore_index=True)


def payload(spec: RobotSpec, *, payload_kg: float = 0.2,
            charged_angle_rad: float = math.radians(DEFAULT_CHARGED_DEG),
            points: int = 41) -> pd.DataFrame:
    """Efficiency, h/d and energy split against body-mass fraction for three models:
    ``payload`` (the spec with ``payload_kg`` shared between body and foot), ``body-foot`` and
    ``body-knees`` (massless legs, the same total mass at the body and the foot or knees)."""
    share = np.linspace(0.0, 1.0, points)
    base = spec.payload_kg
    designs = [spec.replace(payload_kg=Payload(body=base.body + s * payload_kg, knees=base.knees,
                                               foot=base.foot + (1 - s) * payload_kg))
               for s in share]
    total = designs[0].total_mass_kg
    fractions = np.linspace(0.0, 1.0, points)
    tables = [designs_table(designs, charged_angle_rad, model="payload",
                            payload_at_body=share)]
    for other in ("foot", "knees"):
        ds = [_massless_legs(spec, total, f, other) for f in fractions]
        tables.append(designs_table(ds, charged_angle_rad, model=f"body-{other}",
                                    payload_at_body=np.nan))
    return pd.concat(tables, ignore_index=True)


def move_mass(spec: RobotSpec, source: str, target: str, fraction: float) -> RobotSpec:
    """The spec with ``fraction`` of ``source``'s mass moved to ``target`` (parts of
    :data:`MOVABLE`; ``links`` is all four links, shared equally when it is the target)."""
    m = dataclasses.asdict(spec.masses_kg)
    parts = ("upper_links", "lower_links") if source == "links" else (source,)
    moved = sum(fraction * m[p] for p in parts)
    for p in parts:
        m[p] -= fraction * m[p]
    targets = ("upper_links", "lower_links") if target == "links" else (target,)
    for p in targets:
        m[p] += moved / len(targets)
    return spec.replace(masses_kg=Masses(**m))


def force(spec: RobotSpec, *, charged_angle_rad: float = math.radians(DEFAULT_CHARGED_DEG),
          alphas: np.ndarray | None = None) -> pd.DataFrame:
    """Efficiency against force-to-weight ratio α (the springs' stiffness set for each α at
    the charged angle) for the spec's mass distribution, its knee mass moved to the body or
    to the foot, all the mass at the body and all at the foot."""
    alphas = np.geomspace(1.05, 100.0, 60) if alphas is None else np.asarray(alphas, float)
    total = spec.total_mass_kg
    variants = {
        "as built": spec,
        "knees moved to the body": move_mass(spec, "knees", "body", 1.0),
        "knees moved to the foot": move_mass(spec, "knees", "foot", 1.0),
        "all mass at the body": _massless_legs(spec, total, 1.0, "foot"),
        "all mass at the foot": _massless_legs(spec, total, 0.0, "foot"),
    }
    tables = []
    for name, variant in variants.items():
        k = stiffness_for_force_to_weight(variant, alphas, charged_angle_rad)
        ds = [variant.replace(stiffness_per_knee_Nm_per_rad=float(x)) for x in k]
        tables.append(designs_table(ds, charged_angle_rad, model=name, alpha=alphas))
    table = pd.concat(tables, ignore_index=True)
    table.attrs["current_alpha"] = force_to_weight_ratio(spec, charged_angle_rad)
    return table


def height(spec: RobotSpec, *, charged_angle_rad: float = math.radians(DEFAULT_CHARGED_DEG),
           alphas: np.ndarray | None = None) -> pd.DataFrame:
    """Normalised jump height against α for the spec's mass distribution and with its inertia
    removed (all mass at the body), beside the ideal-spring (h/d = α) and linear-spring
    ((α − 1)/2) bounds."""
    table = force(spec, charged_angle_rad=charged_angle_rad, alphas=alphas)
    table = table[table["model"].isin(["as built", "all mass at the body"])].copy()
    table["model"] = table["model"].replace({"all mass at the body": "inertia removed"})
    table["ideal_spring_h_per_d"] = ideal_spring_height(table["alpha"])
    table["linear_spring_h_per_d"] = linear_spring_height(table["alpha"])
    table = table.reset_index(drop=True)
    table.attrs["current_alpha"] = force_to_weight_ratio(spec, charged_angle_rad)
    return table


PRESETS = ("prismatic", "baton", "payload", "force", "height")


# ------------------------------------------------------------------------------------------
# what if
# ------------------------------------------------------------------------------------------
def parse_move(text: str) -> tuple[str, str]:
    """``"knees:body"`` → ``("knees", "body")``, checked against :data:`MOVABLE`."""
    source, sep, target = text.partition(":")
    if not sep or source not in MOVABLE or target not in MOVABLE or source == target:
        raise ValueError(f"--move wants SOURCE:TARGET with two different parts of "
                         f"{', '.join(MOVABLE)}, got {text!r}")
    return source, target


def what_if(spec: RobotSpec, *, moves: Sequence[tuple[str, str]] = (),
            stiffness_factors: Sequence[float] = (1.0,),
            charged_angle_rad: float = math.radians(DEFAULT_CHARGED_DEG),
            points: int = 11) -> pd.DataFrame:
    """The spec with a share (0 … 100 %) of each ``moves`` source's mass moved to its target,
    for each spring-stiffness factor: the take-off table, one row per combination."""
    shares = np.linspace(0.0, 1.0, points) if moves else np.zeros(1)
    designs, share_col, factor_col = [], [], []
    for factor in stiffness_factors:
        for s in shares:
            d = spec
            for source, target in moves:
                d = move_mass(d, source, target, float(s))
            designs.append(d.replace(
                stiffness_per_knee_Nm_per_rad=spec.stiffness_per_knee_Nm_per_rad * factor))
            share_col.append(s)
            factor_col.append(factor)
    label = ", ".join(f"{a}→{b}" for a, b in moves) or "none"
    return designs_table(designs, charged_angle_rad, moved=label,
                         share_moved=np.array(share_col), stiffness_factor=np.array(factor_col))
