"""Fit the linkage model to the measured knee angle; compare with the nominal model.

The measured knee angle from the hold's last frames (:data:`~pipeline.kinematics.HOLD_FRAMES`)
through the release and the take-off, and on into the early flight
until the knees first meet (or, for a robot that never leaves the ground, to the clip's end), is
matched by the rhomboid linkage model
(:mod:`pipeline.model.linkage`, then :mod:`pipeline.model.flight`) started from rest, with five
free parameters: the effective spring stiffness per knee, the spring's natural angle, a viscous
damping coefficient per knee (friction; kept only where the knee angle shows it, else fixed at
zero, :data:`DAMPING_SHOWN_SD`), the release instant and the charged angle. The mass
budget and the link length are the spec's. ``scipy.optimize.least_squares`` minimises the
residuals in units of the knee angle's measurement noise; standard errors come from the
Jacobian (scaled by the reduced chi-square when it exceeds 1, and by the residuals'
frame-to-frame correlation, :func:`~pipeline.kinematics.correlation_factor`).

The optimiser works on the stiffness and the spring torque at the charged angle,
``k (θ₀ − θ_charged)``, instead of the stiffness and the natural angle: the torque is what the
early acceleration fixes, while the natural angle alone is only weakly determined by one stroke
(it trades off against the stiffness), so the two are strongly correlated and the optimiser
would crawl along their valley. The natural angle and its standard error follow from the
fitted pair.

The nominal model is the spec as given, started from the measured charged angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from . import columns as col
from .errors import FitError
from .kinematics import HOLD_FRAMES, Kinematics, ModelTakeoff, correlation_factor
from .model.flight import fly
from .model.linkage import Linkage, LinkageResult, simulate
from .robot import RobotSpec
from .summary import Estimate

__all__ = ["FitResult", "KneeData", "LinkageFit", "SpringEstimate", "fit", "fit_linkage",
           "knee_floor_rad", "nominal"]

FLIGHT_FIT_S = 0.020
"""The fit runs at most this long past the take-off (and stops where the knees first meet)."""
RISE_DURATION_S = 0.1
"""The fitted model's foot rise is integrated this long into the flight (longer than the lift
is ever late plus the take-off fit's flight window)."""
MODEL_RTOL = 1e-8
"""Integration tolerance inside the fit: far below the knee angle's noise (~1e-4 rad)."""
JAC_STEP = 0.01
"""Finite-difference step of the Jacobian, as a fraction of each parameter's scale."""
DAMPING_SHOWN_SD = 2.0
"""The damping is kept only where the knee angle shows it: more than this many sds above zero
(its sd with the markers' systematic floor, :meth:`LinkageFit.floor_shift`, as the release's);
else the fit is repeated with none, as a robot spec without damping has it. The noise is as
likely to push an undamped robot's fitted damping up as down, and down it stops at zero: it
comes out positive in about half of its clips, one-sided, and takes the stiffness, the natural
angle and the release along, which it is correlated with (most where the spring opens the
knees slowly). The sds stay those of the fit with the damping: it is not shown, but not ruled
out either."""
DAMPING = 2
"""The damping's place among the optimiser's parameters."""


def knee_floor_rad(centre_floor_m: float, segment_length_m: float) -> float:
    """A centre's systematic error (m; :data:`~pipeline.markers.centre.MARKER_FLOOR_PX` for this
    tracker's) in the knee angle: two markers' worth across a link."""
    return math.sqrt(2.0) * centre_floor_m / segment_length_m


@dataclass(frozen=True, eq=False)
class SpringEstimate:
    """A fitted spring and friction per knee with their sds (of one trial or a group)."""

    stiffness_per_knee: Estimate       # N m/rad
    natural_angle: Estimate            # rad
    damping_per_knee: Estimate         # N m s/rad (viscous)


