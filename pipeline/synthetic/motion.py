"""A trial's motion, from the linkage model: the hold at the charged knee angle, the release at
a sub-frame instant, the acceleration phase, the take-off and the free flight
(:mod:`pipeline.model.flight`), as joint positions at any instant.

A robot may lean (``lean_rad``, + towards +x): it stands on its foot with its B–F axis that far
from the vertical, held in line by a frictionless guide until the take-off (a launch rail, as
leaning jumps are launched). Along the axis it moves as the model does under the axial part of
gravity, ``g·cos(lean)``; across it the guide balances the rest until the take-off, after which
that part accelerates it too: the flight's CoM falls at g, straight down, with its take-off
velocity ``v·(sin lean, cos lean)``.

A robot may also turn about its own B–F axis from the release on (``yaw_rate_radps``: a twist
the push gives it), out of the plane the camera looks at: its joints then lie off that plane
(``joints_3d``' depth, + towards the camera), foreshortened across as ``cos(yaw)``. The turn is
kinematic: its energy (the robot's inertia about its axis at a few rad/s) is left out."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import G_MPS2, columns as col
from ..model.flight import FlightSolution, fly
from ..model.linkage import Linkage, LinkageResult, joint_positions, simulate
from ..robot import RobotSpec

__all__ = ["TrialMotion", "LaunchedMotion", "trial_motion", "HOLD", "ACCELERATION", "FLIGHT"]


HOLD, ACCELERATION, FLIGHT = "hold", "acceleration", "flight"


# ------------------------------------------------------------------------------------------
# motion
# ------------------------------------------------------------------------------------------
class LaunchedMotion:
    """What a trial's motion derives from its ``release_time_s``, ``stance`` (with
    ``took_off`` and ``takeoff.time_s``), ``lean_rad``, ``yaw_rate_radps``, ``joints_3d`` and
    ``com_world`` (:class:`TrialMotion`, and the two-marker robots'
    :class:`~pipeline.synthetic.hopper.PairMotion`)."""

    def yaw(self, t) -> np.ndarray:
        """The robot's turn out of the camera's plane (rad) at times ``t``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return self.yaw_rate_radps * np.clip(t - self.release_time_s, 0.0, None)

    @property
    def took_off(self) -> bool:
        return self.stance.took_off

    @property
    def takeoff_time_s(self) -> float | None:
        """Take-off instant in clip time (``None`` if it never takes off)."""
        return self.release_time_s + self.stance.takeoff.time_s if self.took_off else None

    @property
    def axes(self) -> np.ndarray:
        """The robot's axes in the world: columns across (its x) and along (B–F, up)."""
        s, c = math.sin(self.lean_rad), math.cos(self.lean_rad)
        return np.array([[c, s], [-s, c]])

    def joints_world(self, t) -> np.ndarray:
        """World positions (m) of the joints at times ``t`` in the camera's plane (a robot
        turned out of it foreshortened across): shape ``(n, J, 2)``."""
        return self.joints_3d(t)[:, :, :2]

    def com(self, t) -> tuple[np.ndarray, np.ndarray]:
        """CoM height (m) and vertical velocity (m/s) at times ``t``."""
        c = self.com_world(t)
        return c["y"], c["vy"]


