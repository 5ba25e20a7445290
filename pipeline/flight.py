"""The flight from a second, wide camera: the apex of the body's ground clearance and of the CoM,
the flight's gravity and drag, and the robot's tumbling.

A flight camera (an action camera at 120–240 fps, often a fisheye) films the robot from
standing through its apex, small in the frame and smeared. The clip is tracked for B and F
only (:class:`~pipeline.tracking.Tracking` ``anchored``: at a few frames per swing of the
linkage the foot, yanked off the ground, is found where its offset from B puts it). They
suffice: a rhombus's knees lie on average at the middle of B–F (its diagonals bisect each
other), so its CoM, like a two-marker robot's, is fixed by B and F and the mass budget.

* **Take-off**: the foot's lift, fitted with the rise of the spec's model charged as the
  standing robot is (:func:`pipeline.kinematics.takeoff_from_lift`): sub-frame, with its sd.
* **The CoM's flight** is fitted from the take-off on with gravity and quadratic air drag
  free, ``r̈ = −g ŷ − k|ṙ|ṙ`` (:func:`fit_trajectory`): the fitted ``g`` checks the scale and
  the frame rate; the CoM's apex (``ṙ_y = 0``) less its height at take-off is the CoM's
  measured gain, which drag leaves short of ``v²/2g``.
* **B's ground clearance** is the fitted CoM's height plus B's measured offset from the CoM
  (a cubic spline through the frames: the linkage swings in flight); its greatest value and
  when, with sds from the fit's covariance and the markers' noise (Monte Carlo).
* **The scale's share** of the heights' sds: the flight's gravity checks the scale (a camera
  file's plane photo, or the standing robot's length): each height's sd holds the relative
  scale error the fitted gravity allows, its offset from 9.81 m/s² or its sd, the larger.
* **Rotation**: the B–F axis's angle against time, a straight line's slope.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline
from scipy.optimize import least_squares

from . import G_MPS2, columns as col
from .calibrate import (CameraCalibration, PlaneCalibration, _check_image_size, calibrate_plane,
                        static_frame_count)
from .errors import MeasurementError, PipelineWarning
from .kinematics import correlation_factor
from .robot import RobotSpec
from .summary import FlightClipSummary, FlightSummary, TrialSummary
from .tracking import Tracks

__all__ = ["Apex", "Trajectory", "FlightResult", "analyse_flight", "fit_trajectory",
           "with_takeoff"]

GRAVITY_WARN = 0.02
"""A flight whose fitted gravity is off 9.81 m/s² by more than this fraction is warned about:
the scale (the lens) or the frame rate is wrong."""
OUTLIER_SD = 4.0
"""A frame whose CoM lies further than this many robust sds off the fitted flight is left
out of it (a marker measured astray)."""
DRAWS = 200
"""Monte Carlo draws for the sds of B's apex."""
MIN_FLIGHT_FRAMES = 12


@dataclass(frozen=True)
class Apex:
    """An apex: height (m) and time (s after the take-off), each with its sd."""

    height_m: float
    height_sd_m: float
    time_s: float
    time_sd_s: float


@dataclass(frozen=True, eq=False)
class Trajectory:
    """The CoM's fitted flight from ``t0_s`` (clip time): position and velocity there, the
    gravity and the drag ``k`` (1/m), the covariance of those six and the fit's RMS (m)."""

    t0_s: float
    start: np.ndarray                   # x, y (m), vx, vy (m/s) at t0
    gravity_mps2: float
    drag_per_m: float
    covariance: np.ndarray = field(repr=False)
    rms_m: float = math.nan
    frames_used: int = 0
    used: np.ndarray | None = field(default=None, repr=False)
    """Which of the frames given the fit used (the others beyond :data:`OUTLIER_SD`)."""

    @property
    def parameters(self) -> np.ndarray:
        return np.r_[self.start, self.gravity_mps2, self.drag_per_m]

    @property
    def sds(self) -> np.ndarray:
        """The six parameters' sds (:attr:`parameters`' order)."""
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    def __call__(self, t) -> np.ndarray:
        """``(n, 4)``: x, y, vx, vy at clip times ``t`` (≥ t0)."""
        return _flown(self.parameters, self.t0_s, np.atleast_1d(np.asarray(t, float)))

    def apex(self) -> tuple[float, float]:
        """The CoM's apex: its time (clip s) and height (m)."""
        return _apex(self.parameters, self.t0_s)