@dataclass(frozen=True, eq=False)
class FitResult(SpringEstimate):
    """Fitted spring parameters, release instant and the fitted model's take-off."""

    release_time: Estimate             # s from the clip's start
    rms_residual_rad: float
    n_points: int
    model: LinkageResult = field(repr=False)
    success: bool = True
    message: str = ""
    linkage: Linkage | None = field(default=None, repr=False)   # the fitted model's linkage
    takeoff_time: Estimate = Estimate(math.nan, math.nan, "s")
    #                                    the fitted model's take-off (s from the clip's start;
    #                                    its sd from the parameters' covariance)
    charged_angle_rad: float = math.nan   # the fitted model's start angle
    covariance: np.ndarray | None = field(default=None, repr=False)
    """Covariance ``(4, 4)`` of the stiffness per knee (N m/rad), natural angle (rad), damping
    per knee (N m s/rad) and charged angle (rad), in that order (:data:`PHYSICAL`)."""

    def model_takeoff(self) -> ModelTakeoff | None:
        """The fitted model's take-off for :func:`pipeline.kinematics.measure` (``None``
        when it does not leave the ground)."""
        if not self.model.took_off or not math.isfinite(self.takeoff_time.sd):
            return None
        return ModelTakeoff(self.takeoff_time.value, self.takeoff_time.sd,
                            self.model.takeoff.knee_rate_radps)

    def foot_rise(self, *, knee_stop: bool = True, duration_s: float = RISE_DURATION_S
                  ) -> Callable[[np.ndarray], np.ndarray] | None:
        """The fitted model's foot height (m) ``τ`` s after its take-off (0 for τ ≤ 0), through
        its flight (with the straight-pose stop where the robot has one): the shape of the
        rise that :func:`pipeline.kinematics.measure` finds the take-off by. ``None`` when the
        model does not leave the ground."""
        if self.linkage is None or not self.model.took_off:
            return None
        return linkage_foot_rise(self.linkage, self.model, knee_stop=knee_stop,
                                 duration_s=duration_s)


def linkage_foot_rise(linkage: Linkage, stance: LinkageResult, *, knee_stop: bool = True,
                      duration_s: float = RISE_DURATION_S) -> Callable[[np.ndarray], np.ndarray]:
    """The foot's height (m) ``τ`` s after the take-off of ``stance`` (0 for τ ≤ 0), through
    the flight of ``linkage`` (with the straight-pose stop where the robot has one)."""
    to = stance.takeoff
    flight = fly(linkage, t0=0.0, knee_angle_rad=to.knee_angle_rad,
                 knee_rate_radps=to.knee_rate_radps, t_end=duration_s, rtol=MODEL_RTOL,
                 knee_stop=knee_stop)

    def rise(tau: np.ndarray) -> np.ndarray:
        tau = np.asarray(tau, float)
        out = np.zeros(tau.shape)
        up = tau > 0.0
        if up.any():
            out[up] = flight(np.minimum(tau[up], flight.t_end))[0]
        return out
    return rise


PHYSICAL = ("stiffness_per_knee", "natural_angle_rad", "damping_per_knee", "charged_angle_rad")
"""The physical parameters of :attr:`FitResult.covariance`, in its order."""


def nominal(spec: RobotSpec, charged_angle_rad: float) -> LinkageResult:
    """The spec's model from the measured charged angle."""
    return simulate(spec, charged_angle_rad=charged_angle_rad)


def _model_angles(lk: Linkage, charged: float, t: np.ndarray, t_release: float
                  ) -> np.ndarray:
    """Knee angle of the model at times ``t``: at rest until ``t_release``, then stance, and
    free flight after the model's own take-off (foot free, springs acting).

    Stance and flight agree at take-off up to the angular acceleration, so the cost is smooth
    in the parameters wherever the model's take-off falls.
    """
    tau = t - t_release
    out = np.full(t.shape, charged)
    inside = tau > 0
    if not inside.any():
        return out
    end = float(tau.max()) + 1e-4
    accel, grf = lk.scalar_dynamics()

    def rhs(_, y):
        return (y[1], accel(float(y[0]), float(y[1])))

    def lift(_, y):
        return grf(float(y[0]), float(y[1]))

    lift.terminal, lift.direction = True, -1
    sol = solve_ivp(rhs, (0.0, end), (charged, 0.0), method="DOP853", dense_output=True,
                    events=lift, rtol=MODEL_RTOL, atol=(1e-10, 1e-8))
    t_to = float(sol.t[-1])
    on = inside & (tau <= t_to)
    if on.any():
        out[on] = sol.sol(tau[on])[0]
    off = tau > t_to
    if off.any():
        if not len(sol.t_events[0]):  # stopped without leaving the ground
            out[off] = float(sol.y[0, -1])
        else:
            th, rate = sol.y_events[0][0]
            flight = fly(lk, t0=t_to, knee_angle_rad=float(th), knee_rate_radps=float(rate),
                         t_end=end, rtol=MODEL_RTOL)
            out[off] = flight(np.minimum(tau[off], flight.t_end))[1]
    return out