@dataclass(frozen=True, eq=False)
class TrialMotion(LaunchedMotion):
    """Continuous motion of a trial: hold, release at ``release_time_s``, stance, flight."""

    spec: RobotSpec
    linkage: Linkage
    charged_angle_rad: float
    release_time_s: float
    end_time_s: float
    stance: LinkageResult
    flight: FlightSolution | None
    lean_rad: float = 0.0
    """The B–F axis from the vertical (+ towards +x); the stance and the flight are the axial
    model's (``linkage.g`` is the axial part of gravity)."""
    yaw_rate_radps: float = 0.0
    """The turn about the robot's own axis from the release on (+: its +x side towards the
    camera)."""
    joints = col.JOINTS

    def state(self, t) -> dict[str, np.ndarray]:
        """Knee angle and rate, foot height and rate at clip times ``t`` (1-D)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        theta = np.full(t.shape, self.charged_angle_rad)
        rate, y, yd = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
        phase = np.full(t.shape, HOLD, dtype=object)
        tau = t - self.release_time_s
        t_stance_end = float(self.stance.final[col.T])
        stance = (tau >= 0) & (tau <= t_stance_end)
        if stance.any():
            th, w, _ = self.stance.solution(tau[stance])
            theta[stance], rate[stance] = th, w
            phase[stance] = ACCELERATION
        after = tau > t_stance_end
        if after.any():
            if self.flight is not None:
                yf, th, ydf, w = self.flight(np.minimum(tau[after], self.flight.t_end))
                y[after], theta[after], yd[after], rate[after] = yf, th, ydf, w
                phase[after] = FLIGHT
            else:  # never took off: it stays where it stopped
                theta[after] = float(self.stance.final[col.KNEE_ANGLE])
                phase[after] = ACCELERATION
        return {"phase": phase, col.KNEE_ANGLE: theta, col.KNEE_RATE: rate,
                col.FOOT_Y: y, "foot_vy_mps": yd}

    def _drift(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Across the axis (m, m/s): what the part of gravity the guide held does in flight."""
        if not self.took_off or self.lean_rad == 0.0:
            return np.zeros_like(t), np.zeros_like(t)
        a = G_MPS2 * math.sin(self.lean_rad)
        tau = np.clip(t - self.takeoff_time_s, 0.0, self.flight.t_end - self.flight.t0)
        return 0.5 * a * tau**2, a * tau

    def joints_3d(self, t) -> np.ndarray:
        """World positions (m) of B, A, D, F at times ``t`` with their depth off the camera's
        plane (+: towards the camera): shape ``(n, 4, 3)``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        st = self.state(t)
        rel = joint_positions(st[col.KNEE_ANGLE], self.spec.segment_length_m)
        out = np.stack([rel[j] for j in col.JOINTS], axis=1)
        yaw = self.yaw(t)[:, None]
        depth = out[:, :, 0] * np.sin(yaw)
        out[:, :, 0] *= np.cos(yaw)
        out[:, :, 1] += st[col.FOOT_Y][:, None]
        out[:, :, 0] += self._drift(t)[0][:, None]
        return np.concatenate([out @ self.axes.T, depth[:, :, None]], axis=2)

    def com_world(self, t) -> dict[str, np.ndarray]:
        """The CoM's world position (m) and velocity (m/s) at times ``t``: ``x, y, vx, vy``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        st = self.state(t)
        lk, th, w = self.linkage, st[col.KNEE_ANGLE], st[col.KNEE_RATE]
        along = (st[col.FOOT_Y] + lk.com_height(th), st["foot_vy_mps"] + lk.com_velocity(th, w))
        across = self._drift(t)
        (xx, xy), (yx, yy) = self.axes
        return {"x": xx * across[0] + xy * along[0], "y": yx * across[0] + yy * along[0],
                "vx": xx * across[1] + xy * along[1], "vy": yx * across[1] + yy * along[1]}



def trial_motion(spec: RobotSpec, *, charged_angle_rad: float, release_time_s: float,
                 end_time_s: float, lean_rad: float = 0.0,
                 yaw_rate_radps: float = 0.0) -> TrialMotion:
    """Integrate a whole trial: stance from ``release_time_s``, then flight to ``end_time_s``;
    the robot leaning ``lean_rad`` from the vertical and turning about its axis at
    ``yaw_rate_radps`` from the release (module docstring)."""
    lk = Linkage.from_spec(spec.replace(lean_rad=lean_rad))
    horizon = max(end_time_s - release_time_s, 1e-6)
    stance = simulate(lk, charged_angle_rad=charged_angle_rad, t_max_s=horizon,
                      stop_at_stall=False)
    if stance.solution is None:
        raise ValueError(f"robot spec {spec.source}: {stance.reason}")
    flight = None
    if stance.took_off:
        to = stance.takeoff
        flight = fly(lk, t0=to.time_s, knee_angle_rad=to.knee_angle_rad,
                     knee_rate_radps=to.knee_rate_radps, t_end=max(horizon, to.time_s),
                     knee_stop=spec.knee_stop)
    return TrialMotion(spec, lk, charged_angle_rad, release_time_s, end_time_s, stance, flight,
                       lean_rad, yaw_rate_radps)