def _flown(p: np.ndarray, t0: float, t: np.ndarray) -> np.ndarray:
    x0, y0, vx, vy, g, k = p
    end = max(float(t.max()), t0) + 1e-6

    def rhs(_t, s):
        v = math.hypot(s[2], s[3])
        return [s[2], s[3], -k * v * s[2], -g - k * v * s[3]]

    sol = solve_ivp(rhs, (t0, end), [x0, y0, vx, vy], method="DOP853", rtol=1e-10,
                    atol=1e-12, dense_output=True)
    return sol.sol(np.maximum(t, t0)).T


def _apex(p: np.ndarray, t0: float) -> tuple[float, float]:
    x0, y0, vx, vy, g, k = p
    if vy <= 0 or g <= 0:
        return t0, y0

    def rhs(_t, s):
        v = math.hypot(s[2], s[3])
        return [s[2], s[3], -k * v * s[2], -g - k * v * s[3]]

    def top(_t, s):
        return s[3]
    top.terminal, top.direction = True, -1
    sol = solve_ivp(rhs, (t0, t0 + 4 * vy / g + 1.0), [x0, y0, vx, vy], method="DOP853",
                    rtol=1e-10, atol=1e-12, events=top)
    if not len(sol.t_events[0]):         # (no apex: a drag pulling it up, say)
        return math.nan, math.nan
    return float(sol.t_events[0][0]), float(sol.y_events[0][0][1])


def fit_trajectory(t: np.ndarray, com: np.ndarray, t0: float) -> Trajectory:
    """Fit the CoM's flight ``com`` ``(n, 2)`` (m) at clip times ``t`` (all after ``t0``) with
    gravity and quadratic drag free; frames further than :data:`OUTLIER_SD` robust sds off
    the first fit are left out of the second. Raises :class:`MeasurementError` with too few
    frames."""
    ok = np.isfinite(com).all(axis=1)
    if ok.sum() < MIN_FLIGHT_FRAMES:
        raise MeasurementError(f"only {int(ok.sum())} frames of the flight show the robot "
                               f"(need {MIN_FLIGHT_FRAMES})")
    tt, cc = t[ok], com[ok]
    # a drag-free parabola through the frames starts the fit
    tau = tt - t0
    A = np.stack([np.ones_like(tau), tau, -0.5 * tau ** 2], axis=1)
    (y0, vy, g), *_ = np.linalg.lstsq(A, cc[:, 1], rcond=None)
    (x0, vx), *_ = np.linalg.lstsq(A[:, :2], cc[:, 0], rcond=None)
    p0 = np.array([x0, y0, vx, vy, max(g, 1.0), 0.0])

    def residuals(p, keep):
        return (_flown(p, t0, tt[keep])[:, :2] - cc[keep]).ravel()

    keep = np.ones(len(tt), bool)
    for _ in range(3):
        fit = least_squares(residuals, p0, args=(keep,), x_scale=[0.1, 0.1, 1, 1, 1, 0.01],
                            method="lm")
        off = np.linalg.norm(_flown(fit.x, t0, tt)[:, :2] - cc, axis=1)
        # a coordinate's robust sd: the median distance of a 2-D Gaussian is 1.1774 sd
        sd = float(np.median(off[keep])) / 1.1774 + 1e-9
        new = off <= OUTLIER_SD * sd
        if (new == keep).all() or new.sum() < MIN_FLIGHT_FRAMES:
            break
        keep, p0 = new, fit.x
    r = fit.fun
    dof = max(r.size - fit.x.size, 1)
    sigma2 = float(r @ r) / dof
    J = fit.jac
    # the frames' errors correlated from one to the next (each coordinate's): fewer
    # independent frames than fitted
    grow = max(correlation_factor(r[0::2]), correlation_factor(r[1::2]))
    cov = np.linalg.pinv(J.T @ J) * sigma2 * grow
    used = np.zeros(len(t), bool)
    used[np.flatnonzero(ok)[keep]] = True
    return Trajectory(t0, fit.x[:4].copy(), float(fit.x[4]), float(fit.x[5]), cov,
                      math.sqrt(sigma2), int(keep.sum()), used)


