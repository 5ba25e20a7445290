"""Charging force, force-to-weight ratio and the ideal normalised-height bounds.

Quasi-static charging of the linkage by a force F pulling B towards F: virtual work of the two
knee springs, ``F δy_B = 2 k (θ₀ − θ) δθ`` with ``y_B = 2L sin(θ/2)``, gives

    F(θ) = 2 k (θ₀ − θ) / (L cos(θ/2)),

largest at the charged angle: ``F_max = F(θ_charged)``; ``α = F_max / (m_T g)``. The paper's
reference bounds on the normalised jump height ``h/d`` are ``α`` for an ideal constant-force
spring and ``(α − 1)/2`` for a massless-leg linear spring.
"""

from __future__ import annotations

import numpy as np

from .. import G_MPS2
from ..robot import RobotSpec

__all__ = ["charging_force", "peak_charging_force", "force_to_weight_ratio",
           "stiffness_for_force_to_weight", "ideal_spring_height", "linear_spring_height"]


def charging_force(spec: RobotSpec, knee_angle_rad):
    """Force (N) between B and F that holds the springs at ``knee_angle_rad`` (weight aside)."""
    theta = np.asarray(knee_angle_rad, dtype=float)
    return (2.0 * spec.stiffness_per_knee_Nm_per_rad * (spec.natural_angle_rad - theta)
            / (spec.segment_length_m * np.cos(theta / 2.0)))


def peak_charging_force(spec: RobotSpec, charged_angle_rad: float) -> float:
    """F_max (N): the charging force at the charged angle."""
    return float(charging_force(spec, charged_angle_rad))


def force_to_weight_ratio(spec: RobotSpec, charged_angle_rad: float) -> float:
    """α = F_max / (m_T g)."""
    return peak_charging_force(spec, charged_angle_rad) / (spec.total_mass_kg * G_MPS2)


def stiffness_for_force_to_weight(spec: RobotSpec, alpha, charged_angle_rad: float):
    """Knee spring stiffness (N m/rad, per knee) that gives the force-to-weight ratio α."""
    return (np.asarray(alpha, dtype=float) * spec.total_mass_kg * G_MPS2
            * spec.segment_length_m * np.cos(charged_angle_rad / 2.0)
            / (2.0 * (spec.natural_angle_rad - charged_angle_rad)))


def ideal_spring_height(alpha):
    """Normalised jump height bound of an ideal constant-force spring: h/d = α."""
    return np.asarray(alpha, dtype=float)


def linear_spring_height(alpha):
    """Normalised jump height of a massless-leg linear spring: h/d = (α − 1)/2."""
    return (np.asarray(alpha, dtype=float) - 1.0) / 2.0
