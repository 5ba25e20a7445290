"""The analysis of a robot of two markers, B and F: the prismatic hopper (a body and a foot on
a linear spring, :class:`~pipeline.robot.PrismaticSpec`).

The stages are the rhombus's where the measurement needs no linkage: the tracks
(:class:`~pipeline.tracking.Tracking` with the kind's joints), the calibration
(:func:`~pipeline.calibrate.calibrate_pair`: a camera file's scale, or the spec's charged
length), the kinematics (:func:`~pipeline.kinematics.measure` on the kind's stroke, the spring's
length B–F: the release from its onset, the take-off from the foot's lift weighed with the
fitted model's, the take-off velocity vector from the flight's parabola). The model fitted is
the kind's own (:class:`~pipeline.model.prismatic.Hopper`): the stiffness, the damping (kept
where it stands out of its sd, as the linkage's), the release instant and the charged length,
to the measured spring length from the hold through the stance into the early flight. The
efficiency is the CoM's vertical kinetic energy over the spring's energy at the measured
charge, ½k(d − s_c)² with the spec's k; the take-off class is the spring's length at take-off
against its natural length (delayed beyond it: the foot's weight holds the spring stretched).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from . import G_MPS2, __version__, progress as stages
from .calibrate import CameraCalibration, PlaneCalibration, calibrate_pair
from .errors import FitError, MeasurementError, PipelineWarning, located
from .fit import JAC_STEP, KneeData, _exposed, fit_covariance
from .kinematics import Kinematics, ModelTakeoff, measure
from .model.prismatic import Hopper, HopperStance
from .robot import PrismaticSpec
from .summary import (CalibrationInfo, Comparison, Estimate, FitParameters, FitSummary,
                      NominalModel, NoTakeoff, QualityInfo, ScaleChange, SmootherFit, Takeoff,
                      TrialSummary)
from .tracking import Tracks

__all__ = ["HopperFit", "fit_hopper", "measure_hopper", "hopper_summary"]

DAMPING_SHOWN_SD = 2.0
"""The fitted damping is kept where it stands this many of its sds above 0 (else the fit
without it is taken, as the linkage's fit does: a damping fitted to noise pulls the stiffness
and the release along)."""


@dataclass(frozen=True, eq=False)
class HopperFit:
    """The hopper model fitted to the measured spring length: stiffness (N/m), damping
    (N s/m), release instant (s from the clip's start) and charged length (m), the residual,
    the fitted model's stance and its take-off (s from the clip's start, with its sd from the
    parameters' covariance)."""

    stiffness: Estimate
    damping: Estimate
    release_time: Estimate
    charged_length_m: float
    rms_residual_m: float
    n_points: int
    hopper: Hopper = field(repr=False)
    model: HopperStance = field(repr=False)
    takeoff_time: Estimate = Estimate(math.nan, math.nan, "s")
    success: bool = True
    message: str = ""

    def model_takeoff(self) -> ModelTakeoff | None:
        """The fitted model's take-off for :func:`pipeline.kinematics.measure` (its rate is
        the spring's, m/s: the stroke's)."""
        if not self.model.took_off or not math.isfinite(self.takeoff_time.sd):
            return None
        return ModelTakeoff(self.takeoff_time.value, self.takeoff_time.sd,
                            self.model.takeoff.rate_mps)


def _model_lengths(h: Hopper, charged: float, release_s: float, t: np.ndarray) -> np.ndarray:
    """The model's spring length at times ``t``: charged until the release, the stance, then
    the flight's swing from the model's own take-off."""
    tau = t - release_s
    out = np.full(t.shape, float(charged))
    moving = tau > 0
    if not moving.any():
        return out
    end = float(tau.max()) + 1e-4
    stance = h.stance(charged, t_max_s=end)
    on = moving & (tau <= stance.end_s)
    out[on] = stance.solution(tau[on])[0]
    off = moving & (tau > stance.end_s)
    if off.any():
        if stance.took_off:
            to = stance.takeoff
            out[off] = h.flight(to.length_m, to.rate_mps, end - to.time_s)(
                tau[off] - to.time_s)[0]
        else:
            out[off] = stance.solution(np.full(off.sum(), stance.end_s))[0]
    return out


def fit_hopper(kin: Kinematics, spec: PrismaticSpec, *, floor_m: float = 0.0) -> HopperFit:
    """Fit the stiffness, damping, release and charged length of :class:`Hopper` to the
    measured spring length (the frames :meth:`pipeline.fit.KneeData.select` takes: the hold's
    last, the stance, the early flight), each frame averaged over the exposure.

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
                           exposure_s=kin.exposure_s, floor_rad=floor_m)
    noise = max(data.noise_rad, floor_m, 1e-6)
    base = Hopper.from_spec(spec)
    k0 = spec.stiffness_N_per_m
    # the damping's scale: what takes a tenth of the spring's force at the push's speed
    c0 = 0.1 * k0 * math.sqrt(spec.body_kg / k0)
    scale = np.array([1.0, c0, 1.0 / kin.fps, noise])

    def unpack(z: np.ndarray) -> tuple[Hopper, float, float]:
        return (replace(base, stiffness_N_per_m=z[0] * k0, damping_Ns_per_m=max(z[1], 0.0)),
                z[2], z[3])

    def residuals(z: np.ndarray) -> np.ndarray:
        h, release, charged = unpack(z)
        model = _exposed(lambda x: _model_lengths(h, charged, release, x), data.t,
                         data.exposure_s)
        return (model - data.theta) / noise

    def solve(z0: np.ndarray, free: np.ndarray):
        def part(y):
            z = z0.copy()
            z[free] = y
            return residuals(z)
        lo = np.array([0.05, 0.0, -np.inf, 0.0])[free]
        hi = np.array([20.0, np.inf, np.inf, spec.natural_length_m])[free]
        sol = least_squares(part, z0[free], x_scale=scale[free], bounds=(lo, hi),
                            diff_step=JAC_STEP, max_nfev=200)
        z = z0.copy()
        z[free] = sol.x
        return sol, z

    z0 = np.array([1.0, spec.damping_Ns_per_m, data.release_s, data.charged_rad])
    every = np.ones(4, bool)
    sol, z = solve(z0, every)
    try:
        cov = fit_covariance(sol)
    except np.linalg.LinAlgError:
        cov = np.full((4, 4), np.nan)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    if not z[1] > DAMPING_SHOWN_SD * sd[1]:         # no damping shown: the fit without it
        undamped = every.copy()
        undamped[1] = False
        z_start = z.copy()
        z_start[1] = 0.0
        sol_u, z_u = solve(z_start, undamped)
        try:
            cov_u = fit_covariance(sol_u)
            sd_u = np.sqrt(np.maximum(np.diag(cov_u), 0.0))
            sd = np.array([sd_u[0], sd[1], sd_u[1], sd_u[2]])
            cov = np.zeros((4, 4))
            cov[np.ix_(undamped, undamped)] = cov_u
        except np.linalg.LinAlgError:
            pass
        sol, z = sol_u, z_u
    if not sol.success and sol.status <= 0:
        raise FitError(f"the hopper model's fit did not converge ({sol.message})")
    h, release, charged = unpack(z)
    model = h.stance(charged, t_max_s=max(float(data.t[-1] - release), 1e-3) + 0.2)

    def takeoff_time(x: np.ndarray) -> float:
        hx, rx, cx = unpack(x)
        res = hx.stance(cx, t_max_s=1.0)
        return rx + res.takeoff.time_s if res.took_off else math.nan

    t_model, t_sd = math.nan, math.nan
    if model.took_off:
        t_model = release + model.takeoff.time_s
        if np.all(np.isfinite(cov)):
            steps = JAC_STEP * np.maximum(np.abs(z), scale)
            grad = np.array([(takeoff_time(z + np.eye(4)[i] * steps[i]) - t_model) / steps[i]
                             for i in range(4)])
            t_sd = float(np.sqrt(max(grad @ cov @ grad, 0.0)))
    return HopperFit(
        stiffness=Estimate(z[0] * k0, sd[0] * k0, "N_per_m"),
        damping=Estimate(max(z[1], 0.0), sd[1], "Ns_per_m"),
        release_time=Estimate(release, math.hypot(sd[2], 0.0), "s"),
        charged_length_m=float(charged),
        rms_residual_m=float(np.sqrt(np.mean(sol.fun**2))) * noise, n_points=len(data.t),
        hopper=h, model=model, takeoff_time=Estimate(t_model, t_sd, "s"),
        success=bool(sol.success), message=str(sol.message))


@dataclass(frozen=True, eq=False)
class HopperMeasured:
    """What a two-marker robot's tracks give (as :class:`pipeline.analysis.Measured`)."""

    plane: PlaneCalibration
    kinematics: Kinematics
    fit: HopperFit
    nominal: HopperStance
    centre_floor_m: float
    positions_px: np.ndarray = field(repr=False)
    spec: PrismaticSpec | None = field(default=None, repr=False)
    world_m: np.ndarray | None = field(default=None, repr=False)


def measure_hopper(tracks: Tracks, video: Path, spec: PrismaticSpec, *,
                   camera: CameraCalibration | None = None, exposure_s: float | None = None,
                   roll: Estimate | None = None) -> HopperMeasured:
    """Calibration, kinematics, the fitted and the nominal model of a two-marker robot's
    tracks (the exposure, unless given, from the markers' smear); ``roll``: the vertical to
    use instead of the standing one (``--gravity flight``)."""
    stages.stage("smoothing and fit")
    with located(video):
        pos = tracks.positions_at_frame_times()
        plane = calibrate_pair(pos, spec, camera=camera,
                               image_size=(tracks.width, tracks.height) if tracks.width else None,
                               pixel_size=tracks.pixel_size, centre_floor=tracks.centre_floor)
        if roll is not None:
            plane = replace(plane, roll_rad=roll.value, roll_sd_rad=roll.sd,
                            roll_source="flight")
        world = plane.to_world(pos)
        standing = np.nanmedian(world[:plane.static_frames], axis=0)
        axis = standing[0] - standing[1]
        spec = spec.replace(lean_rad=math.atan2(axis[0], axis[1]))
        if exposure_s is None and math.isfinite(tracks.exposure_frames):
            exposure_s = tracks.exposure_frames / tracks.fps
        floor_m = tracks.centre_floor * plane.metres_per_px

        def measured(model: HopperFit | None = None) -> Kinematics:
            return measure(world, fps=tracks.fps, spec=spec, static_frames=plane.static_frames,
                           scale_sd_rel=plane.scale_sd_rel, exposure_s=exposure_s,
                           position_floor_m=floor_m,
                           model_takeoff=model.model_takeoff() if model else None)

        kin = measured()
        fitted = fit_hopper(kin, spec, floor_m=math.sqrt(2.0) * floor_m)
        if kin.took_off and fitted.model.took_off:
            kin = measured(fitted)
        nominal = Hopper.from_spec(spec).stance(kin.charged_angle.value, t_max_s=1.0)
    return HopperMeasured(plane, kin, fitted, nominal, floor_m, pos, spec, world)


def hopper_summary(video: Path, spec: PrismaticSpec, tracks: Tracks, m: HopperMeasured, *,
                   frame_offset: int = 0, exposure_source: str = "blur",
                   name: str | None = None) -> TrialSummary:
    """What was measured of a two-marker robot, as written to ``summary.json``: the
    rhombus's keys where the kind has them, its stroke under its own names
    (``charged_spring_length_m``, ``takeoff.spring_length_m``, ``fit.parameters.
    stiffness_N_per_m`` ...)."""
    from .analysis import (_apart, _pct, _takeoff_energy, robot_info, tracking_info,
                           velocity_vector, video_info)
    from .capture import frames_at

    plane, kin, fitted, nom = m.plane, m.kinematics, m.fit, m.nominal
    t0 = frame_offset / kin.fps
    m_t = spec.total_mass_kg
    charged = kin.charged_angle                   # m: the stroke's charged value
    gap = spec.natural_length_m - charged.value
    stored = spec.elastic_energy_J(charged.value)
    stored_sd = spec.stiffness_N_per_m * abs(gap) * charged.sd
    model_to = nom.takeoff
    fit_to = fitted.model.takeoff
    common = dict(
        trial=name or video.stem, program_version=__version__,
        video=video_info(video, tracks, kin.fps, frame_offset),
        robot=robot_info(spec, m.spec),
        charged_spring_length=Estimate(charged.value, charged.sd, "m"),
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
            takeoff_spring_length_m=None if model_to is None else model_to.length_m),
        fit=FitSummary(
            parameters=FitParameters(stiffness=fitted.stiffness, damping=fitted.damping,
                                     release=fitted.release_time),
            rms_residual_m=fitted.rms_residual_m, points=fitted.n_points,
            converged=fitted.success, takeoff_knee_angle_deg=None,
            com_vertical_velocity_mps=None if fit_to is None else fit_to.com_vy_mps,
            takeoff_spring_length_m=None if fit_to is None else fit_to.length_m),
        calibration=CalibrationInfo(
            scale_m_per_px=plane.scale_m_per_px, scale_source=plane.scale_source,
            roll_deg=math.degrees(plane.roll_rad), roll_source=plane.roll_source,
            roll_sd_deg=math.degrees(plane.roll_sd_rad),
            origin_px=[float(v) for v in plane.origin_px], link_length_px=plane.link_length_px,
            link_spread=0.0, axis_check_deg=None, static_frames=plane.static_frames,
            scale_sd_rel=plane.scale_sd_rel, metres_per_px=plane.metres_per_px,
            camera_file=None if plane.camera is None else plane.camera.source,
            centre_floor_m=m.centre_floor_m,
            scale_change=ScaleChange(change=0.0, sd=0.0, frame=0)),
        tracking=tracking_info(tracks, kin.exposure_s, exposure_source),
        quality=QualityInfo(
            knee_difference_deg=None, link_length_spread=0.0, axis_check_deg=None,
            smoothers={k: SmootherFit(q=s.q, r=s.r, nis=s.nis)
                       for k, s in kin.smoothers.items()}),
        classification=kin.classification)
    if not kin.took_off:
        return TrialSummary(
            **common, acceleration_start_time_s=None, takeoff=None, efficiency=None,
            jump_height=None, normalised_jump_height=None, measured_vs_model_percent=None,
            no_takeoff=NoTakeoff(
                reason=kin.no_takeoff_reason,
                max_spring_length=Estimate(kin.max_knee_angle.value, kin.max_knee_angle.sd, "m"),
                nominal_model=nom.reason or "takes off",
                fitted_model=fitted.model.reason or "takes off"),
            loss_budget_reason="the loss budget is the rhomboid linkage's")
    vector = velocity_vector(kin, plane.roll_sd_rad)
    v, v_sd = vector.vertical.value, vector.vertical.sd
    eff = 0.5 * m_t * v * v / stored
    eff_sd = eff * math.hypot(2 * v_sd / v, stored_sd / stored)
    energy = _takeoff_energy(vector, kin, m_t, Estimate(stored, stored_sd, "J"))
    h = v * v / (2 * G_MPS2)
    h_sd = h * 2 * v_sd / v
    d = spec.characteristic_length_m
    acceleration_time = kin.takeoff_time.value - fitted.release_time.value
    return TrialSummary(
        **common,
        acceleration_start_time_s=t0 + kin.acceleration_start_time_s,
        takeoff=Takeoff(
            time=kin.takeoff_time.after(t0),
            frame=frame_offset + float(frames_at(kin.takeoff_time.value,
                                                 tracks.frame_offsets_s, kin.fps)),
            spring_length=Estimate(kin.takeoff_angle.value, kin.takeoff_angle.sd, "m"),
            com_vertical_velocity=vector.vertical, com_horizontal_velocity=vector.horizontal,
            com_speed=vector.speed, launch_angle=vector.launch_angle,
            energy_fractions={k: e.value for k, e in energy.items()},
            energy_fractions_sd={k: e.sd for k, e in energy.items()},
            classification=kin.classification, acceleration_time_s=acceleration_time,
            lift=kin.lift_time.after(t0), model=fitted.takeoff_time.after(t0),
            lift_vs_model_sd=_apart(kin.lift_time, fitted.takeoff_time),
            ground_reaction=kin.ground_reaction_time.after(t0),
            lift_vs_ground_reaction_sd=_apart(kin.lift_time, kin.ground_reaction_time),
            com_acceleration_at_takeoff=kin.takeoff_com_ay,
            smoother_com_vertical_velocity=kin.smoother_com_vy,
            flight_com_acceleration=kin.flight_com_ay),
        efficiency=Estimate(eff, eff_sd),
        jump_height=Estimate(h, h_sd, "m"),
        normalised_jump_height=Estimate(h / d, h_sd / d),
        measured_vs_model_percent=None if model_to is None else Comparison(
            com_vertical_velocity=_pct(v, model_to.com_vy_mps),
            efficiency=_pct(eff, model_to.efficiency),
            takeoff_spring_length=_pct(kin.takeoff_angle.value, model_to.length_m),
            acceleration_time=_pct(acceleration_time, model_to.time_s)),
        loss_budget_reason="the loss budget is the rhomboid linkage's")


def hopper_warnings(video: Path, spec: PrismaticSpec, s: TrialSummary, m: HopperMeasured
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
                   f"{kin.lift_time.sd * 1e3:.2f} ms in, but the model fitted to the spring's "
                   f"length at {fitted.takeoff_time.value * 1e3:.2f} ± "
                   f"{fitted.takeoff_time.sd * 1e3:.3f} ms: "
                   f"{abs(s.takeoff.lift_vs_model_sd):.1f} sd apart (the take-off reported "
                   "weighs both)")
    if s.efficiency is not None and s.efficiency.value > 1.0:
        out.append(f"{video}: the efficiency {s.efficiency.value:.3f} ± {s.efficiency.sd:.3f} is "
                   f"above 1 (more kinetic energy than robot spec {spec.source}'s spring "
                   "stores): check its stiffness and natural length")
    out += cross_checks(video, spec, m.plane, kin, m.centre_floor_m)
    return out


def check_measured(m: HopperMeasured) -> None:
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


def warn_all(messages: list[str]) -> None:
    for message in messages:
        warnings.warn(message, PipelineWarning, stacklevel=3)