@dataclass(frozen=True, eq=False)
class FlightResult:
    """One flight clip's measurement (:func:`analyse_flight`)."""

    video: Path
    spec: RobotSpec
    takeoff_time_s: float           # clip time
    takeoff_sd_s: float
    top_apex: Apex                  # B's ground clearance; time after the take-off
    com_apex: Apex                  # the CoM's gain from take-off to apex; time after it
    com_takeoff_height_m: float
    trajectory: Trajectory
    rotation_rate_degps: float
    rotation_sd_degps: float
    calibration: PlaneCalibration
    tracks: Tracks = field(repr=False)
    exposure_s: float = 0.0
    exposure_source: str = "blur"
    table: pd.DataFrame = field(default=None, repr=False)
    warnings: list[str] = field(default_factory=list)

    @property
    def takeoff_vertical_velocity(self) -> tuple[float, float]:
        """The CoM's vertical velocity at the take-off (m/s) and its sd (the fit's, and g
        times the take-off's)."""
        tr = self.trajectory
        return (float(tr.start[3]), math.hypot(tr.sds[3], tr.gravity_mps2 * self.takeoff_sd_s))

    def flight_summary(self) -> FlightSummary:
        """``summary.json``'s ``flight``."""
        tr = self.trajectory
        vy, vy_sd = self.takeoff_vertical_velocity
        return FlightSummary(
            video=str(self.video),
            top_apex_clearance_m=self.top_apex.height_m,
            top_apex_clearance_sd_m=self.top_apex.height_sd_m,
            top_apex_time_s=self.top_apex.time_s, top_apex_time_sd_s=self.top_apex.time_sd_s,
            com_apex_gain_m=self.com_apex.height_m, com_apex_gain_sd_m=self.com_apex.height_sd_m,
            com_apex_time_s=self.com_apex.time_s, com_apex_time_sd_s=self.com_apex.time_sd_s,
            gravity_mps2=tr.gravity_mps2, gravity_sd_mps2=float(tr.sds[4]),
            drag_per_m=tr.drag_per_m, drag_sd_per_m=float(tr.sds[5]),
            takeoff_time_s=self.takeoff_time_s, takeoff_sd_s=self.takeoff_sd_s,
            com_takeoff_height_m=self.com_takeoff_height_m,
            com_takeoff_vertical_velocity_mps=vy, com_takeoff_vertical_velocity_sd_mps=vy_sd,
            rotation_rate_degps=self.rotation_rate_degps,
            rotation_sd_degps=self.rotation_sd_degps, frames_fitted=tr.frames_used,
            fit_rms_m=tr.rms_m)

    def summary(self, name: str) -> FlightClipSummary:
        """The flight clip's ``summary.json`` (``analyse flight``)."""
        from . import __version__
        from .analysis import robot_info, tracking_info, video_info
        from .summary import ScaleChange

        tracks = self.tracks
        return FlightClipSummary(
            trial=name, program_version=__version__,
            video=video_info(self.video, tracks, tracks.fps, 0),
            robot=robot_info(self.spec), flight=self.flight_summary(),
            calibration=self.calibration.info(
                centre_floor_m=tracks.centre_floor * self.calibration.metres_per_px,
                scale_change=ScaleChange(math.nan, math.nan, -1)),
            tracking=tracking_info(tracks, self.exposure_s, self.exposure_source),
            warnings=list(self.warnings))