_GAUSS = np.polynomial.legendre.leggauss(3)


def _exposed(model, t: np.ndarray, exposure: float) -> np.ndarray:
    """``model(t)`` averaged over an exposure window centred on each t (3-point Gauss)."""
    if exposure <= 0:
        return model(t)
    nodes, weights = _GAUSS
    sub = (t[:, None] + 0.5 * exposure * nodes[None, :]).ravel()
    return (model(sub).reshape(len(t), 3) * weights).sum(axis=1) / 2.0


@dataclass(frozen=True, eq=False)
class KneeData:
    """What the model is fitted to: the measured knee angle over the fitted frames, its noise,
    and the measured release and charged angle the fit starts from."""

    t: np.ndarray              # s, the fitted frames' times
    theta: np.ndarray          # rad
    noise_rad: float           # the still frames' scatter
    release_s: float           # the onset of the measured angle (the fit's start)
    charged_rad: float         # the still frames' mean
    exposure_s: float
    fps: float
    floor_rad: float = 0.0
    """The markers' systematic error in the knee angle (:func:`knee_floor_rad`): the still
    frames' level is known only to it against the moving frames' (a marker's pose-dependent
    error changes as it starts to move; a lossy codec freezes still frames)."""

    @classmethod
    def of(cls, kin: Kinematics, *, floor_rad: float = 0.0) -> "KneeData":
        ts = kin.timeseries
        return cls.select(ts[col.T].to_numpy(), ts["knee_angle_raw_rad"].to_numpy(),
                          fps=kin.fps, release_s=kin.release_time.value,
                          static_frames=kin.static_frames, charged_rad=kin.charged_angle.value,
                          takeoff_frame=kin.takeoff_frame if kin.took_off else None,
                          exposure_s=kin.exposure_s, floor_rad=floor_rad)

    @classmethod
    def select(cls, t: np.ndarray, theta: np.ndarray, *, fps: float, release_s: float,
               static_frames: int, charged_rad: float, takeoff_frame: float | None,
               exposure_s: float, floor_rad: float = 0.0) -> "KneeData":
        """The fitted frames of a clip's knee angle (frame ``i`` at ``t[i]``; the release and
        the take-off frame counted from ``t[0]``): from the hold's last frames
        (:data:`~pipeline.kinematics.HOLD_FRAMES`; they pin the charged level the opening
        starts from) through the take-off into the early flight, until the knees first hide
        each other (the spring torque nearer its natural angle helps tell stiffness, natural
        angle and damping apart), or to the clip's end without a take-off."""
        release_frame = (release_s - t[0]) * fps
        lo = max(int(release_frame) - HOLD_FRAMES, 0)
        if takeoff_frame is not None:
            k_to = int(math.floor(takeoff_frame))
            gap = np.flatnonzero(~np.isfinite(theta[k_to:]))
            hi = k_to + (int(gap[0]) - 1 if len(gap) else len(theta) - 1 - k_to)
            hi = min(hi, k_to + int(round(FLIGHT_FIT_S * fps)))
        else:
            hi = len(theta) - 1
        sel = np.arange(lo, hi + 1)
        sel = sel[np.isfinite(theta[sel])]
        moving = int(np.sum(sel >= release_frame))
        if moving < 8:
            raise FitError(f"too few frames between release and take-off to fit the model "
                           f"({moving})")
        noise = max(float(np.nanstd(theta[1:static_frames - 1])), 1e-5)
        return cls(t[sel], theta[sel], noise, release_s, charged_rad, exposure_s, fps,
                   floor_rad)

    def model(self, lk: Linkage, charged_rad: float, release_s: float) -> np.ndarray:
        """The model's knee angle at the fitted frames, each averaged over the exposure."""
        return _exposed(lambda x: _model_angles(lk, charged_rad, x, release_s), self.t,
                        self.exposure_s)


