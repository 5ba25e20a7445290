"""Knee angle, centre of mass and foot height from the tracked joints; release and take-off.

From calibrated joint positions (world metres, y up, origin at the foot's rest) this stage
computes, per frame, the knee angle at each knee (angle BAF and BDF) and their mean, the stroke
``|BF|/d``, the centre of mass from the robot's mass budget (joint masses at the joints, links
at their midpoints; knees hidden by a gap are placed from B, F and the link length), and the
foot height; each is RTS-smoothed (:mod:`pipeline.smoothing`) with its standard deviation.

Events:

* **release** — the start of motion, sub-frame: a quadratic-onset fit to the knee angle
  (``θ = θ_c + ½α(t−t_r)² + ⅙β(t−t_r)³`` after ``t_r``);
* **acceleration start** — the CoM velocity passing 0.5 m/s (the paper's definition);
* **take-off** — the ground reaction vanishing, sub-frame. The foot's lift-off: its
  acceleration is zero at that instant, so it starts to rise as ``c₃(t−t₀)³``; the onset of
  the rise of the model fitted to the knee angle (given as ``rise_shape``), or of a cubic, is
  fitted to the foot height (:func:`_fit_takeoff`). Given the fitted model's own take-off
  (``model_takeoff``), the two are weighed by their inverse variances (:func:`_with_model`).
  Cross-check: the instant the stance CoM's acceleration reaches −g (the ground reaction's
  end);
* **charged knee angle** — the mean over the still frames (exposed wholly before the release);
* **take-off velocity** — a parabola with the known g fitted to the early-flight CoM,
  evaluated at take-off (:func:`_ballistic`); the smoother's velocity there, whose flight
  acceleration is fitted too, is the cross-check.

Take-off values carry the timing uncertainty: ``sd² = sd_fit² + (rate · sd_t)²``, and the
markers' systematic error (``position_floor_m``), which no smoothing averages out: the knee
angle the floor itself, the velocity the floor over the flight frames fitted.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from . import G_MPS2, columns as col
from .columns import A, D
from .errors import FreeFallError, MeasurementError, NoTakeoff
from .geometry import hidden_end_variance, knee_angles, raw_series
from .model.takeoff import classify_takeoff
from .robot import RobotSpec, Stroke
from .smoothing import Smoothed, butterworth, central_difference, smooth
from .summary import Estimate

log = logging.getLogger(__name__)

__all__ = ["Kinematics", "ModelTakeoff", "measure", "compare_velocity_estimates",
           "free_fall_miss", "flight_fall", "FlightFall", "ACCELERATION_START_MPS"]

ACCELERATION_START_MPS = 0.5
FREE_FALL_TOLERANCE = 0.5     # the flight acceleration may miss −g by this fraction of g
FLIGHT_FIT_S = 0.040          # early-flight window of the ballistic fit
STANCE_CHECK_S = 0.020        # stance window of the take-off acceleration cross-checks
NIS_LIMIT = 2.0               # innovations larger than this on average: the noise was too small
SMOOTH_BEFORE, SMOOTH_AFTER = 50, 60    # smoothed series cover release − 50 … take-off + 60


UNKNOWN_S = Estimate(math.nan, math.nan, "s")
UNKNOWN_RAD = Estimate(math.nan, math.nan, "rad")
"""What a robot that never leaves the ground has no value for."""


@dataclass(frozen=True, eq=False)
class Kinematics:
    """Measured kinematics and events of one trial, each measured value an
    :class:`~pipeline.summary.Estimate` (SI units; sd = one standard deviation).

    ``timeseries`` columns: ``frame, t_s``, raw ``knee_angle_A_rad, knee_angle_D_rad,
    knee_angle_raw_rad, com_x_m, com_y_raw_m, foot_y_raw_m, stroke_raw`` and smoothed
    ``knee_angle_rad, knee_rate_radps, stroke, com_y_m, com_vy_mps, com_ay_mps2, foot_y_m``,
    each smoothed one with a ``*_sd`` column; the smoothed ones cover the frames from 50 before
    the release to 60 after the take-off (NaN elsewhere).
    """

    timeseries: pd.DataFrame = field(repr=False)
    fps: float
    static_frames: int
    charged_angle: Estimate              # rad: the still frames' mean (the kind's stroke,
    #                                      in its unit: a spring length in m)
    release_time: Estimate               # s: the onset of the measured angle
    acceleration_start_time_s: float
    takeoff_time: Estimate               # s
    takeoff_angle: Estimate              # rad
    takeoff_com_vy: Estimate             # m/s: the flight's parabola, known g
    takeoff_com_ay: Estimate             # m/s², from the stance frames: ≈ −g cross-checks the
    #                                      timing
    flight_com_ay: Estimate              # m/s², free fall after take-off: ≈ −g checks the
    #                                      calibration (flight_fall; the smoother's if short)
    smoother_com_vy: Estimate            # m/s: the RTS smoother's take-off velocity
    knee_difference_deg: float
    classification: str
    exposure_s: float = 0.0
    stop_frames: tuple = ()            # frames of the legs' straight-pose stops in flight
    smoothers: dict = field(default_factory=dict, repr=False)
    ground_reaction_time: Estimate = UNKNOWN_S  # take-off by the CoM reaching −g (cross-check)
    lift_time: Estimate = UNKNOWN_S    # the foot's lift-off alone (see measure's model_takeoff)
    max_knee_angle: Estimate = UNKNOWN_RAD   # the largest knee angle reached before take-off
    no_takeoff_reason: str | None = None     # set when the robot never leaves the ground
    flight_tilt: Estimate = UNKNOWN_RAD      # the flight's fall from the vertical used (+:
    #                                          towards +x): the roll's error (flight_fall)
    takeoff_com_vx: Estimate = Estimate(math.nan, math.nan, "mps")
    #                                          m/s: the flight's straight line across
    velocity_scale_sd_rel: float = 0.0       # the part of both velocities' sds that is the
    #                                          scale's (shared by both: not in their angle)
    flight_fall_mps2: float = G_MPS2         # the early flight's expected fall: g, and a
    #                                          known air drag's deceleration

    @property
    def took_off(self) -> bool:
        return self.no_takeoff_reason is None

    @property
    def takeoff_frame(self) -> float:
        return self.takeoff_time.value * self.fps

    @property
    def release_frame(self) -> float:
        return self.release_time.value * self.fps


def _static_variance(z: np.ndarray, n_static: int, floor: float) -> float:
    s = z[1:max(n_static - 1, 2)]
    s = s[np.isfinite(s)]
    if len(s) < 3:
        return floor
    return max(float(np.var(s, ddof=1)), floor)


def _onset(tau: np.ndarray, coefs: Sequence[float], powers: Sequence[int],
           exposure: float) -> np.ndarray:
    """``Σ c_n max(τ, 0)^n`` averaged over an exposure window centred on each τ."""
    if exposure <= 1e-9:
        tp = np.maximum(tau, 0.0)
        return sum(c * tp**n for c, n in zip(coefs, powers))
    hi = np.maximum(tau + 0.5 * exposure, 0.0)
    lo = np.maximum(tau - 0.5 * exposure, 0.0)
    return sum(c * (hi ** (n + 1) - lo ** (n + 1)) / ((n + 1) * exposure)
               for c, n in zip(coefs, powers))


Columns = Callable[[np.ndarray], list]
"""The shape terms of an onset model: the exposure-averaged columns at ``τ = t − t₀``."""


def _power_columns(powers: Sequence[int], exposure: float) -> Columns:
    """``max(τ, 0)^n`` for each power, averaged over the exposure."""
    return lambda tau: [_onset(tau, (1.0,), (n,), exposure) for n in powers]


_SHAPE_NODES = np.polynomial.legendre.leggauss(8)


def _shape_columns(shape: Callable[[np.ndarray], np.ndarray], exposure: float) -> Columns:
    """A rise of known shape (zero before τ = 0), averaged over the exposure (8-point Gauss;
    the shape is smooth but for its onset, where it rises as τ³)."""
    if exposure <= 1e-9:
        return lambda tau: [shape(tau)]
    nodes, weights = _SHAPE_NODES

    def columns(tau):
        sub = (tau[:, None] + 0.5 * exposure * nodes[None, :]).ravel()
        return [(shape(sub).reshape(len(tau), len(nodes)) * weights).sum(axis=1) / 2.0]
    return columns


def _onset_fit(t: np.ndarray, y: np.ndarray, *, noise: float, window: tuple[int, int],
               columns: Columns, latest: float) -> tuple[float, float, float]:
    """Onset time of ``y = level + Σ c_n f_n(t − t₀)`` (the ``f_n`` given by ``columns``) over
    ``y[window[0]:window[1]]``: the best of a grid of ``t₀`` up to ``latest`` in quarter
    frames (the model is linear in the level and the ``c_n`` for a given ``t₀``), then refined
    by least squares. Returns ``t₀``, its standard error and the reduced chi-square (residuals
    in units of ``noise``)."""
    dt = t[1] - t[0]
    lo, hi = window
    tt, yy = t[lo:hi], y[lo:hi]
    ok = np.isfinite(yy)
    tt, yy = tt[ok], yy[ok]
    n_terms = len(columns(tt[:1] - tt[0]))
    if len(tt) < n_terms + 4:
        raise ValueError("too few frames for the onset fit")

    def design(t0):
        return np.stack([np.ones_like(tt)] + columns(tt - t0), axis=1)

    best = None
    for t0 in np.arange(tt[0] + dt, latest + 0.5 * dt, 0.25 * dt):
        A = design(t0)
        c, *_ = np.linalg.lstsq(A, yy, rcond=None)
        cost = float(np.sum((A @ c - yy) ** 2))
        if best is None or cost < best[0]:
            best = (cost, t0, c)
    if best is None:
        raise ValueError("no onset before the latest time")
    _, t0, c = best
    scale = np.r_[dt, noise, np.maximum(np.abs(c[1:]), 1e-12)]
    fit = least_squares(lambda p: (design(p[0]) @ p[1:] - yy) / noise, np.r_[t0, c],
                        x_scale=scale)
    dof = max(len(yy) - len(fit.x), 1)
    return float(fit.x[0]), float(_param_sd(fit)[0]), float(np.sum(fit.fun**2)) / dof


def _first_rise(y: np.ndarray, level: float, threshold: float, after: int) -> int | None:
    """First frame after ``after`` from which ``y`` stands ``threshold`` above ``level`` and
    keeps rising for three more frames."""
    up = np.flatnonzero((y - level > threshold) & (np.arange(len(y)) > after))
    for k in up:
        nxt = y[k:k + 4]
        if len(nxt) == 4 and np.all(np.isfinite(nxt)) and np.all(nxt - level > threshold) \
                and np.all(np.diff(nxt) > 0):
            return int(k)
    return None


HOLD_FRAMES = 40
"""Still frames before the release that the release's fits take in: they pin the charged level
from which the slow first opening is told apart."""
RELEASE_RISE_RAD = math.radians(4.0)
RELEASE_RISE_LENGTH = 0.035
"""... or, for a stroke that is a length (a hopper's spring, a marker set's CoM height), by this
fraction of the robot's length (a 4° knee opening moves the rhombus's B–F by about as much
of its leg)."""
"""The release's onset fit runs until the knee angle has opened by this much ..."""
TAKEOFF_RISE = 0.02
"""... the take-off's until the foot has risen by this fraction of the leg length ..."""
TAKEOFF_MIN_FRAMES = 6
"""... and for at least this many frames after it clearly lifts."""
CUBIC_MISFIT = 4.0
"""A cubic rise whose residuals exceed this reduced chi-square, and half of which a fourth-power
term takes away, is a slow rise (a weak spring): the fourth power is kept."""