def nominal_rise(spec: RobotSpec, charged: float):
    """The foot's rise after the take-off of the linkage's model charged to ``charged`` (rad):
    the shape the flight clip's lift-off is fitted with. Raises
    :class:`MeasurementError` where the model does not leave the ground."""
    from .fit import linkage_foot_rise
    from .model.linkage import Linkage, simulate

    lk = Linkage.from_spec(spec)
    stance = simulate(lk, charged_angle_rad=charged)
    if stance.took_off:
        return linkage_foot_rise(lk, stance, knee_stop=spec.knee_stop)
    raise MeasurementError(f"robot spec {spec.source}: its model charged as the robot stands "
                           "does not leave the ground, so the flight clip's take-off cannot "
                           "be fitted")


def _first_positions(video: Path, spec: RobotSpec, *, fps, backend, polarity,
                     marker_diameter_px, points) -> tuple[np.ndarray, tuple[int, int]]:
    """The robot's markers measured in the clip's first frame ``(J, 2)`` (px): found as the
    take-off's tracker finds them (or at ``points``); and the frames' size."""
    from .frames.video import open_video
    from .tracking import Tracking

    with open_video(video, fps=fps, backend=backend) as src, warnings.catch_warnings():
        warnings.simplefilter("ignore", PipelineWarning)
        tracking = Tracking(src, polarity=polarity, marker_diameter_px=marker_diameter_px,
                            points=points, stop=2)
        return np.asarray(tracking.start_positions, float), (src.width, src.height)


def analyse_flight(video: str | Path, *, spec: RobotSpec,
                   camera: CameraCalibration | None = None, fps: float | None = None,
                   backend: str = "auto", polarity: int | None = None,
                   marker_diameter_px: float | None = None,
                   points: dict[str, tuple[float, float]] | None = None) -> FlightResult:
    """Measure a flight clip (module notes): the robot standing in its first frames, then its
    take-off and flight to past the apex.

    ``camera``: the flight camera's file (a fisheye's lens and the plane's pose; without one
    the image is taken as undistorted and scaled by the robot's own length standing).
    ``points``: the markers' pixel positions in the first frame (else found). Raises
    :class:`MeasurementError` where the clip shows no take-off or too little of the flight.
    """
    from .analysis import _track
    from .geometry import centre_of_mass, raw_series
    from .kinematics import _fit_takeoff, _first_rise

    if spec.kind != "rhomboid":
        raise MeasurementError(f"robot spec {spec.source}: the flight is measured for the "
                               f"rhomboid linkage, not a {spec.kind} robot (its flights are "
                               "not yet rendered and tested)")
    video = Path(video)
    first, size = _first_positions(video, spec, fps=fps, backend=backend, polarity=polarity,
                                   marker_diameter_px=marker_diameter_px, points=points)
    _check_image_size(camera, size)            # (before the clip is tracked)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PipelineWarning)
        tracked = _track(video, fps=fps, backend=backend, polarity=polarity,
                         marker_diameter_px=marker_diameter_px, frames=(0, None),
                         exposure_s=None, overlay_file=None, overlay_fps=30.0, progress=None,
                         check_frame_rate=False, decode_threads=2, allow_gaps=False,
                         knees_pass=not spec.knee_stop,
                         points={"B": tuple(first[0]), "F": tuple(first[3])}, roi=None,
                         joints=("B", "F"), links=(), foot="F", motion_timing=False,
                         anchored=True)
    notes = [str(w.message) for w in caught]
    tracks = tracked.tracks
    n = tracks.n_frames
    pos = tracks.positions()                                  # (n, 2, 2): B, F
    t = np.arange(n) / tracks.fps
    if tracks.frame_offsets_s is not None:
        t = t + tracks.frame_offsets_s
    n_static = static_frame_count(pos, joints=("B", "F"))
    if n_static < 3:
        raise MeasurementError(f"video {video}: the robot stands still for {n_static} frames "
                               "at the start; the flight clip needs at least 3 (from the "
                               "standing robot)")
    # the standing robot: its four markers in the first frame, B and F through the hold
    full = np.repeat(first[None], n_static, axis=0)
    full[:, [0, 3]] = pos[:n_static]
    cal = calibrate_plane(full, spec, camera=camera, image_size=size, static_frames=n_static)
    charged = float(np.nanmedian(raw_series(cal.to_world(full), spec)[spec.stroke.raw_column]))
    world = cal.to_world(pos)                                  # (n, 2, 2)
    mid = 0.5 * (world[:, 0] + world[:, 1])                    # A + D = B + F
    com = centre_of_mass(np.stack([world[:, 0], mid, mid, world[:, 1]], axis=1), spec)
    foot = world[:, 1, 1]
    floor_m = tracks.centre_floor * cal.metres_per_px
    noise = max(float(np.nanstd(foot[:n_static])), floor_m)
    exposure = tracked.exposure_s if tracked.exposure_s is not None else (
        tracks.exposure_frames / tracks.fps if math.isfinite(tracks.exposure_frames) else 0.0)
    if _first_rise(foot, 0.0, 6.0 * noise, n_static) is None:
        raise MeasurementError(f"video {video}: the foot never leaves the ground in the clip")
    try:
        timing = _fit_takeoff(t, foot, noise, n_static - 1,
                              leg_length_m=spec.characteristic_length_m, exposure=exposure,
                              floor_m=floor_m, rise_shape=nominal_rise(spec, charged))
    except MeasurementError as exc:
        raise MeasurementError(f"video {video}: {exc}") from None
    t0, t0_sd = timing.time_s, timing.sd_s
    flying = t > t0 + 0.5 * exposure
    top = int(np.nanargmax(np.where(flying, com[:, 1], -np.inf)))
    down = np.flatnonzero((np.arange(n) > top) & (foot < 6.0 * noise))
    if len(down):                       # the foot back on the ground: the flight is over
        flying &= np.arange(n) < down[0] - 1
    traj = fit_trajectory(t[flying], com[flying], t0)
    fitted = np.flatnonzero(flying)[traj.used]
    t_apex, _ = traj.apex()
    last = t[fitted[-1]] if len(fitted) else -math.inf
    if not t_apex + 2.0 / tracks.fps <= last:
        raise MeasurementError(f"video {video}: the flight's frames end "
                               f"{(last - t0) * 1e3:.0f} ms after the take-off, before the "
                               "apex: a flight clip shows the robot through its apex (and the "
                               "robot in view)")
    noise = max(noise, traj.rms_m)
    inside = np.zeros(n, bool)
    inside[fitted] = True
    measured = _measured(t, world, com, inside, traj, t0, t0_sd, noise, floor_m, video)
    notes += measured.pop("notes")
    return FlightResult(video, spec, t0, t0_sd, trajectory=traj, calibration=cal,
                        tracks=tracks, exposure_s=exposure,
                        exposure_source=tracked.exposure_source, **measured, warnings=notes)