def fit_covariance(sol) -> np.ndarray:
    """The parameters' covariance of a ``least_squares`` solution whose residuals are in
    units of the noise: the Jacobian's sandwich about each frame's own residual over one less
    its leverage (the heteroscedasticity-consistent estimate HC2, unbiased where every frame's
    noise is the same), the residuals rescaled so that their reduced chi-square is at least 1
    (the noise, on average over the frames: a parameter that frames fitting better than the
    noise pin can come out narrower than the noise alone gives it), and scaled by their
    frame-to-frame correlation (:func:`correlation_factor`). Residuals all zero (exact data)
    give the Jacobian's covariance.
    Where a few frames that the model does not follow pin a parameter nearly alone (the last
    flight frames of a 240 fps clip), they widen its sd about as far as they move it; the
    Jacobian's covariance scaled by the reduced chi-square puts the same move several sds
    off (``tests/test_fit.py``). Raises ``numpy.linalg.LinAlgError`` when the Jacobian does
    not determine the parameters."""
    J, r = sol.jac, np.asarray(sol.fun, float)
    dof = max(len(r) - len(sol.x), 1)
    chi2 = float(np.sum(r ** 2)) / dof
    bread = np.linalg.inv(J.T @ J)
    leverage = np.einsum("ij,jk,ik->i", J, bread, J)
    shape = r ** 2 / chi2 if chi2 > 0 else 1.0 - leverage
    weight = max(chi2, 1.0) * shape / np.clip(1.0 - leverage, MIN_FREEDOM, None)
    return bread @ (J.T @ (J * weight[:, None])) @ bread * correlation_factor(r)


MIN_FREEDOM = 0.01
"""One less a frame's leverage is taken as at least this (a frame that alone pins a
parameter)."""


