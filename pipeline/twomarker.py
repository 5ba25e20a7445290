"""The analysis of a robot of two markers, B and F: the prismatic hopper (a body and a foot on
a linear spring, :class:`~pipeline.robot.PrismaticSpec`) and the baton (a body on a rod turning
about its foot on a torsion spring, :class:`~pipeline.robot.BatonSpec`).

The stages are the rhombus's where the measurement needs no linkage: the tracks
(:class:`~pipeline.tracking.Tracking` with the kind's joints), the calibration
(:func:`~pipeline.calibrate.calibrate_markers`: a camera file's scale, the spec's charged
length or the baton's rod length), the kinematics (:func:`~pipeline.kinematics.measure` on
the kind's stroke, the spring's length B–F or the rod's angle from the ground: the release from its
onset, the take-off from the foot's lift weighed with the fitted model's, the take-off velocity
vector from the flight's parabola). The model fitted is the kind's own
(:class:`~pipeline.model.prismatic.Hopper`, :class:`~pipeline.model.baton.BatonRobot`): its
spring (the hopper's stiffness; the baton's stiffness and natural angle), the damping (kept
where it stands out of its sd, as the linkage's), the release instant and the charged stroke,
to the measured stroke from the hold through the stance into the early flight; the measured
lift-off is then fitted with the fitted model's foot rise. The efficiency is the CoM's
vertical kinetic energy over the spring's energy at the measured charge (with the spec's
spring); the take-off class is the stroke at take-off against its natural value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from . import G_MPS2, __version__, progress as stages
from .calibrate import CameraCalibration, PlaneCalibration, calibrate_markers
from .errors import FitError, MeasurementError, located
from .fit import JAC_STEP, RISE_DURATION_S, KneeData, _exposed, fit_covariance
from .geometry import rod_side
from .kinematics import Kinematics, ModelTakeoff, measure
from .model.baton import BatonRobot
from .model.pair import PairModel, PairStance
from .model.prismatic import Hopper
from .robot import BatonSpec, PrismaticSpec
from .budget import FACTORS, ModelParts, NoTakeoff, budget_lines, part_gradients, shapley
from .summary import (Comparison, Estimate, FitParameters, FitSummary, LossBudget,
                      NominalModel, NoTakeoff as NoTakeoffSummary, QualityInfo, ScaleChange,
                      TrialSummary)
from .tracking import Tracks

__all__ = ["PairFit", "pair_model", "fit_pair", "measure_pair", "pair_summary"]

DAMPING_SHOWN_SD = 2.0
"""The fitted damping is kept where it stands this many of its sds above 0 (else the fit
without it is taken, as the linkage's fit does: a damping fitted to noise pulls the spring
and the release along)."""

PairSpec = PrismaticSpec | BatonSpec


def pair_model(spec: PairSpec, *, side: float = 1.0) -> PairModel:
    """The model of a two-marker robot's spec (a baton's rod charged towards ``side``)."""
    if spec.kind == "baton":
        return BatonRobot.from_spec(spec, side=side)
    return Hopper.from_spec(spec)


@dataclass(frozen=True, eq=False)
class PairFit:
    """The kind's model fitted to the measured stroke: its :attr:`~PairModel.FITTED`
    parameters (SI units, by name), the release instant (s from the clip's start) and charged
    stroke, the residual (in the stroke's unit), the fitted model and its stance, and its
    take-off (s from the clip's start, with its sd from the parameters' covariance)."""

    parameters: dict
    release_time: Estimate
    charged: float
    rms_residual: float
    n_points: int
    pair: PairModel = field(repr=False)
    model: PairStance = field(repr=False)
    takeoff_time: Estimate = Estimate(math.nan, math.nan, "s")
    success: bool = True
    message: str = ""
    covariance: np.ndarray | None = field(default=None, repr=False)
    """Covariance of the :attr:`~PairModel.FITTED` parameters and the charged stroke, in that
    order (the fit's with the damping: :func:`fit_pair`); ``None`` where the fit gave none."""

    def model_takeoff(self) -> ModelTakeoff | None:
        """The fitted model's take-off for :func:`pipeline.kinematics.measure` (its rate is
        the stroke's)."""
        if not self.model.took_off or not math.isfinite(self.takeoff_time.sd):
            return None
        return ModelTakeoff(self.takeoff_time.value, self.takeoff_time.sd,
                            self.model.takeoff.rate)

    def foot_rise(self):
        """The fitted model's foot height after its take-off (the shape the lift-off is
        fitted with), ``None`` where it does not leave the ground."""
        if not self.model.took_off:
            return None
        return self.pair.foot_rise(self.model.takeoff, RISE_DURATION_S)


def _model_strokes(model: PairModel, charged: float, release_s: float, t: np.ndarray
                   ) -> np.ndarray:
    """The model's stroke at times ``t``: charged until the release, the stance, then the
    flight's from the model's own take-off."""
    tau = t - release_s
    out = np.full(t.shape, float(charged))
    moving = tau > 0
    if not moving.any():
        return out
    end = float(tau.max()) + 1e-4
    try:
        stance = model.stance(charged, t_max_s=end)
    except ValueError:                 # a spring that cannot move the robot: it holds
        return out
    on = moving & (tau <= stance.end_s)
    out[on] = stance.solution(tau[on])[0]
    off = moving & (tau > stance.end_s)
    if off.any():
        if stance.took_off:
            to = stance.takeoff
            out[off] = model.flight(to.stroke, to.rate, end - to.time_s)(
                tau[off] - to.time_s)[0]
        else:
            out[off] = stance.solution(np.full(off.sum(), stance.end_s))[0]
    return out


def fit_pair(kin: Kinematics, spec: PairSpec, model: PairModel, *, floor: float = 0.0
             ) -> PairFit:
    """Fit ``model``'s :attr:`~PairModel.FITTED` parameters, the release and the charged
    stroke to the measured stroke (the frames :meth:`pipeline.fit.KneeData.select` takes: the
    hold's last, the stance, the early flight), each frame averaged over the exposure; the
    damping is kept where it stands out (:data:`DAMPING_SHOWN_SD`). ``floor``: the markers'
    systematic error in the stroke.

    Raises
    ------
    FitError
        If the stance is too short to fit or the optimiser cannot reduce the residuals.
    """
    st = spec.stroke
    ts = kin.timeseries
    data = KneeData.select(ts["t_s"].to_numpy(), ts[st.raw_column].to_numpy(), fps=kin.fps,
                           release_s=kin.release_time.value, static_frames=kin.static_frames,
                           charged_rad=kin.charged_angle.value,
                           takeoff_frame=kin.takeoff_frame if kin.took_off else None,
                           exposure_s=kin.exposure_s, floor_rad=floor)
    noise = max(data.noise_rad, floor, 1e-6)
    n_model = len(model.FITTED)
    damping = next(i for i, name in enumerate(model.FITTED) if name.startswith("damping"))
    lo_m, hi_m = model.fit_bounds()
    scale = np.concatenate([model.fit_scale(), [1.0 / kin.fps, noise]])
    lo = np.concatenate([lo_m, [-np.inf, -np.inf]])
    hi = np.concatenate([hi_m, [np.inf, np.inf]])

    def unpack(z: np.ndarray) -> tuple[PairModel, float, float]:
        values = z[:n_model].copy()
        values[damping] = max(values[damping], 0.0)
        return model.fitted(values), z[n_model], z[n_model + 1]

    def residuals(z: np.ndarray) -> np.ndarray:
        m, release, charged = unpack(z)
        predicted = _exposed(lambda x: _model_strokes(m, charged, release, x), data.t,
                             data.exposure_s)
        return (predicted - data.theta) / noise

    def solve(z0: np.ndarray, free: np.ndarray):
        def part(y):
            z = z0.copy()
            z[free] = y
            return residuals(z)
        start = np.clip(z0[free], lo[free], hi[free])
        sol = least_squares(part, start, x_scale=scale[free], bounds=(lo[free], hi[free]),
                            diff_step=JAC_STEP, max_nfev=200)
        z = z0.copy()
        z[free] = sol.x
        return sol, z

    def covariance(sol, free: np.ndarray) -> np.ndarray:
        out = np.full((len(free), len(free)), np.nan)
        try:
            out[np.ix_(free, free)] = fit_covariance(sol)
            out[~free, :] = out[:, ~free] = 0.0
        except np.linalg.LinAlgError:
            pass
        return out

    z0 = np.concatenate([model.fit_vector(), [data.release_s, data.charged_rad]])
    every = np.ones(len(z0), bool)
    sol, z = solve(z0, every)
    # the sds are those of the fit with the damping, also where it is not shown and the fit
    # without it is taken: not shown is not ruled out (a damping dropped moves the spring and
    # the take-off by what these sds allow for)
    cov = covariance(sol, every)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    if not z[damping] > DAMPING_SHOWN_SD * sd[damping]:   # no damping shown: fit without it
        undamped = every.copy()
        undamped[damping] = False
        z_start = z.copy()
        z_start[damping] = 0.0
        sol, z = solve(z_start, undamped)
    if not sol.success and sol.status <= 0:
        raise FitError(f"the {spec.kind} model's fit did not converge ({sol.message})")
    fitted, release, charged = unpack(z)
    try:
        stance = fitted.stance(charged, t_max_s=max(float(data.t[-1] - release), 1e-3) + 0.2)
    except ValueError as exc:
        raise FitError(f"the fitted {spec.kind} model does not move: {exc}") from None

    def takeoff_time(x: np.ndarray) -> float:
        mx, rx, cx = unpack(x)
        try:
            res = mx.stance(cx, t_max_s=1.0)
        except ValueError:
            return math.nan
        return rx + res.takeoff.time_s if res.took_off else math.nan

    t_model, t_sd = math.nan, math.nan
    if stance.took_off:
        t_model = release + stance.takeoff.time_s
        if np.all(np.isfinite(cov)):
            steps = JAC_STEP * np.maximum(np.abs(z), scale)
            grad = np.array([(takeoff_time(z + np.eye(len(z))[i] * steps[i]) - t_model)
                             / steps[i] for i in range(len(z))])
            if np.all(np.isfinite(grad)):
                t_sd = float(np.sqrt(max(grad @ cov @ grad, 0.0)))
    values = fitted.fit_vector()
    physical = [*range(n_model), n_model + 1]          # the parameters and the charge
    return PairFit(
        parameters={name: Estimate(values[i], sd[i]) for i, name in enumerate(model.FITTED)},
        release_time=Estimate(release, sd[n_model], "s"), charged=float(charged),
        rms_residual=float(np.sqrt(np.mean(sol.fun**2))) * noise, n_points=len(data.t),
        pair=fitted, model=stance, takeoff_time=Estimate(t_model, t_sd, "s"),
        success=bool(sol.success), message=str(sol.message),
        covariance=cov[np.ix_(physical, physical)] if np.all(np.isfinite(cov)) else None)


@dataclass(frozen=True, eq=False)
class PairMeasured:
    """What a two-marker robot's tracks give (as :class:`pipeline.analysis.Measured`)."""

    plane: PlaneCalibration
    kinematics: Kinematics
    fit: PairFit
    nominal: PairStance
    centre_floor_m: float
    positions_px: np.ndarray = field(repr=False)
    spec: PairSpec | None = field(default=None, repr=False)
    world_m: np.ndarray | None = field(default=None, repr=False)


def measure_pair(tracks: Tracks, video: Path, spec: PairSpec, *,
                 camera: CameraCalibration | None = None, exposure_s: float | None = None,
                 roll: Estimate | None = None, drag_per_m: float = 0.0) -> PairMeasured:
    """Calibration, kinematics, the fitted and the nominal model of a two-marker robot's
    tracks (the exposure, unless given, from the markers' smear); ``roll``: the vertical to
    use instead of the standing one (``--gravity flight``); ``drag_per_m``: the CoM's air
    drag (:func:`pipeline.kinematics.measure`)."""
    stages.stage("smoothing and fit")
    with located(video):
        pos = tracks.positions_at_frame_times()
        plane = calibrate_markers(pos, spec, camera=camera,
                               image_size=(tracks.width, tracks.height) if tracks.width else None,
                               pixel_size=tracks.pixel_size, centre_floor=tracks.centre_floor)
        if roll is not None:
            plane = replace(plane, roll_rad=roll.value, roll_sd_rad=roll.sd,
                            roll_source="flight")
        world = plane.to_world(pos)
        side = 1.0
        if spec.kind == "baton":          # its rod lies at an angle: no lean to tell
            side = rod_side(world)
        else:                             # a hopper stands on its axis
            standing = np.nanmedian(world[:plane.static_frames], axis=0)
            axis = standing[0] - standing[1]
            spec = spec.replace(lean_rad=math.atan2(axis[0], axis[1]))
        if exposure_s is None and math.isfinite(tracks.exposure_frames):
            exposure_s = tracks.exposure_frames / tracks.fps
        floor_m = tracks.centre_floor * plane.metres_per_px
        model = pair_model(spec, side=side)

        def measured(fitted: PairFit | None = None) -> Kinematics:
            return measure(world, fps=tracks.fps, spec=spec, static_frames=plane.static_frames,
                           scale_sd_rel=plane.scale_sd_rel, exposure_s=exposure_s,
                           position_floor_m=floor_m,
                           rise_shape=fitted.foot_rise() if fitted else None,
                           model_takeoff=fitted.model_takeoff() if fitted else None,
                           drag_per_m=drag_per_m)

        kin = measured()
        fitted = fit_pair(kin, spec, model,
                          floor=math.sqrt(2.0) * floor_m / spec.stroke.lever_m)
        if kin.took_off and fitted.model.took_off:
            kin = measured(fitted)
        try:
            nominal = model.stance(kin.charged_angle.value, t_max_s=1.0)
        except ValueError as exc:         # (the spec's model is off the ground charged)
            q0 = kin.charged_angle.value
            stroke_col, rate_col = model.columns
            nominal = PairStance(lambda tau: (np.full(np.shape(tau), q0),
                                              np.zeros(np.shape(tau))), 0.0, None,
                                 f"no take-off: {exc}",
                                 pd.DataFrame({"t_s": [0.0], stroke_col: [q0], rate_col: [0.0],
                                               "com_vy_mps": [0.0]}))
    return PairMeasured(plane, kin, fitted, nominal, floor_m, pos, spec, world)


def _shown(e: Estimate, spec: PairSpec) -> Estimate:
    """A stroke's estimate in its ``summary.json`` unit (degrees for an angle)."""
    return e.in_degrees() if spec.stroke.is_angle else Estimate(e.value, e.sd, "m")


def _shown_value(value: float | None, spec: PairSpec) -> float | None:
    return None if value is None else spec.stroke.shown(value)


def _fit_parameters(spec: PairSpec, fitted: PairFit) -> FitParameters:
    p = fitted.parameters
    if spec.kind == "baton":
        nat = p["natural_angle_rad"]
        return FitParameters(
            torsion_stiffness=Estimate(p["stiffness_Nm_per_rad"].value,
                                       p["stiffness_Nm_per_rad"].sd, "Nm_per_rad"),
            natural_angle=Estimate(nat.value, nat.sd, "rad").in_degrees(),
            torsion_damping=Estimate(p["damping_Nms_per_rad"].value,
                                     p["damping_Nms_per_rad"].sd, "Nms_per_rad"),
            release=fitted.release_time)
    return FitParameters(
        stiffness=Estimate(p["stiffness_N_per_m"].value, p["stiffness_N_per_m"].sd, "N_per_m"),
        damping=Estimate(p["damping_Ns_per_m"].value, p["damping_Ns_per_m"].sd, "Ns_per_m"),
        release=fitted.release_time)


def pair_summary(video: Path, spec: PairSpec, tracks: Tracks, m: PairMeasured, *,
                 frame_offset: int = 0, exposure_source: str = "blur",
                 name: str | None = None) -> TrialSummary:
    """What was measured of a two-marker robot, as written to ``summary.json``: the
    rhombus's keys where the kind has them, its stroke under its own names
    (``charged_spring_length_m``, ``takeoff.spring_length_m``, ``takeoff.rod_angle_deg`` ...),
    its fitted model's parameters (``fit.parameters.stiffness_N_per_m`` ...)."""
    from .analysis import (_pct, measured_takeoff, robot_info, smoother_fits, tracking_info,
                           video_info)
    from .capture import frames_at

    plane, kin, fitted, nom = m.plane, m.kinematics, m.fit, m.nominal
    st = spec.stroke
    key = st.column[: -len(st.unit) - 1]           # spring_length, rod_angle
    unit = st.shown_unit
    t0 = frame_offset / kin.fps
    m_t = spec.total_mass_kg
    charged = kin.charged_angle                   # the stroke's charged value (its unit)
    stored = spec.elastic_energy_J(charged.value)
    stored_sd = _stored_sd(spec, charged)
    model_to = nom.takeoff
    fit_to = fitted.model.takeoff
    rms = {f"rms_residual_{'deg' if st.is_angle else 'm'}": st.shown(fitted.rms_residual)}
    common = dict(
        trial=name or video.stem, program_version=__version__,
        video=video_info(video, tracks, kin.fps, frame_offset),
        robot=robot_info(spec, m.spec),
        **{f"charged_{key}": _shown(charged, spec)},
        stored_energy=Estimate(stored, stored_sd, "J"),
        release=fitted.release_time.after(t0),
        release_frame=frame_offset + float(frames_at(fitted.release_time.value,
                                                     tracks.frame_offsets_s, kin.fps)),
        release_onset=kin.release_time.after(t0),
        model=NominalModel(
            takeoff_knee_angle_deg=None,
            com_vertical_velocity_mps=None if model_to is None else model_to.com_vy_mps,
            efficiency=None if model_to is None else model_to.efficiency,
            takeoff_time_after_release_s=None if model_to is None else model_to.time_s,
            jump_height_m=None if model_to is None else model_to.com_vy_mps**2 / (2 * G_MPS2),
            classification=None if model_to is None else model_to.classification,
            energy_fractions=None if model_to is None else model_to.energy_fractions,
            no_takeoff_reason=nom.reason,
            **{f"takeoff_{key}_{unit}": None if model_to is None else
               st.shown(model_to.stroke)}),
        fit=FitSummary(
            parameters=_fit_parameters(spec, fitted), **rms, points=fitted.n_points,
            converged=fitted.success, takeoff_knee_angle_deg=None,
            com_vertical_velocity_mps=None if fit_to is None else fit_to.com_vy_mps,
            **{f"takeoff_{key}_{unit}": None if fit_to is None else st.shown(fit_to.stroke)}),
        calibration=plane.info(centre_floor_m=m.centre_floor_m, scale_change=ScaleChange(
            change=math.nan, sd=math.nan, frame=-1)),        # (no links to watch: not made)
        tracking=tracking_info(tracks, kin.exposure_s, exposure_source),
        quality=QualityInfo(
            knee_difference_deg=None, link_length_spread=0.0, axis_check_deg=None,
            smoothers=smoother_fits(kin)),
        classification=kin.classification)
    if not kin.took_off:
        return TrialSummary(
            **common, acceleration_start_time_s=None, takeoff=None, efficiency=None,
            jump_height=None, normalised_jump_height=None, measured_vs_model_percent=None,
            no_takeoff=NoTakeoffSummary(
                reason=kin.no_takeoff_reason,
                **{f"max_{key}": _shown(kin.max_knee_angle, spec)},
                nominal_model=nom.reason or "takes off",
                fitted_model=fitted.model.reason or "takes off"),
            loss_budget_reason="the robot does not take off")
    measured = measured_takeoff(kin, tracks, plane.roll_sd_rad,
                                {key: _shown(kin.takeoff_angle, spec)}, mass_kg=m_t,
                                stored=Estimate(stored, stored_sd, "J"),
                                length_m=spec.characteristic_length_m,
                                fitted_release=fitted.release_time,
                                fitted_takeoff=fitted.takeoff_time, frame_offset=frame_offset)
    v, eff = measured.takeoff.com_vertical_velocity, measured.efficiency
    stages.stage("loss budget")
    shown = _shown(kin.takeoff_angle, spec)
    budget = pair_loss_budget(
        spec, fitted, pair_model(m.spec, side=getattr(fitted.pair, "side", 1.0)),
        {"efficiency": (eff.value, eff.sd), "com_vertical_velocity_mps": (v.value, v.sd),
         f"takeoff_{key}_{unit}": (shown.value, shown.sd)},
        measured_charge=charged.value, measured_charge_sd=charged.sd)
    return TrialSummary(
        **common, **measured.blocks(),
        measured_vs_model_percent=None if model_to is None else Comparison(
            com_vertical_velocity=_pct(v.value, model_to.com_vy_mps),
            efficiency=_pct(eff.value, model_to.efficiency),
            **{f"takeoff_{key}": _pct(kin.takeoff_angle.value, model_to.stroke)},
            acceleration_time=_pct(measured.acceleration_time_s, model_to.time_s)),
        loss_budget=None if isinstance(budget, str) else budget,
        loss_budget_reason=budget if isinstance(budget, str) else None)


def _stored_sd(spec: PairSpec, charged: Estimate) -> float:
    """The stored energy's sd from the charged stroke's: |dE/dq| sd."""
    k = spec.stiffness_Nm_per_rad if spec.kind == "baton" else spec.stiffness_N_per_m
    return k * abs(spec.stroke.natural - charged.value) * charged.sd


def pair_warnings(video: Path, spec: PairSpec, s: TrialSummary, m: PairMeasured
                  ) -> list[str]:
    """What the analysis of a two-marker robot warns of: a take-off velocity far off the
    spec's model, the foot's lift-off far from the fitted model's take-off, and the clip's
    cross-checks (the flight's fall against g and against the vertical used)."""
    from .analysis import MODEL_DISAGREES_SD, SPEC_MISMATCH_PERCENT, cross_checks

    out = []
    off = s.measured_vs_model_percent
    if off is not None and abs(off.com_vertical_velocity) > SPEC_MISMATCH_PERCENT:
        out.append(f"{video}: the measured take-off velocity is "
                   f"{abs(off.com_vertical_velocity):.0f} % "
                   f"{'below' if off.com_vertical_velocity < 0 else 'above'} the robot spec's "
                   f"model: does robot spec {spec.source} describe this robot (masses, "
                   "spring)?")
    kin, fitted = m.kinematics, m.fit
    if kin.took_off and abs(s.takeoff.lift_vs_model_sd) > MODEL_DISAGREES_SD:
        out.append(f"{video}: the foot leaves the ground {kin.lift_time.value * 1e3:.2f} ± "
                   f"{kin.lift_time.sd * 1e3:.2f} ms in, but the model fitted to the "
                   f"{spec.stroke.name} at {fitted.takeoff_time.value * 1e3:.2f} ± "
                   f"{fitted.takeoff_time.sd * 1e3:.3f} ms: "
                   f"{abs(s.takeoff.lift_vs_model_sd):.1f} sd apart (the take-off reported "
                   "weighs both)")
    if s.efficiency is not None and s.efficiency.value > 1.0:
        out.append(f"{video}: the efficiency {s.efficiency.value:.3f} ± {s.efficiency.sd:.3f} is "
                   f"above 1 (more kinetic energy than robot spec {spec.source}'s spring "
                   "stores): check its spring")
    out += cross_checks(video, spec, m.plane, kin, m.centre_floor_m)
    return out


def check_measured(m: PairMeasured) -> None:
    """A clip that ends before a take-off the motion shows is coming is an error."""
    kin = m.kinematics
    if kin.took_off or not m.fit.model.took_off:
        return
    end = kin.timeseries["t_s"].iloc[-1]
    if m.fit.takeoff_time.value > end:
        raise MeasurementError(
            f"the clip ends ({end * 1e3:.1f} ms) before the take-off the fitted model puts at "
            f"{m.fit.takeoff_time.value * 1e3:.1f} ms: film until the foot has left the "
            "ground")



# ------------------------------------------------------------------------------------------
# the loss budget
# ------------------------------------------------------------------------------------------
PAIR_FACTORS = {"spring": ("stiffness_N_per_m", "stiffness_Nm_per_rad", "natural_angle_rad"),
                "damping": ("damping_Ns_per_m", "damping_Nms_per_rad"), "charge": ("charge",)}
"""What each part of a two-marker robot's loss budget switches from the spec's to the fit's
(:data:`pipeline.budget.FACTORS`): the spring (its stiffness; a baton's natural angle too),
the damping, the charged stroke."""


def pair_loss_budget(spec: PairSpec, fitted: PairFit, nominal_model: PairModel,
                     measured: dict[str, tuple[float, float]], *, measured_charge: float,
                     measured_charge_sd: float = 0.0) -> LossBudget | str:
    """The loss budget of a two-marker robot (as :func:`pipeline.budget.loss_budget` is the
    linkage's): from the spec's model, started from the spec's charged stroke (else the
    measured one), to the measured take-off in Shapley parts (:data:`PAIR_FACTORS`) and the
    residual, each part's sd from the fit's covariance (the charge's not below
    ``measured_charge_sd``). ``measured`` maps the budgeted values (``efficiency``,
    ``com_vertical_velocity_mps``, the stroke's ``takeoff_<stroke>_<unit>``) to their measured
    ``(value, sd)``; the efficiency of every state is over the *spec's* spring at that state's
    charge (as measured). A string says why there is none."""
    cov = fitted.covariance
    if cov is None or not np.all(np.isfinite(cov)):
        return "the fit gives no covariance of its parameters"
    cov = cov.copy()
    c = len(cov) - 1                                   # the charge's place
    if measured_charge_sd ** 2 > cov[c, c]:
        scale = measured_charge_sd / math.sqrt(cov[c, c]) if cov[c, c] > 0 else 0.0
        cov[c, :] *= scale
        cov[:, c] *= scale
        cov[c, c] = measured_charge_sd ** 2
    names = (*nominal_model.FITTED, "charge")
    st = spec.stroke
    given = spec.charged_angle_rad if spec.kind == "baton" else spec.charged_length_m
    start = np.concatenate([nominal_model.fit_vector(),
                            [measured_charge if given is None else given]])
    end = np.concatenate([fitted.pair.fit_vector(), [fitted.charged]])
    switched = {f: [names.index(p) for p in params if p in names]
                for f, params in PAIR_FACTORS.items()}

    def values(state: np.ndarray) -> np.ndarray:
        model = nominal_model.fitted(np.maximum(state[:-1], [0.0 if n.startswith("damping")
                                                             else -np.inf for n in names[:-1]]))
        stance = model.stance(state[-1], t_max_s=1.0)
        if not stance.took_off:
            raise NoTakeoff(stance.reason)
        to = stance.takeoff
        ke = 0.5 * model.total_kg * to.com_vy_mps ** 2
        return np.array([ke / spec.elastic_energy_J(state[-1]), to.com_vy_mps,
                         st.shown(to.stroke)])

    def parts(stop: np.ndarray) -> ModelParts:
        def value(on: frozenset) -> np.ndarray:
            v = start.copy()
            for factor in on:
                v[switched[factor]] = stop[switched[factor]]
            return values(v)
        return ModelParts(value(frozenset()), value(frozenset(FACTORS)),
                          shapley(value, FACTORS))

    try:
        at = parts(end)
        grads = part_gradients(parts, end, at, cov)
    except (NoTakeoff, ValueError) as exc:
        return f"a model between the spec and the fit does not take off ({exc})"
    return LossBudget(lines=budget_lines(measured, at, grads, cov),
                      nominal_charge_given=given is not None)