def _measured(t, world, com, flying, traj: Trajectory, t0, t0_sd, noise, floor_m,
              video) -> dict:
    """The apexes, the rotation, the table and the warnings of a measured flight: B's
    offset from the CoM has the noise of two markers' (``noise``, m), each height the
    markers' systematic error ``floor_m`` too."""
    p = traj.parameters
    t_apex, h_apex = traj.apex()
    y0 = float(p[1])
    rng = np.random.default_rng(0)
    draws = rng.multivariate_normal(p, traj.covariance, size=DRAWS, method="eigh")
    # B's offset from the CoM through the flight, a spline through the frames
    seen = flying & np.isfinite(world[:, 0]).all(axis=1) & np.isfinite(com).all(axis=1)
    ts = t[seen]
    offset = world[seen, 0, 1] - com[seen, 1]
    b_noise = math.sqrt(2.0) * noise                  # B's and the CoM's (which F moves) noise
    grid = np.linspace(ts[0], ts[-1], 4000)

    def top(params, off):
        y = _flown(params, t0, grid)[:, 1]
        h = y + CubicSpline(ts, off)(grid)
        k = int(np.argmax(h))
        return grid[k], h[k]

    tb, hb = top(p, offset)
    if not ts[0] < tb < ts[-1]:
        raise MeasurementError(f"video {video}: B is highest at the end of the flight's "
                               "frames: a flight clip shows the robot through its apex")
    tops = np.array([top(d, offset + rng.normal(0.0, b_noise, offset.shape))
                     for d in draws[:50]])
    gains = np.array([(ta - t0, ha - d[1]) for d in draws for ta, ha in [_apex(d, t0)]])
    vy0 = float(p[3])
    # a take-off δ later puts the CoM's take-off height vy·δ higher on the fitted flight
    gain_sd = math.hypot(float(np.std(gains[:, 1])), vy0 * t0_sd)
    # the scale as far as the flight's own gravity vouches for it: off 9.81 m/s² by as much
    # as the fit cannot tell from nothing
    g, g_sd = traj.gravity_mps2, float(traj.sds[4])
    scale_rel = max(abs(g / G_MPS2 - 1.0), g_sd / G_MPS2)
    top_apex = Apex(float(hb), float(np.linalg.norm([np.std(tops[:, 1]), floor_m,
                                                     scale_rel * hb])),
                    float(tb - t0), math.hypot(float(np.std(tops[:, 0])), t0_sd))
    gain = float(h_apex - y0)
    com_apex = Apex(gain, float(np.linalg.norm([gain_sd, math.sqrt(2.0) * floor_m,
                                                scale_rel * gain])),
                    float(t_apex - t0), math.hypot(float(np.std(gains[:, 0])), t0_sd))
    # rotation: the B-F axis's angle against time
    axis = world[:, 0] - world[:, 1]
    angle = np.arctan2(-axis[:, 0], axis[:, 1])                   # anticlockwise from up
    ok = seen & np.isfinite(angle)
    angle[ok] = np.unwrap(angle[ok])
    A = np.stack([np.ones(ok.sum()), t[ok] - t0], axis=1)
    coef, *_ = np.linalg.lstsq(A, angle[ok], rcond=None)
    resid = angle[ok] - A @ coef
    rate_sd = math.sqrt(float(resid @ resid) / max(ok.sum() - 2, 1)
                        / float(((t[ok] - t[ok].mean()) ** 2).sum()) * correlation_factor(resid))
    n = len(t)
    fitted = np.full((n, 2), np.nan)
    fitted[flying] = traj(t[flying])[:, :2]
    table = pd.DataFrame({
        col.FRAME: np.arange(n), col.T: t, "time_after_takeoff_s": t - t0,
        "B_x_m": world[:, 0, 0], "B_y_m": world[:, 0, 1],
        "F_x_m": world[:, 1, 0], "F_y_m": world[:, 1, 1],
        col.COM_X: com[:, 0], col.COM_Y: com[:, 1],
        "com_x_fit_m": fitted[:, 0], "com_y_fit_m": fitted[:, 1], "in_flight_fit": flying})
    out = []
    if abs(g - G_MPS2) > GRAVITY_WARN * G_MPS2:
        out.append(f"video {video}: the flight falls at {g:.2f} ± {g_sd:.2f} m/s², not "
                   f"{G_MPS2} m/s²: check the scale (the camera file, with a fisheye's lens; "
                   "or the robot's length standing) and the frame rate (--fps)")
    return {"top_apex": top_apex, "com_apex": com_apex, "com_takeoff_height_m": y0,
            "rotation_rate_degps": math.degrees(float(coef[1])),
            "rotation_sd_degps": math.degrees(rate_sd), "table": table, "notes": out}


def with_takeoff(flight: FlightSummary, takeoff: TrialSummary) -> FlightSummary:
    """A flight beside the high-speed clip's take-off (``takeoff``, which took off): its
    predicted rise v²/2g (the take-off's jump height), the measured rise's shortfall from it
    with the two sds together (independent cameras), and the flight clip's clock less the
    high-speed clip's (their take-offs put together)."""
    predicted = takeoff.jump_height
    short = predicted.value - flight.com_apex_gain_m
    return dataclasses.replace(
        flight, predicted_com_apex_gain_m=predicted.value,
        predicted_com_apex_gain_sd_m=predicted.sd, apex_gain_shortfall_m=short,
        apex_gain_shortfall_sd_m=math.hypot(predicted.sd, flight.com_apex_gain_sd_m),
        clock_offset_s=flight.takeoff_time_s - takeoff.takeoff.time.value)