@dataclass(frozen=True, eq=False)
class LinkageFit:
    """The linkage model fitted to one or more trials' knee angles (:func:`fit_linkage`).

    The optimiser's parameters ``x``: the stiffness over the spec's, the spring torque at the
    reference angle (the trials' mean charged angle) over the spec's, the damping per knee
    (N m s/rad), then each trial's release shift (s) and start-angle shift (rad) from its
    :class:`KneeData`'s."""

    trials: tuple[KneeData, ...]
    spec: RobotSpec
    reference_rad: float          # the angle the fitted torque is taken at
    x: np.ndarray
    scale: np.ndarray             # the parameters' typical sizes (finite-difference steps)
    solution: object = field(repr=False)      # scipy's OptimizeResult
    covariance: np.ndarray | None = field(repr=False)
    """The optimiser's parameters' covariance (:func:`fit_covariance`); ``None`` when the
    Jacobian does not determine them. Without damping (:attr:`damped`) that of the fit with
    it (:attr:`with_damping`): the damping the knee angle leaves possible widens the others'
    sds."""
    damped: bool = True
    """The damping was fitted; ``False``: fixed at zero, as the knee angle does not show it
    (:data:`DAMPING_SHOWN_SD`)."""
    with_damping: "LinkageFit | None" = field(default=None, repr=False)
    """Without damping, the fit with it: its covariance and its :meth:`floor_shift`, hence
    every sd, are this fit's (the damping is not shown, but not ruled out)."""

    SHARED = 3
    """Parameters every trial shares (stiffness, torque, damping); two more per trial."""

    def linkage(self, x: np.ndarray | None = None) -> Linkage:
        """The model's linkage at parameters ``x`` (default: the fitted ones)."""
        x = self.x if x is None else x
        spec = self.spec
        return Linkage(**{**Linkage.from_spec(spec).__dict__,
                          "stiffness_per_knee": float(x[0] * spec.stiffness_per_knee_Nm_per_rad),
                          "natural_angle_rad": self.natural_angle(x),
                          "damping_per_knee": float(max(x[2], 0.0))})

    def natural_angle(self, x: np.ndarray | None = None) -> float:
        """θ₀ = reference + torque ratio × (θ₀ − reference)_spec / stiffness ratio."""
        x = self.x if x is None else x
        return float(self.reference_rad + x[1] * (self.spec.natural_angle_rad
                                                  - self.reference_rad) / x[0])

    def release_s(self, i: int, x: np.ndarray | None = None) -> float:
        x = self.x if x is None else x
        return self.trials[i].release_s + x[self.SHARED + 2 * i]

    def charged_rad(self, i: int, x: np.ndarray | None = None) -> float:
        x = self.x if x is None else x
        return self.trials[i].charged_rad + x[self.SHARED + 2 * i + 1]

    def physical_covariance(self) -> np.ndarray | None:
        """``(3 + n, 3 + n)``: stiffness per knee (N m/rad), natural angle (rad), damping
        per knee (N m s/rad), then each trial's start angle (rad); ``None`` with no
        covariance."""
        if self.covariance is None:
            return None
        x, n = self.x, len(self.trials)
        k0 = self.spec.stiffness_per_knee_Nm_per_rad
        lever = self.spec.natural_angle_rad - self.reference_rad
        G = np.zeros((self.SHARED + n, len(x)))
        G[0, 0] = k0
        G[1, 0], G[1, 1] = -x[1] * lever / x[0] ** 2, lever / x[0]
        G[2, 2] = 1.0
        for i in range(n):
            G[self.SHARED + i, self.SHARED + 2 * i + 1] = 1.0
        return G @ self.covariance @ G.T

    @property
    def free(self) -> np.ndarray:
        """Which of ``x`` the optimiser moved (all but the damping without :attr:`damped`)."""
        free = np.ones(len(self.x), bool)
        free[DAMPING] = self.damped
        return free

    def floor_shift(self) -> np.ndarray:
        """How far each parameter moves (to first order, from the fit's Jacobian) when every
        trial's still frames shift by its :attr:`KneeData.floor_rad` against its moving ones
        (0 for a parameter not fitted)."""
        if self.with_damping is not None:
            return self.with_damping.floor_shift()
        still = np.concatenate([(d.t < self.release_s(i)) * (d.floor_rad / d.noise_rad)
                                for i, d in enumerate(self.trials)])
        J = self.solution.jac
        shift = np.zeros(len(self.x))
        try:
            shift[self.free] = np.linalg.solve(J.T @ J, J.T @ still)
        except np.linalg.LinAlgError:
            shift[:] = np.nan
        return shift

    def sd(self) -> np.ndarray:
        """The parameters' sds: the covariance's, with :meth:`floor_shift` added in
        quadrature (NaN without a covariance)."""
        if self.covariance is None:
            return np.full(len(self.x), np.nan)
        return np.hypot(np.sqrt(np.maximum(np.diag(self.covariance), 0.0)),
                        self.floor_shift())

    def residuals(self, i: int, x: np.ndarray | None = None) -> np.ndarray:
        """Trial ``i``'s residuals at ``x`` in units of its noise."""
        x = self.x if x is None else x
        return _trial_residuals(self.trials[i], self.linkage(x), self.charged_rad(i, x),
                                self.release_s(i, x))


def _trial_residuals(d: KneeData, lk: Linkage, charged_rad: float, release_s: float
                     ) -> np.ndarray:
    ang = d.model(lk, charged_rad, release_s)
    return np.where(np.isfinite(ang), (d.theta - ang) / d.noise_rad, 1e3)