def _fit_release(t: np.ndarray, theta: np.ndarray, n_static: int,
                 exposure: float = 0.0, floor_rad: float = 0.0,
                 rise: float = RELEASE_RISE_RAD) -> tuple[float, float]:
    """Sub-frame release from the onset of the knee angle's motion.

    At the release the spring's torque sets in at once, so the knee angle opens as
    ``½ατ² + ⅙βτ³`` (τ = t − t_r; a fourth power too when that does not describe a slow
    opening, see :data:`CUBIC_MISFIT`), each frame averaged over the exposure; the onset fit runs
    from the still frames until the angle has opened by ``rise`` (:data:`RELEASE_RISE_RAD`; a
    length stroke's: :data:`RELEASE_RISE_LENGTH` of the robot's; at least 6, at most 40 frames
    after the motion shows). The level's noise comes from the still frames
    but not below ``floor_rad`` (the markers' systematic error; a lossy codec freezes still
    frames, so their scatter alone would make any drift look like motion). The standard
    deviation adds, to the fit's own, half the change of t_r with a window a third shorter
    (the onset model's approximation)."""
    static = theta[:n_static]
    static = static[np.isfinite(static)]
    theta_c = float(np.median(static))
    step = np.diff(static)
    noise = 1.4826 * float(np.median(np.abs(step - np.median(step)))) / math.sqrt(2.0) \
        if len(step) >= 2 else 0.0
    noise = max(noise, floor_rad, 1e-6)
    onset = _first_rise(theta, theta_c, 6.0 * noise, 0)
    if onset is None:
        raise MeasurementError("the robot never moves (no release in the clip)")
    opened = np.flatnonzero((theta - theta_c > rise) & (np.arange(len(t)) > onset))
    end = int(opened[0]) if len(opened) else len(t)
    end = int(np.clip(end, onset + 6, onset + 40))
    start = max(onset - HOLD_FRAMES, 0)

    def at(stop: int, powers=(2, 3)) -> tuple[float, float, float]:
        return _onset_fit(t, theta, noise=noise, window=(start, min(stop, len(t))),
                          columns=_power_columns(powers, exposure), latest=t[onset])

    try:
        t_r, sd, chi2 = at(end + 1)
        powers = (2, 3)
        if chi2 > CUBIC_MISFIT:          # a slow opening: a fourth power too
            t4, sd4, chi4 = at(end + 1, (2, 3, 4))
            if chi4 < 0.5 * chi2:
                t_r, sd, powers = t4, sd4, (2, 3, 4)
        t_short, _, _ = at(onset + max((end - onset) * 2 // 3, 4) + 1, powers)
    except ValueError:
        raise MeasurementError("too few frames around the release to measure it") \
            from None
    return t_r, math.hypot(sd, 0.5 * (t_r - t_short))


def correlation_factor(residuals: np.ndarray) -> float:
    """How much a fit's parameter variances grow because its residuals are correlated from one
    frame to the next: ``(1 + ρ) / (1 − ρ)``, ρ their lag-one autocorrelation (its estimate's
    small-sample bias, −(1 + 4ρ)/n, added back; taken as 0 when negative, at most 0.9), the
    variance factor of a series with AR(1) errors; the fit holds
    ``n (1 − ρ) / (1 + ρ)`` independent frames, not n. The markers' errors are correlated in
    time where a lossy codec carries blocks over from frame to frame and where a smeared
    marker's bias changes with its speed: counting each frame as independent would make the sd
    too short."""
    r = np.asarray(residuals, float)
    r = r[np.isfinite(r)]
    if len(r) < 8 or not np.any(r):
        return 1.0
    rho = float(np.dot(r[1:], r[:-1]) / np.dot(r, r))
    rho = min(max(rho + (1.0 + 4.0 * rho) / len(r), 0.0), 0.9)
    return (1.0 + rho) / (1.0 - rho)


def _param_sd(fit) -> np.ndarray:
    """Standard errors from the Jacobian (residuals already in units of their sd, scaled by
    the reduced chi-square when it exceeds 1 and by their :func:`correlation_factor`)."""
    J = fit.jac
    dof = max(len(fit.fun) - len(fit.x), 1)
    chi2 = float(np.sum(fit.fun**2)) / dof
    try:
        cov = np.linalg.inv(J.T @ J) * max(chi2, 1.0) * correlation_factor(fit.fun)
    except np.linalg.LinAlgError:
        return np.full(len(fit.x), np.inf)
    return np.sqrt(np.maximum(np.diag(cov), 0.0))


@dataclass(frozen=True)
class ModelTakeoff:
    """Where the model fitted to the knee angle leaves the ground: the instant (s from the
    clip's start), its sd from the fit's parameters, and the knee rate there (rad/s)."""

    time_s: float
    sd_s: float
    knee_rate_radps: float


@dataclass(frozen=True)
class _Takeoff:
    """The take-off instant (s) and its sd; and the foot's lift-off alone."""

    time_s: float
    sd_s: float
    foot_time_s: float
    foot_sd_s: float


def _fit_takeoff(t: np.ndarray, foot: np.ndarray, noise: float, after: int,
                 *, leg_length_m: float, exposure: float = 0.0, floor_m: float = 0.0,
                 stops: Sequence[int] | None = None,
                 rise_shape: Callable[[np.ndarray], np.ndarray] | None = None) -> _Takeoff:
    """Sub-frame take-off from the onset of the foot's rise.

    At the instant the ground reaction vanishes the foot's acceleration is zero, so it first
    rises as ``c₃τ³`` (τ = t − t₀), each frame averaged over the exposure. Without a model
    that onset is fitted from the stance frames until the foot has risen by
    :data:`TAKEOFF_RISE` of the leg length (at least :data:`TAKEOFF_MIN_FRAMES` after it
    clearly lifts, and not past the legs' first straight-pose stop in flight, where the foot's
    acceleration jumps), with ``c₄τ⁴`` too when a cubic does not describe a slow rise (see
    :data:`CUBIC_MISFIT`). Over that window the foot's acceleration grows faster than linearly
    when the take-off comes well before the legs straighten (a heavy robot), and the cubic puts
    the onset late by a few tenths of a frame; the noise does not show it. Given
    ``rise_shape``, the rise of the model fitted to the knee angle (its foot height τ s after
    its own take-off), the onset of that shape (times a free amplitude) is fitted instead, up to
    the first straight-pose stop (at most :data:`FLIGHT_FIT_S` after the lift): the timing still
    comes from where the measured foot leaves the ground, the shape from the physics.

    The ground level and the foot's noise come from the frames between the release and the
    lift, when the robot moves but the foot still stands, and are no smaller than the still
    frames' and ``floor_m`` (the markers' systematic error). The standard deviation adds, to
    the fit's own, half the change of t₀ with a window a third shorter (the onset model's
    approximation) and the shift that an error in the risen foot as large as the standing
    foot's scatter (at least ``floor_m``) would cause.
    """
    dt = t[1] - t[0]
    noise = max(noise, floor_m)
    lift = _first_rise(foot, 0.0, 6.0 * noise, after)
    if lift is None:
        seen = foot[after:]
        if np.isfinite(seen).sum() < 0.5 * len(seen):
            raise MeasurementError("the foot leaves the view before take-off could "
                                   "be measured")
        raise NoTakeoff("the foot never leaves the ground in the clip")
    stand = foot[after + 1:max(lift - 4, after + 2)]
    stand = stand[np.isfinite(stand)]
    ground, wander = 0.0, 0.0
    if len(stand) >= 8:
        ground = float(np.median(stand))
        wander = 1.4826 * float(np.median(np.abs(stand - ground)))
        noise = max(noise, wander)
        lift = _first_rise(foot, ground, 6.0 * noise, after) or lift
    limit = len(t)
    if stops is not None:
        later = [k for k in stops if k > lift]
        if later:
            limit = later[0]
    risen = np.flatnonzero((foot - ground > TAKEOFF_RISE * leg_length_m)
                           & (np.arange(len(t)) > lift))
    end = min(max(int(risen[0]) if len(risen) else len(t), lift + TAKEOFF_MIN_FRAMES), limit)
    start = max(lift - 30, after)
    height = foot - ground
    # the risen foot may be off by as much as the standing one wandered (the links turning
    # about it, the ground line), and at least by the markers' floor
    raised = np.where(np.arange(len(t)) >= lift, height + max(floor_m, wander), height)

    def timed(stop: int, columns: Columns) -> tuple[float, float, float]:
        def at(stop_, data=height):
            return _onset_fit(t, data, noise=noise, window=(start, stop_), columns=columns,
                              latest=t[lift])
        t0, sd, chi2 = at(stop)
        t_short = at(lift + max((stop - lift) * 2 // 3, 4))[0]
        t_raised = at(stop, raised)[0]
        return t0, math.sqrt(sd**2 + (0.5 * (t0 - t_short)) ** 2 + (t0 - t_raised) ** 2), chi2

    try:
        if rise_shape is not None:
            flight_end = min(limit, lift + int(round(FLIGHT_FIT_S / dt)))
            t0, sd, _ = timed(flight_end, _shape_columns(rise_shape, exposure))
        else:
            t0, sd, chi2 = timed(end, _power_columns((3,), exposure))
            if chi2 > CUBIC_MISFIT:          # a slow rise: the cubic does not describe it
                t4, sd4, chi4 = timed(end, _power_columns((3, 4), exposure))
                if chi4 < 0.5 * chi2:
                    t0, sd = t4, sd4
    except ValueError:
        raise MeasurementError("too few frames around the take-off to measure it") \
            from None
    return _Takeoff(t0, sd, t0, sd)


def _with_model(foot: _Takeoff, model: ModelTakeoff, floor_rad: float) -> _Takeoff:
    """The foot's lift-off and the fitted model's take-off, weighted by their inverse
    variances. The model's sd counts, beside its parameters', what the markers' systematic
    error on the knee angle (``floor_rad``) is worth in time at its knee rate: the model is
    fitted through the whole stance, so it pins the take-off to a few thousandths of a frame
    where the foot, which rises as τ³, cannot (a slow hop: its foot rises by a tenth of a
    pixel in the ten frames after it leaves)."""
    sd_m = math.hypot(model.sd_s, floor_rad / max(abs(model.knee_rate_radps), 1e-9))
    if not (math.isfinite(model.time_s) and sd_m > 0 and foot.sd_s > 0):
        return foot
    w_f, w_m = foot.sd_s ** -2, sd_m ** -2
    t = (w_f * foot.time_s + w_m * model.time_s) / (w_f + w_m)
    return _Takeoff(t, (w_f + w_m) ** -0.5, foot.time_s, foot.sd_s)


def _segments(valid: np.ndarray, min_len: int = 5) -> list[tuple[int, int]]:
    """Runs of consecutive valid frames ``[start, stop)``."""
    out, start = [], None
    for k, v in enumerate(valid):
        if v and start is None:
            start = k
        elif not v and start is not None:
            if k - start >= min_len:
                out.append((start, k))
            start = None
    if start is not None and len(valid) - start >= min_len:
        out.append((start, len(valid)))
    return out


def _event_scale(z: np.ndarray, dt: float, window: tuple[int, int]) -> float:
    w = z[window[0]:window[1]]
    d2 = np.abs(np.diff(w[np.isfinite(w)], 2)) / dt**2
    return 3.0 * float(np.percentile(d2, 99)) if len(d2) else 0.0


def _smooth_series(z, dt, r, events, window, quiet_from=None, r_scale=None, kinks=()
                   ) -> Smoothed:
    """Smooth with maximum-likelihood q; if the innovations show the static-frame noise too
    small for the moving frames (NIS > 2, e.g. a lossy codec), scale it up to match.
    ``r_scale``: each measurement's variance in units of ``r``; ``events`` and ``kinks`` as
    :func:`~pipeline.smoothing.smooth` takes them."""
    scale = _event_scale(z, dt, window)
    s = smooth(z, dt=dt, r=r, events=events, kinks=kinks, event_scale=scale, window=window,
               quiet_from=quiet_from, r_scale=r_scale)
    for _ in range(2):
        if not s.nis > NIS_LIMIT:
            break
        s = smooth(z, dt=dt, r=s.r * s.nis, events=events, kinks=kinks, event_scale=scale,
                   window=window, quiet_from=quiet_from, r_scale=r_scale)
    return s


def free_fall_miss(a_mps2: float, sd_mps2: float, *, g: float = G_MPS2) -> float:
    """How far (fraction of g) a vertical acceleration in flight is from −``g`` (the fall:
    gravity, and a known drag's deceleration), or 0 where it is within 5 sd of it (or
    unknown)."""
    off = abs(a_mps2 + g)
    return off / G_MPS2 if off > 5.0 * sd_mps2 else 0.0


def drag_deceleration(drag_per_m: float, v_mps: float, window_s: float = FLIGHT_FIT_S
                      ) -> float:
    """The mean deceleration (m/s²) quadratic air drag ``k|v|v`` (``drag_per_m`` = k, 1/m; a
    flight camera's measure) adds to gravity over the early flight's ``window_s`` for a CoM
    leaving upwards at ``v_mps``: ``k`` times the mean of ``v²`` over it (0 without drag)."""
    if not drag_per_m or not math.isfinite(v_mps):
        return 0.0
    T, g = window_s, G_MPS2
    return drag_per_m * (v_mps * v_mps - v_mps * g * T + g * g * T * T / 3.0)


@dataclass(frozen=True)
class _Floors:
    """The markers' systematic error as floors: in the knee angle (two markers' worth, over a
    link), and the variances no knee-angle or position measurement is taken below."""

    position_m: float
    angle_rad: float
    angle_var: float
    position_var: float

    @classmethod
    def of(cls, position_floor_m: float, length_m: float) -> "_Floors":
        return cls(position_m=position_floor_m,
                   angle_rad=math.sqrt(2.0) * position_floor_m / length_m,
                   angle_var=max((1e-6) ** 2, (0.5 * position_floor_m / length_m) ** 2),
                   position_var=max((1e-6 * length_m) ** 2, (0.5 * position_floor_m) ** 2))


@dataclass(frozen=True)
class _Events:
    """The release, the still frames before it, and the take-off (``None`` where the foot never
    leaves the ground, ``no_takeoff_reason`` saying why)."""

    release_s: float
    release_sd_s: float
    release_frame: int               # the first frame after the release
    static_frames: int               # frames exposed wholly before the release
    takeoff: _Takeoff | None
    takeoff_frame: int = -1          # the first frame after the take-off
    stops: tuple[int, ...] = ()      # the legs' straight-pose stops in flight
    no_takeoff_reason: str = ""


def measure(world: np.ndarray, *, fps: float, spec: RobotSpec, static_frames: int,
            scale_sd_rel: float = 0.0, tolerance: float | None = None,
            exposure_s: float | None = None, position_floor_m: float = 0.0,
            rise_shape: Callable[[np.ndarray], np.ndarray] | None = None,
            model_takeoff: ModelTakeoff | None = None, drag_per_m: float = 0.0) -> Kinematics:
    """Measure the kinematics and events from calibrated joint positions.

    Parameters
    ----------
    world
        ``(n_frames, J, 2)`` positions of the kind's joints in metres (B, A, D, F; B and F
        for a robot of two markers; NaN in gaps), frame ``i`` at ``t = i / fps``
        (mid-exposure).
    spec
        The robot: its kind's stroke (:class:`~pipeline.robot.Stroke`, the knee angle or
        the spring's length) is the coordinate the release, the take-off value and the
        classification are measured in (the fields named for the knee angle hold it, in its
        unit).
    tolerance
        The idealised band's half-width about the natural stroke (``None``: the kind's,
        :attr:`~pipeline.robot.Stroke.tolerance`).
    static_frames
        Frames of the hold before release (from calibration).
    scale_sd_rel
        Relative uncertainty of the calibration scale, carried into velocities.
    exposure_s
        Exposure time: each frame is an average over it, which the release and take-off fits
        take into account (``None``: 0, sharp frames).
    position_floor_m
        The markers' systematic error (m): no noise level used for the events is taken
        smaller (still frames of a lossy codec show next to no noise).
    rise_shape
        The foot's height (m) τ s after the take-off of the model fitted to the knee angle
        (:meth:`pipeline.fit.FitResult.foot_rise`, zero for τ ≤ 0): the take-off is then the
        onset of that shape in the measured foot height; without it, of a cubic (see
        :func:`_fit_takeoff`).
    model_takeoff
        The take-off of the model fitted to the knee angle: the reported take-off is then
        the weighted mean of the foot's lift-off and it (see :func:`_with_model`);
        ``lift_time_s`` keeps the lift-off alone.

    A robot whose foot never leaves the ground gets a result too: the release, the charged
    angle and the largest knee angle reached, no take-off (``no_takeoff_reason`` says why;
    every take-off value is NaN).

    Raises
    ------
    MeasurementError
        No release, or the foot leaving the view before take-off.
    """
    world = np.asarray(world, float)
    t = np.arange(world.shape[0]) * (1.0 / fps)
    floors = _Floors.of(position_floor_m, spec.stroke.lever_m)
    raw = raw_series(world, spec)
    exposure = float(exposure_s or 0.0)
    ev = _events(world, t, raw, static_frames, exposure, floors, spec,
                 rise_shape=rise_shape, model_takeoff=model_takeoff)
    if ev.takeoff is None:
        return _stance_only(world, t, raw[spec.stroke.raw_column], ev.static_frames,
                            (ev.release_s, ev.release_sd_s), exposure, spec,
                            ang_floor=floors.angle_var, systematic_rad=floors.angle_rad,
                            reason=ev.no_takeoff_reason)
    hidden = hidden_end_variance(world, spec) if spec.kind == "rhomboid" else None
    ts, smoothers, knee = _smoothed(t, raw, ev, floors, spec.stroke, hidden)
    return _takeoff_state(t, raw, ts, smoothers, knee, ev, floors, spec, fps=fps,
                          drag_per_m=drag_per_m,
                          exposure=exposure, scale_sd_rel=scale_sd_rel,
                          tolerance=spec.stroke.tolerance if tolerance is None else tolerance)


def _events(world: np.ndarray, t: np.ndarray, raw: dict, static_frames: int, exposure: float,
            floors: _Floors, spec: RobotSpec, *, rise_shape,
            model_takeoff: ModelTakeoff | None) -> _Events:
    """The release from the knee angle, then the take-off from the foot's lift (weighed with
    the fitted model's take-off, where given)."""
    dt = t[1] - t[0]
    if static_frames < 3:
        raise MeasurementError("the clip needs at least 3 static frames before the "
                               f"release, found {static_frames}")
    theta, foot = raw[spec.stroke.raw_column], raw["foot_y_raw_m"]
    rise = RELEASE_RISE_RAD if spec.stroke.is_angle else \
        RELEASE_RISE_LENGTH * spec.characteristic_length_m
    t_r, sd_r = _fit_release(t, theta, static_frames, exposure,
                             floor_rad=floors.angle_rad, rise=rise)
    k_r = int(math.ceil(t_r / dt - 1e-9))
    # still frames: those exposed wholly before the release (the calibration's count may
    # include the first frames of motion, which would bias the charged angle and the noise)
    static_frames = min(static_frames, int(math.floor((t_r - 0.5 * exposure) / dt + 1e-9)) + 1)
    if static_frames < 3:
        raise MeasurementError("the clip needs at least 3 static frames before the "
                               f"release, found {max(static_frames, 0)}")
    foot_noise = math.sqrt(_static_variance(foot, static_frames, (1e-7) ** 2))
    # the straight-pose stops in flight (mid-way through the gaps where the knees meet)
    stops = []
    if spec.kind == "rhomboid":
        knee_gap = ~np.isfinite(world[:, [A, D]]).all(axis=(1, 2))
        stops = [int((a + b) // 2) for a, b in _segments(knee_gap, min_len=1) if a > k_r]
    release = dict(release_s=t_r, release_sd_s=sd_r, release_frame=k_r,
                   static_frames=static_frames)
    try:
        timing = _fit_takeoff(t, foot, foot_noise, k_r,
                              leg_length_m=spec.characteristic_length_m,
                              floor_m=floors.position_m,
                              exposure=exposure, stops=stops, rise_shape=rise_shape)
    except NoTakeoff as exc:
        return _Events(**release, takeoff=None, no_takeoff_reason=str(exc))
    if model_takeoff is not None:
        timing = _with_model(timing, model_takeoff, floors.angle_rad)
    t_to = timing.time_s
    if not t_r < t_to:
        raise MeasurementError(f"the take-off found ({t_to:.4f} s) is not after the "
                               f"release ({t_r:.4f} s)")
    k_to = int(math.ceil(t_to / dt - 1e-9))
    # every marker must be seen through the acceleration phase (gaps are fine, losses are not)
    for k, name in enumerate(spec.joints):
        seen = np.flatnonzero(np.isfinite(world[:, k, 0]))
        if not len(seen) or seen[-1] < k_to:
            last = int(seen[-1]) if len(seen) else 0
            raise MeasurementError(f"marker {name} leaves the view (last seen in frame "
                                   f"{last}) before the take-off at frame {t_to / dt:.1f}")
    # the stops after the take-off, where B's and F's accelerations jump
    return _Events(**release, takeoff=timing, takeoff_frame=k_to,
                   stops=tuple(k for k in stops if k > k_to))


def _smoothed(t: np.ndarray, raw: dict, ev: _Events, floors: _Floors, stroke: Stroke,
              hidden: dict[str, np.ndarray] | None = None):
    """The smoothed series over the analysis window (release − 50 frames to take-off + 60),
    each one's process noise by the likelihood of the dynamic part of it: the time-series
    columns, the smoothers by name, and the stroke's (the knee angle's) smoother across the
    take-off with its first frame. ``hidden``: the knee angle's and the CoM height's variance,
    per frame, in units of a frame with every joint measured
    (:func:`~pipeline.geometry.hidden_end_variance`)."""
    n, dt = len(t), t[1] - t[0]
    k_r, k_to = ev.release_frame, ev.takeoff_frame
    events = [k_r, k_to]
    w0, w1 = max(k_r - SMOOTH_BEFORE, 0), min(k_to + SMOOTH_AFTER, n)
    lo = max(k_r - 15, 1) - w0
    hi = min(k_to + int(round(FLIGHT_FIT_S / dt)), n) - w0
    smoothers: dict[str, Smoothed] = {}
    ts = {col.FRAME: np.arange(n), col.T: t, **raw}

    def put(name, s: Smoothed, value_col, rate_col=None, acc_col=None, seg=(0, 0)):
        for key, j in ((value_col, 0), (rate_col, 1), (acc_col, 2)):
            if key is None:
                continue
            ts.setdefault(key, np.full(n, np.nan))[seg[0]:seg[1]] = s.x[:, j]
            ts.setdefault(key + "_sd", np.full(n, np.nan))[seg[0]:seg[1]] = s.sd[:, j]
        smoothers.setdefault(name, s)

    # knee angle: segments between knee gaps (the legs' stops reverse θ̇ inside the gaps)
    theta = raw[stroke.raw_column]
    name = stroke.column[: -len(stroke.unit) - 1]          # knee_angle, spring_length
    valid = np.isfinite(theta)
    valid[:w0] = valid[w1:] = False
    knee = None
    r_theta = _static_variance(theta, ev.static_frames, floors.angle_var)
    # the knee angle's value and rate are continuous through the release and the take-off,
    # its acceleration jumps at each instant (a step's end state from either side of it)
    instants = [(ev.release_s - t[0]) / dt, (ev.takeoff.time_s - t[0]) / dt]
    for a_, b_ in _segments(valid):
        local = [e - a_ for e in instants if 0 < e - a_ < b_ - a_ - 1]
        win = (max(lo + w0, a_) - a_, min(hi + w0, b_) - a_)
        if win[1] - win[0] < 10:
            win = (0, b_ - a_)
        # one knee's angle where the other is hidden: twice the variance of both's mean
        one = np.zeros(b_ - a_, bool) if "knee_angle_A_rad" not in raw else \
            ~(np.isfinite(raw["knee_angle_A_rad"][a_:b_])
              & np.isfinite(raw["knee_angle_D_rad"][a_:b_]))
        scale = np.where(one, 2.0, 1.0)
        if hidden is not None:                  # (B or F placed by the linkage)
            scale = np.maximum(scale, hidden["knee_angle"][a_:b_])
        s = _smooth_series(theta[a_:b_], dt, r_theta, (), win,
                           r_scale=scale if np.any(scale != 1.0) else None, kinks=local)
        put(name if a_ <= k_to < b_ else f"{name}_{a_}", s,
            stroke.column, stroke.rate_column, None, (a_, b_))
        if a_ <= k_to - 1 < b_:
            knee = (a_, s)
    if knee is None:
        raise MeasurementError(f"the {stroke.name} is not tracked at the take-off")
    stops = list(ev.stops)
    for name, z, cols, ev_, quiet in (      # noqa: B020 (the stroke's name is done with)
            # the CoM falls freely after take-off: constant acceleration there, reached
            # without a jump (the ground reaction vanishes continuously)
            ("com_y", raw["com_y_raw_m"], (col.COM_Y, col.COM_VY, col.COM_AY), [k_r], k_to),
            ("foot_y", raw["foot_y_raw_m"], (col.FOOT_Y, None, None), events + stops, None),
            ("stroke", raw["stroke_raw"], (col.STROKE, None, None), events + stops, None)):
        floor = floors.position_var if name != "stroke" else (1e-6) ** 2
        r = _static_variance(z, ev.static_frames, floor)
        scale = None if hidden is None or name != "com_y" else hidden["com_y"][w0:w1]
        s = _smooth_series(z[w0:w1], dt, r, [k - w0 for k in ev_ if w0 <= k < w1], (lo, hi),
                           quiet_from=None if quiet is None else quiet - w0,
                           r_scale=scale if scale is not None and np.any(scale != 1.0)
                           else None)
        put(name, s, *cols, seg=(w0, w1))
    return ts, smoothers, knee


def _takeoff_state(t: np.ndarray, raw: dict, ts: dict, smoothers: dict, knee, ev: _Events,
                   floors: _Floors, spec: RobotSpec, *, fps: float, exposure: float,
                   scale_sd_rel: float, tolerance: float, drag_per_m: float = 0.0
                   ) -> Kinematics:
    """The knee angle and the CoM's velocity at the take-off, the flight's free fall (checked),
    the cross-checks and the charged angle."""
    n, dt = len(t), t[1] - t[0]
    t_to, sd_to = ev.takeoff.time_s, ev.takeoff.sd_s
    a_, s_th = knee
    # from the nearer frame: θ and θ̇ are continuous at the take-off and the smoother lets θ̈
    # jump there (a kink at the instant), so either side's state holds up to it, and the shorter
    # extrapolation carries less of the rate's error
    x, P = s_th.at(t_to, t0=a_ * dt, side=0)
    th_to = float(x[0])
    # the markers' systematic error does not average out over the frames the smoother uses
    th_sd = math.sqrt(max(P[0, 0], 0.0) + (x[1] * sd_to) ** 2 + floors.angle_rad ** 2)
    s_c = smoothers["com_y"]
    w0 = max(ev.release_frame - SMOOTH_BEFORE, 0)
    x, P = s_c.at(t_to, t0=w0 * dt, side=+1)  # from free fall, whose acceleration is constant
    v_smooth, a_flight = float(x[1]), float(x[2])
    v_smooth_sd = math.sqrt(max(P[1, 1], 0.0) + (a_flight * sd_to) ** 2
                            + (v_smooth * scale_sd_rel) ** 2)
    a_flight_sd = math.sqrt(max(P[2, 2], 0.0))
    v_to, v_sd = _ballistic(t, raw["com_y_raw_m"], t_to, s_c.r, floors.position_m)
    fall_g = G_MPS2 + drag_deceleration(drag_per_m, v_to if math.isfinite(v_to) else v_smooth)
    if free_fall_miss(a_flight, a_flight_sd, g=fall_g) > FREE_FALL_TOLERANCE:
        raise FreeFallError(
            f"after the take-off the centre of mass accelerates at {a_flight:+.3g} "
            f"± {a_flight_sd:.2g} m/s², not −{fall_g:.2f} (free fall"
            f"{', with the air drag' if drag_per_m else ''}): the tracked markers are "
            "not the robot's joints, or the frame rate or the scale is wrong", a_flight,
            a_flight_sd)
    com_y = raw["com_y_raw_m"]
    a_to, a_sd, t_grf, t_grf_sd = _stance_acceleration(t, com_y, t_to, s_c.r)
    # the take-off velocity: the flight's parabola with the known g, and the air drag's mean
    # deceleration where a flight camera measured it (the smoother, which fits
    # the flight's acceleration too, takes in the speed-dependent bias of smeared markers as
    # an acceleration a few per cent off g, and its velocity with it); the smoother's where
    # the flight is too short to fit
    fall = flight_fall(t, np.stack([raw[col.COM_X], com_y], axis=1), t_to, s_c.r,
                       floors.position_m)
    if math.isfinite(fall.ay_mps2):     # the smoother's takes in the smear's speed-dependent
        a_flight, a_flight_sd = fall.ay_mps2, fall.ay_sd_mps2      # bias, and not its sd
    if drag_per_m:                      # the flight decelerating by the drag too
        v_to, v_sd = _ballistic(t, com_y, t_to, s_c.r, floors.position_m, g=fall_g)
    if math.isfinite(v_to):
        v_sd = math.sqrt(v_sd**2 + (G_MPS2 * sd_to) ** 2 + (v_to * scale_sd_rel) ** 2)
    else:
        v_to, v_sd = v_smooth, v_smooth_sd
    # across: the flight's CoM moves on a straight line (gravity has no part across)
    vx_to, vx_sd = _ballistic(t, raw[col.COM_X], t_to, s_c.r, floors.position_m, g=0.0)
    vx_sd = math.hypot(vx_sd, vx_to * scale_sd_rel)

    # acceleration start: smoothed CoM velocity passing 0.5 m/s
    vy = ts[col.COM_VY]
    k_r = ev.release_frame
    above = np.flatnonzero((vy > ACCELERATION_START_MPS) & (np.arange(n) >= k_r - 1))
    if len(above) and above[0] > 0:
        k = above[0]
        frac = (ACCELERATION_START_MPS - vy[k - 1]) / (vy[k] - vy[k - 1])
        t_acc = float(t[k - 1] + frac * dt)
    else:
        t_acc = math.nan

    static = raw[spec.stroke.raw_column][:ev.static_frames]
    accel = slice(k_r, max(ev.takeoff_frame, k_r + 1))
    diff = math.nan if "knee_angle_A_rad" not in raw else \
        np.degrees(np.nanmean(np.abs(raw["knee_angle_A_rad"][accel]
                                     - raw["knee_angle_D_rad"][accel])))
    return Kinematics(
        timeseries=pd.DataFrame(ts), fps=fps, static_frames=ev.static_frames,
        charged_angle=_charged(static, floors.angle_rad, spec.stroke.unit),
        release_time=Estimate(ev.release_s, ev.release_sd_s, "s"),
        acceleration_start_time_s=t_acc, takeoff_time=Estimate(t_to, sd_to, "s"),
        takeoff_angle=Estimate(th_to, th_sd, spec.stroke.unit),
        takeoff_com_vy=Estimate(v_to, v_sd, "mps"),
        takeoff_com_ay=Estimate(a_to, a_sd, "mps2"),
        flight_com_ay=Estimate(a_flight, a_flight_sd, "mps2"), flight_fall_mps2=fall_g,
        smoother_com_vy=Estimate(v_smooth, v_smooth_sd, "mps"),
        knee_difference_deg=float(diff),
        classification=classify_takeoff(th_to, spec.stroke.natural, tolerance=tolerance),
        exposure_s=exposure, stop_frames=ev.stops, smoothers=smoothers,
        ground_reaction_time=Estimate(t_grf, t_grf_sd, "s"),
        lift_time=Estimate(ev.takeoff.foot_time_s, ev.takeoff.foot_sd_s, "s"),
        flight_tilt=Estimate(fall.tilt_rad, fall.tilt_sd_rad, "rad"),
        takeoff_com_vx=Estimate(vx_to, vx_sd, "mps"), velocity_scale_sd_rel=scale_sd_rel)


FLIGHT_FALL_S = 0.060
"""The flight's fall is measured over at most this long after the take-off
(:func:`flight_fall`)."""


@dataclass(frozen=True)
class FlightFall:
    """The CoM's acceleration in free flight, from a parabola through each coordinate:
    vertical (≈ −g: checks the scale and the frame rate together) and the direction of the
    fall from the world's vertical (rad, + towards +x: checks the roll), with their sds."""

    ay_mps2: float
    ay_sd_mps2: float
    tilt_rad: float
    tilt_sd_rad: float


def flight_fall(t: np.ndarray, com: np.ndarray, t_to: float, r: float, floor_m: float
                ) -> FlightFall:
    """:class:`FlightFall` over :data:`FLIGHT_FALL_S` after the take-off (in free fall the
    CoM's acceleration is g, straight down, whatever the linkage does). The sds are the fits'
    and what the markers' systematic error ``floor_m`` is worth in a curvature over the
    frames fitted (``8·floor/T²``: a pose-dependent error that bends the track as the robot
    opens)."""
    sel = (t > t_to + 1e-3) & (t <= t_to + FLIGHT_FALL_S) & np.isfinite(com).all(axis=1)
    nan = math.nan
    if sel.sum() < 8:
        return FlightFall(nan, nan, nan, nan)
    tau = t[sel] - t_to
    (cx, cov_x), (cy, cov_y) = (_local_fit(tau, com[sel, k], 2, r) for k in (0, 1))
    systematic = 8.0 * floor_m / float(tau[-1] - tau[0]) ** 2
    ax, ay = 2.0 * cx[2], 2.0 * cy[2]
    sd_x = math.hypot(2.0 * math.sqrt(cov_x[2, 2]), systematic)
    sd_y = math.hypot(2.0 * math.sqrt(cov_y[2, 2]), systematic)
    norm = ax * ax + ay * ay
    tilt_sd = math.hypot(ay * sd_x, ax * sd_y) / norm if norm > 0 else nan
    return FlightFall(float(ay), sd_y, math.atan2(ax, -ay), tilt_sd)


def _charged(static: np.ndarray, systematic_rad: float, unit: str = "rad") -> Estimate:
    """The charged angle, the still frames' mean, and its sd: the mean's, and the markers'
    systematic error, which the mean over frames of one pose does not average out."""
    n = int(np.isfinite(static).sum())
    return Estimate(float(np.nanmean(static)),
                    math.hypot(float(np.nanstd(static, ddof=1)) / math.sqrt(n), systematic_rad),
                    unit)


def _stance_only(world: np.ndarray, t: np.ndarray, theta: np.ndarray, static_frames: int,
                 release: tuple[float, float], exposure: float, spec: RobotSpec, *,
                 ang_floor: float, systematic_rad: float, reason: str) -> Kinematics:
    """The kinematics of a robot that never leaves the ground: the release, the charged angle,
    the knee angle smoothed from the release on and the largest reached (with its sd, which
    counts the markers' systematic error ``systematic_rad`` as the take-off angle's does)."""
    n = len(t)
    dt = t[1] - t[0]
    t_r, sd_r = release
    k_r = int(math.ceil(t_r / dt - 1e-9))
    ts = {col.FRAME: np.arange(n), col.T: t, **raw_series(world, spec)}
    st = spec.stroke
    for name in (st.column, st.rate_column, col.STROKE, col.COM_Y, col.COM_VY,
                 col.COM_AY, col.FOOT_Y):
        ts[name] = np.full(n, np.nan)
        ts[name + "_sd"] = np.full(n, np.nan)
    valid = np.isfinite(theta)
    best, smoothers = (math.nan, math.nan), {}
    for a_, b_ in _segments(valid):
        at = (t_r - t[0]) / dt - a_          # the release: a kink, as with a take-off
        s = _smooth_series(theta[a_:b_], dt, _static_variance(theta, static_frames, ang_floor),
                           (), (0, b_ - a_), kinks=[at] if 0 < at < b_ - a_ - 1 else [])
        ts[st.column][a_:b_], ts[st.column + "_sd"][a_:b_] = s.x[:, 0], s.sd[:, 0]
        ts[st.rate_column][a_:b_], ts[st.rate_column + "_sd"][a_:b_] = s.x[:, 1], s.sd[:, 1]
        smoothers.setdefault(st.column[: -len(st.unit) - 1], s)
        after = np.arange(a_, b_) >= k_r
        if after.any():
            j = int(np.argmax(np.where(after, s.x[:, 0], -np.inf)))
            if not s.x[j, 0] <= best[0]:
                best = (float(s.x[j, 0]), math.hypot(float(s.sd[j, 0]), systematic_rad))
    static = theta[:static_frames]
    nan = math.nan
    return Kinematics(
        timeseries=pd.DataFrame(ts), fps=1.0 / dt, static_frames=static_frames,
        charged_angle=_charged(static, systematic_rad, st.unit),
        release_time=Estimate(t_r, sd_r, "s"), acceleration_start_time_s=nan,
        takeoff_time=UNKNOWN_S, takeoff_angle=UNKNOWN_RAD,
        takeoff_com_vy=Estimate(nan, nan, "mps"), takeoff_com_ay=Estimate(nan, nan, "mps2"),
        flight_com_ay=Estimate(nan, nan, "mps2"), smoother_com_vy=Estimate(nan, nan, "mps"),
        knee_difference_deg=math.nan if spec.kind != "rhomboid" else float(np.degrees(
            np.nanmean(np.abs(knee_angles(world)[0][k_r:] - knee_angles(world)[1][k_r:])))),
        classification="no take-off", exposure_s=exposure, smoothers=smoothers,
        max_knee_angle=Estimate(best[0], best[1], st.unit), no_takeoff_reason=reason)


def _local_fit(tau: np.ndarray, y: np.ndarray, degree: int, r: float):
    X = np.vander(tau, degree + 1, increasing=True)
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ coef
    var = max(float(np.sum(resid**2)) / max(len(tau) - degree - 1, 1), r)
    return coef, np.linalg.inv(X.T @ X) * var * correlation_factor(resid)


def _stance_acceleration(t: np.ndarray, y: np.ndarray, t_to: float, r: float
                         ) -> tuple[float, float, float, float]:
    """CoM acceleration at take-off from the stance frames alone (a quintic over
    :data:`STANCE_CHECK_S`), and the instant at which that quintic's acceleration is −g —
    where the ground reaction vanishes — with their sds: ``a, a_sd, t_grf, t_grf_sd``.

    Independent of the foot: at the true take-off the acceleration is −g within its sd, and
    ``t_grf`` is the take-off by the ground reaction (a second derivative, so it is known to
    about a frame at best).
    """
    sel = (t <= t_to) & (t > t_to - STANCE_CHECK_S) & np.isfinite(y)
    if sel.sum() < 9:
        return math.nan, math.nan, math.nan, math.nan
    coef, cov = _local_fit(t[sel] - t_to, y[sel], 5, r)
    powers = np.arange(6)
    grow = powers * (powers - 1)                        # d²/dτ² of τⁿ: n(n−1)τⁿ⁻²

    def acc(tau):
        return float(sum(grow[n] * coef[n] * tau ** (n - 2) for n in range(2, 6)))

    def jerk(tau):
        return float(sum(grow[n] * (n - 2) * coef[n] * tau ** (n - 3) for n in range(3, 6)))

    a0 = acc(0.0)
    tau = 0.0
    for _ in range(6):                                  # Newton: a(τ) = −g near τ = 0
        j = jerk(tau)
        if not j < 0:                                   # the push is not dying away
            return a0, 2.0 * math.sqrt(cov[2, 2]), math.nan, math.nan
        tau -= (acc(tau) + G_MPS2) / j
        if abs(tau) > STANCE_CHECK_S:
            return a0, 2.0 * math.sqrt(cov[2, 2]), math.nan, math.nan
    grad = np.array([0.0, 0.0] + [grow[n] * tau ** (n - 2) for n in range(2, 6)]) / -jerk(tau)
    tau_sd = math.sqrt(max(float(grad @ cov @ grad), 0.0))
    return a0, 2.0 * math.sqrt(cov[2, 2]), t_to + tau, tau_sd


def _ballistic(t: np.ndarray, y: np.ndarray, t_to: float, r: float, floor_m: float = 0.0,
               *, g: float = G_MPS2) -> tuple[float, float]:
    """Take-off velocity from a parabola with known g through the early-flight CoM, and its sd:
    the fit's, and what the markers' systematic error (``floor_m``, which changes with the pose
    and which no fit averages out) is worth in a slope over the frames fitted, ``√2·floor/T``
    (a short flight, as when the clip ends or the robot leaves the view, is worth less).
    ``g`` is the coordinate's fall (0 across: a straight line)."""
    sel = (t > t_to + 1e-3) & (t <= t_to + FLIGHT_FIT_S) & np.isfinite(y)
    if sel.sum() < 5:
        return math.nan, math.nan
    tau = t[sel] - t_to
    coef, cov = _local_fit(tau, y[sel] + 0.5 * g * tau**2, 1, r)
    systematic = math.sqrt(2.0) * floor_m / float(tau[-1] - tau[0])
    return float(coef[1]), math.hypot(math.sqrt(cov[1, 1]), systematic)


def compare_velocity_estimates(kin: Kinematics, *, spec_dt: float | None = None
                               ) -> dict[str, float]:
    """Take-off CoM velocity by other estimators on the same footage, for comparison.

    Central differences of the raw CoM height; a zero-lag 4th-order Butterworth low-pass
    (cutoff by the discrepancy principle: the highest cutoff whose residual is the static
    noise), then central differences; the RTS smoother without events, and with them (events
    at release and take-off, free fall after take-off); and the one used, the ballistic fit
    with the known g. Each is read at the measured take-off instant.
    """
    ts = kin.timeseries
    dt = 1.0 / kin.fps
    t = ts[col.T].to_numpy()
    y = ts["com_y_raw_m"].to_numpy()
    ok = np.isfinite(y)
    yi = np.interp(t, t[ok], y[ok])
    t_to = kin.takeoff_time.value
    out = {}
    v, _ = central_difference(yi, dt)
    out["central difference"] = float(np.interp(t_to, t, v))
    noise = math.sqrt(kin.smoothers["com_y"].r)
    cut = None
    for fc in np.geomspace(0.02 / dt, 0.4 / dt, 40):
        f, _ = butterworth(yi, dt, cutoff_hz=float(fc))
        if np.sqrt(np.mean((f - yi)[ok] ** 2)) <= noise:
            cut = float(fc)
            break
    f, vb = butterworth(yi, dt, cutoff_hz=cut or 0.4 / dt)
    out["Butterworth, zero-lag"] = float(np.interp(t_to, t, vb))
    plain = smooth(y, dt=dt, r=kin.smoothers["com_y"].r,
                   window=(max(int(kin.release_frame) - 15, 0),
                           min(int(kin.takeoff_frame) + int(FLIGHT_FIT_S / dt), len(y))))
    x, _ = plain.at(t_to)
    out["RTS smoother, no events"] = float(x[1])
    out["RTS smoother, events and free fall (cross-check)"] = kin.smoother_com_vy.value
    out["ballistic fit, known g (used)"] = kin.takeoff_com_vy.value
    return out