def fit_linkage(trials: Sequence[KneeData], spec: RobotSpec, *,
                max_evaluations: int, keep_damping: bool = False) -> LinkageFit:
    """Fit one stiffness, natural angle and damping per knee to every trial's knee angle,
    each trial with its own release and start angle (the single fit is the case of one
    trial). ``max_evaluations`` bounds the optimiser's model evaluations (the Jacobian's
    not counted) in each of at most three fits: where the damping is no more than
    :data:`DAMPING_SHOWN_SD` of its sds (:meth:`LinkageFit.sd`, with the trials' systematic
    floors), the fit is repeated without it, from the first fit (its damping taken out) and
    from the spec, the lower kept, with the first fit's sds (:attr:`LinkageFit.with_damping`);
    ``keep_damping`` keeps it whatever it is. Raises :class:`FitError` if the optimiser fails
    (without the damping: from both starts)."""
    got = _optimise(trials, spec, max_evaluations=max_evaluations, damped=True)
    if keep_damping or got.covariance is None \
            or got.x[DAMPING] > DAMPING_SHOWN_SD * got.sd()[DAMPING]:
        return got
    # from the damped fit without its damping, and from the spec: the stiffness that the
    # damping traded for may lead the undamped fit into another valley (kept: the lower)
    start = got.x.copy()
    start[DAMPING] = 0.0
    fits, failed = [], None
    for x0 in (start, None):
        try:
            fits.append(_optimise(trials, spec, max_evaluations=max_evaluations,
                                  damped=False, start=x0))
        except FitError as exc:
            failed = exc
    if not fits:
        raise failed
    undamped = min(fits, key=lambda f: f.solution.cost)
    return replace(undamped, covariance=got.covariance, with_damping=got)


def _optimise(trials: Sequence[KneeData], spec: RobotSpec, *,
              max_evaluations: int, damped: bool, start: np.ndarray | None = None
              ) -> LinkageFit:
    """One least-squares fit of :func:`fit_linkage` (the damping fixed at zero unless
    ``damped``), from ``start`` (default: the spec, the trials' own releases and start
    angles)."""
    trials = tuple(trials)
    n, shared = len(trials), LinkageFit.SHARED
    k0 = spec.stiffness_per_knee_Nm_per_rad
    ref = float(np.mean([d.charged_rad for d in trials]))
    noise = [d.noise_rad for d in trials]
    dt = min(1.0 / d.fps for d in trials)
    # the start angle is fitted too, since the still frames' mean carries the markers'
    # pose-dependent sub-pixel errors, which the weakly determined θ₀ would otherwise absorb
    x0 = np.zeros(shared + 2 * n)
    x0[:2] = 1.0
    scale = np.r_[0.05, 0.01, 1e-3 * k0, np.ravel([(dt, s) for s in noise])]
    lower = np.r_[0.2, 0.2, 0.0, np.ravel([(-6 * dt, -20 * s) for s in noise])]
    upper = np.r_[5.0, 5.0, 0.05 * k0, np.ravel([(6 * dt, 20 * s) for s in noise])]
    if start is not None:
        x0 = np.clip(start, lower, upper)
    problem = LinkageFit(trials, spec, ref, x0, scale, solution=None, covariance=None,
                         damped=damped)
    free = problem.free
    starts = np.r_[0, np.cumsum([len(d.t) for d in trials])]
    last: list = [None, None]    # the latest evaluation, reused by the Jacobian

    def full(z):
        x = x0.copy()
        x[free] = z
        return x

    def residuals(z):
        if last[0] is None or not np.array_equal(z, last[0]):
            x = full(z)
            last[:] = [z.copy(), np.concatenate([problem.residuals(i, x) for i in range(n)])]
        return last[1]

    def jacobian(z):
        # forward differences with steps of a fixed fraction of each parameter's scale (the
        # parameters that start at zero would get vanishing relative steps), inward at a
        # bound; the shared parameters move every trial, a trial's own only its frames
        f0, x = residuals(z), full(z)
        h = np.where(x + JAC_STEP * scale <= upper, JAC_STEP * scale, -JAC_STEP * scale)
        moved = np.flatnonzero(free)
        J = np.zeros((len(f0), len(moved)))
        for c, j in enumerate(moved):
            q = x.copy()
            q[j] += h[j]
            for i in (range(n) if j < shared else [(j - shared) // 2]):
                rows = slice(starts[i], starts[i + 1])
                J[rows, c] = (problem.residuals(i, q) - f0[rows]) / h[j]
        return J

    try:
        sol = least_squares(residuals, x0[free], jac=jacobian,
                            bounds=(lower[free], upper[free]), x_scale=scale[free],
                            max_nfev=max_evaluations, ftol=1e-8, xtol=1e-8, gtol=1e-8)
    except (ValueError, RuntimeError) as exc:
        raise FitError(f"the model fit failed ({exc})") from None
    try:
        cov = np.zeros((len(x0), len(x0)))
        cov[np.ix_(free, free)] = fit_covariance(sol)
    except np.linalg.LinAlgError:
        cov = None
    return replace(problem, x=full(sol.x), solution=sol, covariance=cov)


def fit(kin: Kinematics, spec: RobotSpec, *, floor_rad: float = 0.0,
        keep_damping: bool = False) -> FitResult:
    """Fit stiffness, natural angle, damping, release instant and charged angle to the
    measured knee angle (:func:`fit_linkage` on the one trial).

    ``floor_rad`` is the markers' systematic error in the knee angle
    (:attr:`KneeData.floor_rad`): the release's sd adds how far it moves when the still frames
    are shifted by it (to first order, from the fit's Jacobian; :meth:`LinkageFit.floor_shift`),
    and the damping is kept only where it stands out of its sd so widened, or with
    ``keep_damping`` (:func:`fit_linkage`).

    Raises
    ------
    FitError
        If the measured phase is too short or the optimiser cannot reduce the residuals.
    """
    data = KneeData.of(kin, floor_rad=floor_rad)
    got = fit_linkage([data], spec, max_evaluations=25, keep_damping=keep_damping)
    sol, cov = got.solution, got.covariance
    sd = got.sd()
    p = got.x
    release_sd = float(sd[LinkageFit.SHARED])
    physical_cov = got.physical_covariance() if np.all(np.isfinite(sd)) else None
    physical_sd = (np.sqrt(np.maximum(np.diag(physical_cov), 0.0)) if physical_cov is not None
                   else np.full(len(PHYSICAL), math.nan))
    fitted = got.linkage()
    model = simulate(fitted, charged_angle_rad=got.charged_rad(0))
    rms = float(np.sqrt(np.mean(sol.fun**2))) * data.noise_rad

    def takeoff_time(q) -> float:
        """The take-off of the model with parameters ``q`` (s from the clip's start)."""
        res = simulate(got.linkage(q), charged_angle_rad=got.charged_rad(0, q),
                       rtol=MODEL_RTOL)
        return got.release_s(0, q) + res.takeoff.time_s if res.took_off else math.nan

    t_model, t_sd = math.nan, math.nan
    if model.took_off:
        t_model = got.release_s(0) + model.takeoff.time_s
        if np.all(np.isfinite(sd)):
            # the take-off's sd from the parameters' covariance (forward differences; without
            # a damping shown, that of the fit with it, the damping's step included)
            at_p = takeoff_time(p)
            steps = JAC_STEP * got.scale
            grad_t = np.array([(takeoff_time(p + np.eye(len(p))[i] * steps[i]) - at_p)
                               / steps[i] for i in range(len(p))])
            t_sd = float(np.sqrt(max(grad_t @ cov @ grad_t, 0.0)))
    k0 = spec.stiffness_per_knee_Nm_per_rad
    return FitResult(
        stiffness_per_knee=Estimate(p[0] * k0, physical_sd[0], "Nm_per_rad"),
        natural_angle=Estimate(got.natural_angle(), physical_sd[1], "rad"),
        damping_per_knee=Estimate(max(p[DAMPING], 0.0), physical_sd[2], "Nms_per_rad"),
        release_time=Estimate(got.release_s(0), release_sd, "s"),
        rms_residual_rad=rms, n_points=len(data.t), model=model, success=bool(sol.success),
        message=str(sol.message), linkage=fitted, takeoff_time=Estimate(t_model, t_sd, "s"),
        charged_angle_rad=float(got.charged_rad(0)), covariance=physical_cov)
