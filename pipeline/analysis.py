"""One trial end to end: video → tracks → calibration → kinematics → fit → summary.

:func:`analyse_video` runs the stages and returns a :class:`TrialResult` holding each stage's
output and the ``summary.json`` mapping; writing files is left to the caller
(:func:`pipeline.report.trial.write_trial`).
"""

from __future__ import annotations

import contextlib
import logging
import math
import warnings
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from . import G_MPS2, __version__, columns as col, progress as stages
from .budget import loss_budget
from .calibrate import GRAVITY, CameraCalibration, PlaneCalibration, calibrate_plane
from .capture import READOUTS, RollingShutter, frames_at
from .errors import (FitError, FreeFallError, MeasurementError, PipelineError, PipelineWarning,
                     TrackingError, VideoError, check_argument, located)
from .fit import FitResult, fit, knee_floor_rad, nominal
from .frames.video import open_video
from .frames.writer import VIEWING_FPS
from .geometry import link_lengths
from .kinematics import FLIGHT_FALL_S, Kinematics, measure
from .model.linkage import LinkageResult
from .markers.detect import kind_of
from .robot import BatonSpec, MarkerSetSpec, PrismaticSpec, RobotSpec, default_robot_path
from .summary import (Comparison, Estimate, FitParameters, FitSummary, Gap, NominalModel,
                      NoTakeoff, OutOfPlane, QualityInfo, RobotInfo, ScaleChange, SmootherFit,
                      Takeoff, TrackingInfo, TrialSummary, VideoInfo)
from .timing import (MIN_SPEED_PX, TimingFault, UnresolvedFault, corrected_places, describe,
                     find_faults)
from .tracking import Tracking, Tracks
from .turn import (FLIGHT_FRAMES as TURN_FLIGHT_FRAMES, LARGE_DEG as TURN_LARGE_DEG, Turn,
                   measure_turn, square_on)
from .watchers import Crops, FrameCrops, Overlay, staged_overlay

log = logging.getLogger(__name__)

SPEC_MISMATCH_PERCENT = 15.0
"""A take-off velocity this far (%) from the spec's model draws a warning about the spec."""
CROSS_CHECK_SD = 3.0
"""A cross-check fails where the two sides differ by more than this many of their combined sds
and by more than its own least margin:"""
FREE_FALL_WARN = 0.01
"""... a flight acceleration this far from −g (fraction of g) draws a warning about the frame
rate and the scale, which it bounds together (beyond ``kinematics.FREE_FALL_TOLERANCE`` it
is an error);"""
SCALE_WARN = 0.01
"""... links measured this far (fraction) from the spec's length at a camera file's scale
draw a warning naming both files;"""
TILT_WARN_DEG = 0.5
"""... a flight falling this far from the vertical used (the roll), and beyond
:data:`CROSS_CHECK_SD` of its sd, draws a warning naming where the roll came from (beyond one
sd alone it warned on a level robot's noisy clip of the scene matrix, 1.24 ± 1.09°)."""

__all__ = ["Measured", "TrialResult", "TrackedVideo", "track_video", "analyse_video",
           "analyse_tracks", "measure_tracks", "trial_summary"]


@dataclass(frozen=True, eq=False)
class TrialResult:
    """Everything measured for one trial.

    ``crops`` holds the robot's region of frames around the take-off kept while tracking
    (for the report's strip of frames).
    """

    video: Path
    spec: RobotSpec
    tracks: Tracks
    plane: PlaneCalibration
    kinematics: Kinematics
    fit: FitResult
    nominal: LinkageResult
    summary: TrialSummary = field(repr=False)
    crops: FrameCrops | None = field(default=None, repr=False)

    @property
    def timeseries(self) -> pd.DataFrame:
        """``timeseries.csv``: the kinematics per frame (:class:`~pipeline.kinematics.
        Kinematics`), frames and times counted from the video's first frame, angles in
        degrees (:func:`pipeline.columns.in_output_units`)."""
        return col.on_video_clock(col.in_output_units(self.kinematics.timeseries),
                                  self.summary.video.first_frame_analysed, self.kinematics.fps)

    @property
    def tracks_table(self) -> pd.DataFrame:
        """``tracks.csv``: the markers' positions per frame, frames and times counted from
        the video's first frame (imported tracks in their file's unit: ``x_mm``, ...)."""
        table = self.tracks.table
        if self.tracks.units != "px":
            table = table.rename(columns={col.X_PX: f"x_{self.tracks.units}",
                                          col.Y_PX: f"y_{self.tracks.units}"})
        return col.on_video_clock(table, self.summary.video.first_frame_analysed,
                                  self.kinematics.fps)


@dataclass(frozen=True, eq=False)
class Measured:
    """What the tracks of one trial give: calibration, kinematics, fitted and nominal model."""

    plane: PlaneCalibration
    kinematics: Kinematics
    fit: FitResult
    nominal: LinkageResult
    centre_floor_m: float        # a centre's systematic error the fit was given (m)
    positions_px: np.ndarray = field(repr=False)
    """The positions measured ``(n, 4, 2)``, each at its frame's time (:mod:`pipeline.capture`)."""
    spec: RobotSpec | None = field(default=None, repr=False)
    """The robot as it stood: the spec with its lean from the vertical used (the models' and
    the loss budget's gravity along its axis, :attr:`RobotSpec.lean_rad`)."""
    world_m: np.ndarray | None = field(default=None, repr=False)
    """The joints in metres as measured: put back square-on where the robot turned out of the
    camera's plane (:mod:`pipeline.turn`)."""
    turn: Turn | None = None
    """The robot's turn out of the camera's plane from the release on (``None``: no
    take-off, or too few frames to tell)."""
    turn_corrected: bool = False       # the turn stood out of its sd, and was undone


def measure_tracks(tracks: Tracks, video: Path, spec: RobotSpec, *,
                   camera: CameraCalibration | None = None,
                   exposure_s: float | None = None, gravity: str = GRAVITY[0],
                   drag_per_m: float = 0.0) -> Measured:
    """Calibration, kinematics, model fit and nominal model from tracks (the exposure, unless
    given, from the markers' smear). The stages' errors name ``video``, the tracks' file.
    ``gravity``: where it points (:data:`~pipeline.calibrate.GRAVITY`): ``"flight"`` measures
    the clip again with the world's vertical turned to the flight's fall."""
    if gravity not in GRAVITY:
        raise ValueError(f"measure_tracks: gravity must be one of {', '.join(GRAVITY)}, got "
                         f"{gravity!r}")
    stages.stage("smoothing and fit")
    with located(video):
        m = _measured(tracks, spec, camera, exposure_s, drag_per_m=drag_per_m)
        if gravity == "flight":
            m = _measured(tracks, spec, camera, exposure_s, roll=flight_roll(m),
                          drag_per_m=drag_per_m)
        return m


def flight_roll(m: Measured) -> Estimate:
    """The roll (rad) that turns the world's vertical to the flight's fall, and its sd: the
    one used, turned by the fall's tilt from it (``--gravity flight``)."""
    kin = m.kinematics
    if not kin.took_off:
        raise MeasurementError("--gravity flight measures gravity from the flight, but the "
                               "robot does not take off: leave it out")
    if not math.isfinite(kin.flight_tilt.value):
        raise MeasurementError("--gravity flight measures gravity from the flight, but the clip "
                               "holds too little of it (less than 8 frames free of gaps in the "
                               f"first {FLIGHT_FALL_S * 1e3:g} ms): leave it out")
    return Estimate(m.plane.roll_rad + kin.flight_tilt.value, kin.flight_tilt.sd, "rad")


def check_capture(tracks: Tracks, exposure_s: float | None) -> None:
    """An exposure or a rolling shutter's readout longer than the frame interval is an error
    naming the options (every robot kind's)."""
    if exposure_s is not None and exposure_s > 1.0 / tracks.fps * (1 + 1e-9):
        raise MeasurementError(f"an exposure of {exposure_s * 1e3:g} ms is longer than the "
                               f"frame interval ({1e3 / tracks.fps:g} ms at {tracks.fps:g} "
                               "fps): check --exposure-ms and --fps")
    shutter = tracks.rolling_shutter
    if shutter is not None and shutter.readout_s > 1.0 / tracks.fps * (1 + 1e-9):
        raise MeasurementError(f"a rolling shutter that reads its rows over "
                               f"{shutter.readout_s * 1e3:g} ms is slower than the frame "
                               f"interval ({1e3 / tracks.fps:g} ms at {tracks.fps:g} fps): "
                               "check --rolling-shutter-ms (or the camera file's "
                               "rolling_shutter_ms) and --fps")


def _measured(tracks: Tracks, spec: RobotSpec, camera: CameraCalibration | None,
              exposure_s: float | None, roll: Estimate | None = None,
              drag_per_m: float = 0.0) -> Measured:
    check_capture(tracks, exposure_s)
    pos = tracks.positions_at_frame_times()        # (pipeline.capture)
    world_floor = math.isnan(tracks.centre_floor)
    plane = calibrate_plane(pos, spec, camera=camera,
                            image_size=(tracks.width, tracks.height) if tracks.width else None,
                            pixel_size=tracks.pixel_size,
                            centre_floor=link_floor(pos) if world_floor else tracks.centre_floor)
    if roll is not None:
        plane = replace(plane, roll_rad=roll.value, roll_sd_rad=roll.sd, roll_source="flight")
    standing = np.nanmedian(plane.to_world(pos[:plane.static_frames]), axis=0)
    axis = standing[col.B] - standing[col.F]
    spec = spec.replace(lean_rad=math.atan2(axis[0], axis[1]))     # 0 on the B-F axis's roll
    if exposure_s is None and math.isfinite(tracks.exposure_frames):
        exposure_s = tracks.exposure_frames / tracks.fps
    world = plane.to_world(pos)
    # a centre's systematic error: this tracker's, or (imported tracks) the links' own
    floor0_m = link_floor_m(world) if world_floor else tracks.centre_floor * plane.metres_per_px

    def measured(world: np.ndarray, fitted: FitResult | None = None, floor_m: float = floor0_m
                 ) -> Kinematics:
        return measure(world, fps=tracks.fps, spec=spec, static_frames=plane.static_frames,
                       scale_sd_rel=plane.scale_sd_rel, exposure_s=exposure_s,
                       position_floor_m=floor_m,
                       rise_shape=fitted.foot_rise(knee_stop=spec.knee_stop) if fitted else None,
                       model_takeoff=fitted.model_takeoff() if fitted else None,
                       drag_per_m=drag_per_m)

    def through(world: np.ndarray) -> tuple[Kinematics, FitResult]:
        # the take-off from the foot's rise as a cubic, the model fitted through it, then the
        # take-off again: the lift-off from the rise of the fitted model's foot, weighed with
        # the fitted model's own take-off (see kinematics._fit_takeoff and _with_model)
        kin = measured(world)
        fitted = fit(kin, spec, floor_rad=knee_floor_rad(floor0_m, spec.segment_length_m))
        if kin.took_off and fitted.model.took_off:
            end = int(kin.takeoff_frame) + LINK_FLOOR_FLIGHT_FRAMES
            floor_m = max(floor0_m, link_floor_m(world[:end]))
            kin = measured(world, fitted, floor_m)
        return kin, fitted

    try:
        kin, fitted = through(world)
        if tracks.needs_retiming and kin.stop_frames:
            # the markers' velocities jump at the legs' stops: moved to their frames' times
            # again with each stretch between the stops smoothed on its own (where that
            # cannot be measured, the first pass stands)
            again = tracks.positions_at_frame_times(breaks=kin.stop_frames)
            world_again = plane.to_world(again)
            try:
                kin, fitted = through(world_again)
                pos, world = again, world_again
            except (MeasurementError, FitError):
                pass
    except FreeFallError as exc:
        hint = _rolling_shutter_hint(tracks, lambda pos: measure(
            plane.to_world(pos), fps=tracks.fps, spec=spec, static_frames=plane.static_frames,
            scale_sd_rel=plane.scale_sd_rel, exposure_s=exposure_s, position_floor_m=floor0_m))
        if not hint:
            raise
        raise FreeFallError(f"{exc}, or {hint}", exc.a_mps2, exc.sd_mps2) from None
    # a robot turned out of the camera's plane: measured again square-on (pipeline.turn)
    turn, corrected = None, False
    if kin.took_off:
        turn = measure_turn(world, spec.segment_length_m, kin.release_frame,
                            kin.takeoff_frame + TURN_FLIGHT_FRAMES, tracks.fps,
                            plane.scale_sd_rel)
        if turn is not None and turn.significant(kin.takeoff_frame):
            world, corrected = square_on(world, turn), True
            kin, fitted = through(world)
    if not kin.took_off:
        _check_clip_covers_the_motion(kin, fitted, tracks)
    return Measured(plane, kin, fitted, nominal(spec, kin.charged_angle.value), floor0_m, pos,
                    spec, world, turn, corrected)


SHUTTER_READOUTS = (0.1, 0.2, 0.35, 0.5, 0.7, 1.0)
"""The rolling shutters' readouts tried (in frame intervals) where the CoM does not fall
freely and no shutter was given (:func:`_rolling_shutter_hint`)."""


def _rolling_shutter_hint(tracks: Tracks, measured: Callable[[np.ndarray], Kinematics]) -> str:
    """Where the CoM does not fall freely and no rolling shutter was given: the rolling
    shutter through which the markers fall freely, in words for the error (empty where none
    does, or one was given, or the image's height is not known). The readouts of
    :data:`SHUTTER_READOUTS` are tried either way: the way through which the fall is free at
    the most of them, and the range of those (the fall alone pins the readout only loosely:
    the camera's data sheet gives it)."""
    if tracks.rolling_shutter is not None or not tracks.height:
        return ""
    free: dict[str, list[float]] = {d: [] for d in READOUTS}
    for direction in READOUTS:
        for fraction in SHUTTER_READOUTS:
            shutter = RollingShutter(fraction / tracks.fps, direction)
            try:
                measured(replace(tracks, rolling_shutter=shutter).positions_at_frame_times())
            except PipelineError:
                continue
            free[direction].append(shutter.readout_s)
    direction = max(READOUTS, key=lambda d: len(free[d]))
    if not free[direction]:
        return ""
    lo, hi = (v * 1e3 for v in (min(free[direction]), max(free[direction])))
    span = f"{lo:.2g} ms" if lo == hi else f"{lo:.2g}–{hi:.2g} ms"
    return (f"the camera has a rolling shutter: the markers fall freely as if its rows were "
            f"read {direction} over {span} (give its readout: --rolling-shutter-ms T "
            "--readout top-down|bottom-up)")


LINK_FLOOR_FLIGHT_FRAMES = 30
"""The markers' systematic error is measured from the clip's start to this many frames after
the take-off (the motion whose values are reported)."""


SCALE_CHANGE_FLIGHT_FRAMES = 32
"""The link lengths are followed from the standing robot through the push to this many frames
after the take-off (:func:`scale_change`) ..."""
SCALE_CHANGE_WINDOW = 10
"""... as means over windows of this many frames."""
SCALE_CHANGE_WARN = 0.003
"""A change of the links' measured length by more than this fraction from the standing robot
to any moment of its push or early flight (and by more than three of its sds) means the camera
is not square to the robot's plane (or its lens is not calibrated): a warning that names the
plane photo."""


def scale_change(world: np.ndarray, static_frames: int, takeoff_frame: float) -> ScaleChange:
    """The links are rigid: seen square-on (or through the plane's pose) their lengths in
    metres stay the same whatever the robot's pose and height. A camera looking at the robot's
    plane askew measures them at a scale that changes along the image and differs along and
    across the tilt, so they seem to shrink or grow as the robot opens and rises."""
    lengths = link_lengths(world)
    ok = np.isfinite(lengths).all(axis=1)
    mean = np.where(ok, lengths.mean(axis=1), np.nan)
    stand = mean[:static_frames]
    stand = stand[np.isfinite(stand)]
    end = int(math.floor(takeoff_frame)) + SCALE_CHANGE_FLIGHT_FRAMES \
        if math.isfinite(takeoff_frame) else len(mean)
    if len(stand) < 3:
        return ScaleChange(math.nan, math.nan, -1)
    level = float(stand.mean())
    steps = np.diff(mean)
    steps = steps[np.isfinite(steps)]
    frame_sd = float(np.std(steps) / math.sqrt(2.0)) if len(steps) > 2 else 0.0
    best = ScaleChange(0.0, 0.0, -1)
    n = SCALE_CHANGE_WINDOW
    for k in range(static_frames, min(end, len(mean)) - n + 1, n):
        window = mean[k:k + n]
        window = window[np.isfinite(window)]
        if len(window) < n // 2:
            continue
        change = float(window.mean()) / level - 1.0
        if abs(change) > abs(best.change):
            sd = math.hypot(frame_sd / math.sqrt(len(window)), frame_sd / math.sqrt(len(stand)))
            best = ScaleChange(change, sd / level, k + n // 2)
    return best


def askew(change: ScaleChange) -> bool:
    """Whether a ``calibration.scale_change`` shows a camera not square to the robot's plane
    (:data:`SCALE_CHANGE_WARN`)."""
    return math.isfinite(change.change) and \
        abs(change.change) > max(SCALE_CHANGE_WARN, 3.0 * change.sd)


def link_floor(positions: np.ndarray) -> float:
    """The markers' systematic error (in the positions' unit) as the clip shows it: the links
    are rigid, so their lengths change from frame to frame only by the errors of the two
    centres at their ends (pose-dependent pulls, a smear the model describes less well); the
    RMS change of the four lengths about their means, over the frames where all four joints
    were measured, is √2 times a centre's error. (Of image positions: a camera seen square
    to the robot's plane, as :func:`scale_change` checks.)"""
    lengths = link_lengths(positions)
    lengths = lengths[np.isfinite(lengths).all(axis=1)]
    if len(lengths) < 2:
        return 0.0
    change = lengths - lengths.mean(axis=0)
    return float(np.sqrt(np.mean(change * change) / 2.0))


link_floor_m = link_floor
"""The markers' systematic error in metres, of world positions (:func:`link_floor`)."""


def _check_clip_covers_the_motion(kin: Kinematics, fitted: FitResult, tracks: Tracks) -> None:
    """A clip in which the foot never lifts is a trial without take-off only if the motion
    shows none coming: the model fitted to its knee angle must not leave the ground after the
    clip's last frame."""
    model = fitted.model
    clip_end = (tracks.n_frames - 1) / tracks.fps
    if model.took_off and fitted.release_time.value + model.takeoff.time_s > clip_end:
        raise MeasurementError(
            f"the clip ends ({clip_end:.3f} s) before the take-off that the motion "
            f"shows is coming: the model fitted to the knee angle leaves the ground "
            f"{model.takeoff.time_s * 1e3:.0f} ms after the release, at "
            f"{fitted.release_time.value + model.takeoff.time_s:.3f} s")


EXPOSURE_DISAGREES = 0.02
"""An exposure given by hand that differs from the camera header's by more than this fraction
draws a warning."""


def _exposure(src, given_s: float | None) -> float | None:
    """The exposure to measure with: the user's if given (a warning where it disagrees with
    the camera's header), else the header's, else ``None`` (measured from the smear)."""
    header = src.exposure_s
    if given_s is not None and header is not None and \
            abs(given_s - header) > EXPOSURE_DISAGREES * max(header, 1e-9):
        warnings.warn(f"video {src.path}: --exposure-ms {given_s * 1e3:g} differs from the "
                      f"shutter in the camera's header ({header * 1e3:g} ms); the given one is "
                      "used", PipelineWarning, stacklevel=3)
    if given_s is None and header is not None and header > 1.0 / src.fps * (1 + 1e-9):
        raise MeasurementError(f"{src.path}: the header's shutter ({header * 1e3:g} ms) is "
                               f"longer than the frame interval at {src.fps:g} fps: check "
                               "--fps, or give --exposure-ms")
    return given_s if given_s is not None else header


TIMING_PASSES = 6
"""A clip is tracked again, on the clock mended for the timing faults its motion shows, up
to this many times in all (each pass judges what lies after the faults mended before)."""


def _file_frame(clock: list[int | None], place: int) -> int:
    """The clip's number of the frame at ``place`` on ``clock`` (each decoded frame's
    place)."""
    return next((d for d, p in enumerate(clock) if p == place), place)


class _warnings_kept(contextlib.AbstractContextManager):
    """Keeps the program's warnings (:class:`~pipeline.errors.PipelineWarning`) raised
    inside, for the result's ``summary.json`` (:meth:`into`), and warns them again on the
    way out; other warnings pass as they are."""

    def __enter__(self) -> "_warnings_kept":
        self._catch = warnings.catch_warnings(record=True)
        self.caught = self._catch.__enter__()
        warnings.simplefilter("always", PipelineWarning)
        return self

    def __exit__(self, *exc) -> None:
        self._catch.__exit__(*exc)
        for w in self.caught:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)

    @property
    def messages(self) -> list[str]:
        return list(dict.fromkeys(str(w.message) for w in self.caught
                                  if issubclass(w.category, PipelineWarning)))

    def into(self, result: "TrialResult") -> "TrialResult":
        """``result`` with the warnings so far in its summary."""
        return replace(result, summary=replace(result.summary, warnings=self.messages))


class _held(contextlib.AbstractContextManager):
    """Holds the warnings and log records of the program raised inside, to be replayed (or
    dropped, for a pass that is done again)."""

    def __enter__(self) -> "_held":
        self._warnings = warnings.catch_warnings(record=True)
        self.caught = self._warnings.__enter__()
        warnings.simplefilter("always")
        self.records: list[logging.LogRecord] = []
        handler = logging.Handler()
        handler.emit = self.records.append
        self._logger = logging.getLogger("pipeline")
        self._before = (self._logger.handlers[:], self._logger.propagate)
        self._logger.handlers = [handler]
        self._logger.propagate = False
        return self

    def __exit__(self, *exc) -> None:
        self._logger.handlers, self._logger.propagate = self._before
        self._warnings.__exit__(*exc)
        if exc[0] is not None:            # a failure: what was said before it is told
            self.replay()

    def replay(self) -> None:
        for w in self.caught:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        for record in self.records:
            logging.getLogger(record.name).handle(record)


def _fault_record(fault: TimingFault, frame: int) -> dict:
    """A timing fault for ``summary.json``'s ``video.timing_faults``: the clip's frame
    number, its kind, its shift in frame intervals and what it is in words."""
    return {"frame": frame, "kind": fault.kind, "shift": fault.shift,
            "what": describe(fault, frame)}


@dataclass(frozen=True, eq=False)
class TrackedVideo:
    """A clip tracked on its true clock (:func:`track_video`): the tracks, the robot's region
    of the frames around the take-off, and the exposure to measure with and where it came
    from (``given``, ``camera header`` or ``blur``: ``None``, measured from the smear)."""

    tracks: Tracks
    crops: FrameCrops
    exposure_s: float | None
    exposure_source: str


def _check_video_options(func: str, *, video, fps, backend, polarity, marker_diameter_px,
                         frames, exposure_s, overlay, overlay_fps, progress, decode_threads,
                         points, roi, points_frame=None, marker_colour=None) -> None:
    """The options of :func:`track_video` and :func:`analyse_video` checked, each a
    ``TypeError`` or ``ValueError`` naming it."""
    from .markers.colour import named_colour

    check_argument(func, "marker_colour", marker_colour, "text")
    if marker_colour is not None:
        try:
            named_colour(marker_colour)
        except ValueError as exc:
            raise ValueError(f"{func}: {exc}") from None
    check_argument(func, "video", video, "path", optional=False)
    check_argument(func, "fps", fps, "positive")
    check_argument(func, "marker_diameter_px", marker_diameter_px, "positive")
    check_argument(func, "exposure_s", exposure_s, "number")
    check_argument(func, "overlay", overlay, "path")
    check_argument(func, "overlay_fps", overlay_fps, "positive", optional=False)
    check_argument(func, "progress", progress, "callable")
    check_argument(func, "decode_threads", decode_threads, "count", optional=False)
    check_argument(func, "points", points, dict)
    check_argument(func, "points_frame", points_frame, "number")
    if points_frame is not None and (points_frame != int(points_frame) or points_frame < 0):
        raise ValueError(f"{func}: points_frame must be a frame number >= 0, got "
                         f"{points_frame!r}")
    if backend not in ("auto", "pyav", "opencv"):
        raise ValueError(f"{func}: backend must be 'auto', 'pyav' or 'opencv', got "
                         f"{backend!r}")
    if polarity not in (None, 1, -1, 0):
        raise ValueError(f"{func}: polarity must be +1 (light markers), -1 (dark), 0 "
                         f"(quadrant markers) or None, got {polarity!r}")
    if not (isinstance(frames, tuple) and len(frames) == 2 and isinstance(frames[0], int)
            and (frames[1] is None or isinstance(frames[1], int))):
        raise TypeError(f"{func}: frames must be (start, stop) whole frames (stop may be "
                        f"None), got {frames!r}")
    if roi is not None and not (isinstance(roi, tuple) and len(roi) == 4
                                and all(isinstance(v, int) for v in roi)):
        raise TypeError(f"{func}: roi must be (x0, y0, x1, y1) whole pixels, got {roi!r}")


def track_video(video: str | Path, *, fps: float | None = None, backend: str = "auto",
                polarity: int | None = None, marker_diameter_px: float | None = None,
                frames: tuple[int, int | None] = (0, None), exposure_s: float | None = None,
                overlay: str | Path | None = None, overlay_fps: float = VIEWING_FPS,
                progress: Callable[[int], None] | None = None, check_frame_rate: bool = True,
                decode_threads: int = 2, allow_gaps: bool = False, knees_pass: bool = False,
                points: dict[str, tuple[float, float]] | None = None,
                points_frame: int | None = None,
                roi: tuple[int, int, int, int] | None = None,
                marker_colour: str | None = None,
                rolling_shutter: RollingShutter | None = None) -> TrackedVideo:
    """Track a clip's joint markers on its true clock.

    The clip is tracked on the clock its file gives (the container's timestamps, an image
    sequence's numbers). Where the motion then shows a frame written twice or dropped
    (:mod:`pipeline.timing`), the clip is tracked again on the mended clock — the tracker's
    predictions, and the smears they give, are then right across the fault — and each fault
    is a warning and a record in ``tracks.video["timing_faults"]``; faults the mended clock
    still shows are a :class:`~pipeline.errors.VideoError` naming the frame. ``overlay``, a
    video of the tracked markers, is moved into place once the clip is tracked. The options
    are :func:`analyse_video`'s (``rolling_shutter``: the camera's, which the tracker
    allows for and the tracks then carry).
    """
    check_argument("track_video", "rolling_shutter", rolling_shutter, RollingShutter)
    _check_video_options("track_video", video=video, fps=fps, backend=backend,
                         polarity=polarity, marker_diameter_px=marker_diameter_px,
                         frames=frames, exposure_s=exposure_s, overlay=overlay,
                         overlay_fps=overlay_fps, progress=progress,
                         decode_threads=decode_threads, points=points, roi=roi,
                         points_frame=points_frame, marker_colour=marker_colour)
    if points is not None:                                  # B, A, D, F in either case
        points = {k.upper() if k.upper() in col.JOINTS else k: v for k, v in points.items()}
    if points is not None and set(points) != set(col.JOINTS):
        raise TrackingError(f"--points names {', '.join(sorted(points))}, but tracking without "
                            "a robot spec follows the rhombus's markers B, A, D, F: give each "
                            "of those once")
    with staged_overlay(overlay) as drawn:
        return _track(Path(video), fps=fps, backend=backend, polarity=polarity,
                      marker_diameter_px=marker_diameter_px, frames=frames,
                      exposure_s=exposure_s, overlay_file=drawn, overlay_fps=overlay_fps,
                      progress=progress,
                      check_frame_rate=check_frame_rate, decode_threads=decode_threads,
                      allow_gaps=allow_gaps, knees_pass=knees_pass, points=points, roi=roi,
                      points_frame=points_frame, marker_colour=marker_colour,
                      rolling_shutter=rolling_shutter)


def _track(video: Path, *, fps, backend, polarity, marker_diameter_px, frames, exposure_s,
           overlay_file, overlay_fps, progress, check_frame_rate, decode_threads, allow_gaps,
           knees_pass, points, roi, points_frame=None, marker_colour=None,
           rolling_shutter=None, joints=col.JOINTS, upright=True, links=None,
           foot=None, motion_timing: bool = True, anchored: bool = False) -> TrackedVideo:
    """:func:`track_video`, the overlay written into ``overlay_file`` (each pass anew).
    ``motion_timing=False`` leaves out the timing faults the motion shows (a flight camera's
    few frames per swing of the linkage cannot show them: its container's clock is taken);
    ``anchored``: :class:`~pipeline.tracking.Tracking`'s."""
    stages.stage("tracking")
    start, stop = frames
    with open_video(video, fps=fps, backend=backend, threads=decode_threads,
                    allow_gaps=allow_gaps) as src:
        if check_frame_rate:              # the checks before any work, said whatever follows
            src.check_frame_rate()
        for note in src.notes:
            warnings.warn(note, PipelineWarning, stacklevel=3)
        source = "given" if exposure_s is not None else \
            "camera header" if src.exposure_s is not None else "blur"
        exposure_s = _exposure(src, exposure_s)

    def tracked(places: list[int | None] | None):
        with open_video(video, fps=fps, backend=backend, threads=decode_threads,
                        allow_gaps=allow_gaps, places=places) as src:
            tracking = Tracking(src, polarity=polarity, marker_diameter_px=marker_diameter_px,
                                start=start, stop=stop, knees_pass=knees_pass, points=points,
                                roi=roi, points_frame=points_frame,
                                marker_colour=marker_colour, rolling_shutter=rolling_shutter,
                                joints=joints, upright=upright, links=links, foot=foot,
                                anchored=anchored)
            crops = Crops(tracking)
            consumers: list[Callable] = [crops]
            if progress is not None:
                consumers.insert(0, lambda row: progress(row.number))
            with Overlay(overlay_file, tracking, overlay_fps) if overlay_file else \
                    contextlib.nullcontext() as drawn:
                if drawn is not None:
                    consumers.insert(0, drawn)
                tracks = tracking.run(*consumers)
            return src, tracks, crops

    places: list[int | None] | None = None
    found: list[dict] = []
    for _ in range(TIMING_PASSES):
        with _held() as held:             # a pass tracked again says nothing of its own
            src, tracks, crops = tracked(places)
        clock = src.frame_numbers or list(range(src.decoded_frames or start + tracks.n_frames))
        if src.capture_offsets_s is not None or not motion_timing:
            break     # timestamps that show each frame's jitter are the capture times: they
            #           show a frame dropped too (and the jitter is no fault of the motion)
        try:
            faults = find_faults(tracks.positions())
        except UnresolvedFault as exc:
            where = _file_frame(clock, exc.place + start)
            raise VideoError(f"video {video}: {exc.what.format(where)}: a timing fault that "
                             "cannot be mended (check the capture)") from None
        if not faults:
            break
        found += [_fault_record(f, _file_frame(clock, f.place + start)) for f in faults]
        places = corrected_places(clock, faults, start=start)
    else:
        raise VideoError(f"video {video}: more than {TIMING_PASSES - 1} timing faults one "
                         f"after another (the last: {found[-1]['what']}): check the capture")
    held.replay()
    for f in found:
        warnings.warn(f"video {video}: {f['what']}", PipelineWarning, stacklevel=2)
    if found:
        tracks = replace(tracks, video={**tracks.video, "timing_faults": found})
    if src.capture_offsets_s is not None:
        # the offsets are in the container's seconds: in frame intervals they are the same
        # on the capture clock (--fps scales the container's clock to the capture rate)
        scale = (src.container_fps or src.fps) / src.fps
        tracks = replace(tracks, frame_offsets_s=scale * _place_offsets(
            src.capture_offsets_s, places or src.frame_numbers, start, tracks.n_frames))
    if rolling_shutter is not None:
        tracks = replace(tracks, rolling_shutter=rolling_shutter)
    return TrackedVideo(tracks, crops.crops(), exposure_s, source)


def _place_offsets(offsets: list[float], places: list[int | None] | None, start: int,
                   n: int) -> np.ndarray:
    """Each decoded frame's capture offset (``offsets``) at its place (``places``, ``None``:
    one after the other) among the ``n`` places from ``start`` (0 at a place no frame
    fills)."""
    out = np.zeros(n)
    for d, off in enumerate(offsets):
        p = d if places is None else (places[d] if d < len(places) else None)
        if p is not None and 0 <= p - start < n:
            out[p - start] = off
    return out


def analyse_video(video: str | Path, *, spec: RobotSpec | None = None,
                  camera: CameraCalibration | None = None, fps: float | None = None,
                  backend: str = "auto", polarity: int | None = None,
                  marker_diameter_px: float | None = None, frames: tuple[int, int | None] =
                  (0, None), exposure_s: float | None = None, overlay: str | Path | None = None,
                  overlay_fps: float = VIEWING_FPS, progress: Callable[[int], None] | None = None,
                  check_frame_rate: bool = True, decode_threads: int = 2,
                  allow_gaps: bool = False,
                  points: dict[str, tuple[float, float]] | None = None,
                  points_frame: int | None = None,
                  roi: tuple[int, int, int, int] | None = None,
                  rolling_shutter: RollingShutter | None = None,
                  marker_colour: str | None = None, gravity: str = GRAVITY[0],
                  name: str | None = None, drag_per_m: float = 0.0) -> TrialResult:
    """Analyse one video of a trial: track it (:func:`track_video`), then measure, fit and
    summarise. ``name`` is the trial's (its results folder; default: the video's stem).
    ``drag_per_m``: the CoM's quadratic air drag ``k`` (1/m, a flight camera's measure,
    :mod:`pipeline.flight`): the take-off velocity is fitted to an early flight decelerating
    by it too (0: free fall alone).
    ``rolling_shutter``: the camera's (default: the camera file's, if it gives one): each
    marker is then timed by its row (:mod:`pipeline.capture`). Frames captured at uneven
    times are timed by the container's timestamps whatever the shutter. ``marker_colour``:
    the markers' colour in a colour clip (a name of :data:`~pipeline.markers.colour.COLOURS`
    or ``RRGGBB``; ``None``: found from the first frame, :mod:`pipeline.markers.colour`).
    ``gravity``: where it points, ``"standing"`` (the camera file's roll, else the standing
    robot's B–F axis) or ``"flight"`` (the flight's fall: :func:`measure_tracks`).

    ``decode_threads=1`` keeps the analysis on one core (for batches of trials run side by
    side). ``allow_gaps``: a folder of images whose numbering skips frames is analysed with
    the numbers as the clock (see :func:`~pipeline.frames.video.open_video`). ``points`` (the
    markers' pixel positions in the first frame analysed, or in the clip's frame
    ``points_frame``) and ``roi`` (a search region) are the tracker's
    (:class:`~pipeline.tracking.Tracking`); ``overlay`` a video of the tracked markers to
    write (H.264 playing at ``overlay_fps``), ``progress`` is called once per frame with its
    number. The robot's
    region of the frames around the take-off is kept while tracking (``TrialResult.crops``),
    so the report's strip of frames needs no second pass over the video.

    Raises the stages' :class:`~pipeline.errors.PipelineError` subclasses on bad input or when
    the robot never takes off; nothing is written here but the overlay.
    """
    spec = _spec_or_default("analyse_video", spec)
    check_argument("analyse_video", "camera", camera, CameraCalibration)
    check_argument("analyse_video", "name", name, "text")
    check_argument("analyse_video", "rolling_shutter", rolling_shutter, RollingShutter)
    _check_video_options("analyse_video", video=video, fps=fps, backend=backend,
                         polarity=polarity, marker_diameter_px=marker_diameter_px,
                         frames=frames, exposure_s=exposure_s, overlay=overlay,
                         overlay_fps=overlay_fps, progress=progress,
                         decode_threads=decode_threads, points=points, roi=roi,
                         points_frame=points_frame, marker_colour=marker_colour)
    video = Path(video)
    if points is not None and spec.kind != "markers":      # B, A, D, F in either case
        points = {k.upper() if k.upper() in col.JOINTS else k: v for k, v in points.items()}
    if points is not None and set(points) != set(spec.joints):
        raise TrackingError(f"--points names {', '.join(sorted(points))}, but robot spec "
                            f"{spec.source} ({spec.kind}) has the markers "
                            f"{', '.join(spec.joints)}: give each of those once")
    shutter = rolling_shutter or (camera.rolling_shutter if camera else None)
    with _warnings_kept() as kept, staged_overlay(overlay) as drawn, \
            _spec_hinted(video, spec):
        clip = _track(video, fps=fps, backend=backend, polarity=polarity,
                      marker_diameter_px=marker_diameter_px, frames=frames,
                      exposure_s=exposure_s, overlay_file=drawn, overlay_fps=overlay_fps,
                      progress=progress,
                      check_frame_rate=check_frame_rate, decode_threads=decode_threads,
                      allow_gaps=allow_gaps, knees_pass=getattr(spec, "knee_stop", True) is False,
                      points=points, points_frame=points_frame,
                      roi=roi, marker_colour=marker_colour, rolling_shutter=shutter,
                      joints=spec.joints, upright=spec.kind != "baton",
                      links=tuple(link.between for link in spec.links)
                      if spec.kind == "markers" else None,
                      foot=spec.ground[0] if spec.kind == "markers" else None)
        tracks = replace(clip.tracks, rolling_shutter=shutter)
        if spec.kind != "rhomboid":
            result = _other_kind_result(video, spec, tracks, camera=camera,
                                        exposure_s=clip.exposure_s, gravity=gravity,
                                        start=frames[0], exposure_source=clip.exposure_source,
                                        crops=clip.crops, name=name, drag_per_m=drag_per_m)
            return kept.into(result)
        m = measure_tracks(tracks, video, spec, camera=camera, exposure_s=clip.exposure_s,
                           gravity=gravity, drag_per_m=drag_per_m)
        result = _result(video, spec, tracks, m, frames[0], clip.exposure_source,
                         crops=clip.crops, name=name)
    return kept.into(result)


@contextlib.contextmanager
def _spec_hinted(video: Path, spec):
    """A failed search for the robot says where a spec lies beside the clip that was not the
    one used (another robot, perhaps another kind)."""
    from .markers.detect import RobotNotFound

    try:
        yield
    except RobotNotFound as exc:
        hint = _spec_beside(video, spec, "; ")
        if not hint:
            raise
        raise RobotNotFound(f"{exc}{hint}", exc.frame, exc.candidates, exc.region,
                            exc.joints) from None


def _other_kind_result(video: Path, spec, tracks: Tracks, *, camera, exposure_s, gravity,
                       start: int, exposure_source: str, crops=None, name=None,
                       drag_per_m: float = 0.0) -> TrialResult:
    """The result of a robot other than the rhombus, with its warnings: a robot of two
    markers (:mod:`pipeline.twomarker`) or a marker set (:mod:`pipeline.markerset`, which has
    no model to check the clip's end against)."""
    if spec.kind == "markers":
        from .markerset import (markers_summary as summarised, markers_warnings as warned,
                                measure_markers as measured_of)
        ends_early = None
    else:
        from .twomarker import (check_measured as ends_early, measure_pair as measured_of,
                                pair_summary as summarised, pair_warnings as warned)
    with located(video):
        check_capture(tracks, exposure_s)
    drag = {"drag_per_m": drag_per_m} if drag_per_m else {}     # (a marker set: none)
    m = measured_of(tracks, video, spec, camera=camera, exposure_s=exposure_s, **drag)
    if gravity == "flight":
        m = measured_of(tracks, video, spec, camera=camera, exposure_s=exposure_s,
                        roll=flight_roll(m), **drag)
    if ends_early is not None:
        with located(video):
            ends_early(m)
    summary = summarised(video, spec, tracks, m, frame_offset=start,
                         exposure_source=exposure_source, name=name)
    for message in warned(video, spec, summary, m):
        warnings.warn(message, PipelineWarning, stacklevel=2)
    return TrialResult(video, m.spec, tracks, m.plane, m.kinematics, m.fit, m.nominal, summary,
                       crops)


def _spec_or_default(func: str, spec: RobotSpec | None) -> RobotSpec:
    """``spec``, or the shipped demonstrator's where ``None`` (as the command line)."""
    from .robot import load_robot

    check_argument(func, "spec", spec, (RobotSpec, PrismaticSpec, BatonSpec, MarkerSetSpec))
    return load_robot() if spec is None else spec


def analyse_tracks(path: str | Path, *, spec: RobotSpec | None = None, fmt: str,
                   names: dict[str, str] | None = None,
                   camera: CameraCalibration | None = None, fps: float | None = None,
                   height_px: int | None = None, exposure_s: float | None = None,
                   units: str | None = None, name: str | None = None,
                   min_likelihood: float | None = None,
                   gravity: str = GRAVITY[0]) -> TrialResult:
    """Analyse a trial from tracks another tool digitised (:func:`pipeline.importers.
    read_tracks`, in ``units``: px, mm, cm or m, ``None``: found from the links;
    ``min_likelihood``: DeepLabCut's least likelihood of a point kept, default 0.9): the same
    calibration, kinematics, events and fit as from a video, on the file's clock mended for
    the timing faults its motion shows (a frame repeated or dropped: :mod:`pipeline.timing`,
    each a warning). The exposure is the one given (a file of positions holds none; without
    it the fits take the frames as instants)."""
    from .importers import FORMATS, read_tracks

    spec = _spec_or_default("analyse_tracks", spec)
    func = "analyse_tracks"
    if spec.kind != "rhomboid":
        raise MeasurementError(f"tracks {path}: imported tracks are read for the rhomboid "
                               f"linkage (B, A, D, F); robot spec {spec.source} is "
                               f"{spec.kind}: analyse its video instead")
    check_argument(func, "path", path, "path", optional=False)
    check_argument(func, "camera", camera, CameraCalibration)
    check_argument(func, "fps", fps, "positive")
    check_argument(func, "height_px", height_px, "count")
    check_argument(func, "exposure_s", exposure_s, "number")
    check_argument(func, "names", names, dict)
    check_argument(func, "name", name, "text")
    check_argument(func, "min_likelihood", min_likelihood, "number")
    if fmt not in FORMATS:
        raise ValueError(f"{func}: fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if units not in (None, "px", "mm", "cm", "m"):
        raise ValueError(f"{func}: units must be 'px', 'mm', 'cm', 'm' or None, got {units!r}")
    path = Path(path)
    if camera is not None and fmt == "tracker":
        raise MeasurementError(f"tracks {path}: a Tracker data table is in Tracker's world "
                               "units, not pixels, so a camera file cannot undistort it: "
                               "import the .trk project (pixels) or leave out --camera")
    if camera is not None and camera.rolling_shutter is not None:
        warnings.warn(f"tracks {path}: the camera file's rolling shutter is not applied to "
                      "imported tracks (each position is taken at its row's frame time)",
                      PipelineWarning, stacklevel=2)
    if camera is not None and units not in (None, "px"):
        raise MeasurementError(f"tracks {path}: a camera file undistorts pixels, but the "
                               f"tracks are in {units}: leave out --camera or --units")
    if fmt == "dltdv7" and height_px is None and camera is not None:
        height_px = camera.height_px        # the lower-left origin needs the image's height
    with _warnings_kept() as kept:
        tracks = read_tracks(path, fmt=fmt, names=names, fps=fps, height=height_px,
                             units=units if camera is None else "px",
                             link_length_m=spec.segment_length_m,
                             min_likelihood=min_likelihood)
        tracks = _retimed(tracks, path)
        m = measure_tracks(tracks, path, spec, camera=camera, exposure_s=exposure_s,
                           gravity=gravity)
        result = _result(path, spec, tracks, m, 0,
                         "given" if exposure_s is not None else "none", name=name)
    return kept.into(result)


def _retimed(tracks: Tracks, path: Path) -> Tracks:
    """Imported tracks on the clock mended for the timing faults their motion shows (as
    :func:`track_video` does, without tracking again: each position was digitised on its
    own)."""
    from .importers import missing_runs

    pos, quality = tracks.positions(), tracks.quality()
    rows = list(range(len(pos)))          # the file's row at each place (-1: none)
    found = []
    for _ in range(TIMING_PASSES):
        try:
            faults = find_faults(pos, min_speed=MIN_SPEED_PX * tracks.pixel_size)
        except UnresolvedFault as exc:
            raise MeasurementError(f"tracks {path}: {exc.what.format(rows[exc.place])}: a "
                                   "timing fault that cannot be mended") from None
        if not faults:
            break
        found += [_fault_record(f, rows[f.place]) for f in faults]
        mended = corrected_places(list(range(len(pos))), faults)
        n = max(p for p in mended if p is not None) + 1
        moved, moved_q, moved_rows = np.full((n, 4, 2), np.nan), np.zeros((n, 4)), [-1] * n
        for old, new in enumerate(mended):
            if new is not None:
                moved[new], moved_q[new], moved_rows[new] = pos[old], quality[old], rows[old]
        pos, quality, rows = moved, moved_q, moved_rows
    else:
        raise MeasurementError(f"tracks {path}: more than {TIMING_PASSES - 1} timing faults "
                               f"one after another (the last: {found[-1]['what']})")
    if not found:
        return tracks
    for f in found:
        warnings.warn(f"tracks {path}: {f['what']} (frames on the file's clock)", PipelineWarning,
                      stacklevel=3)
    kept = {f.name: getattr(tracks, f.name) for f in fields(Tracks)
            if f.name not in ("table", "n_frames", "gaps", "video")}
    return Tracks.from_rows(pos, quality, gaps=missing_runs(pos),
                            video={**tracks.video, "timing_faults": found}, **kept)


def _result(video: Path, spec: RobotSpec, tracks: Tracks, m: Measured, start: int,
            exposure_source: str, crops: FrameCrops | None = None,
            name: str | None = None) -> TrialResult:
    """The summary of what was measured (the trial called ``name``, default the video's
    stem), and the warnings it calls for."""
    plane, kin, fitted, nom = m.plane, m.kinematics, m.fit, m.nominal
    summary = trial_summary(video, spec, tracks, m, frame_offset=start,
                            exposure_source=exposure_source, name=name)
    off = summary.measured_vs_model_percent
    off = None if off is None else off.com_vertical_velocity
    if off is not None and abs(off) > SPEC_MISMATCH_PERCENT:
        warnings.warn(f"{video}: the measured take-off velocity is {abs(off):.0f} % "
                      f"{'below' if off < 0 else 'above'} the robot spec's model: does "
                      f"{_spec_named(spec)} describe this robot (masses, springs)?"
                      f"{_spec_beside(video, spec, ' ')}", PipelineWarning, stacklevel=2)
    if not kin.took_off:
        jumps = [name for name, res in (("the spec's model", nom), ("the fitted model",
                                                                    fitted.model))
                 if res.took_off]
        if jumps:
            warnings.warn(f"{video}: the robot's foot never leaves the ground, but "
                          f"{' and '.join(jumps)} would take off: does "
                          f"{_spec_named(spec)} describe this robot (masses, springs)?"
                          f"{_spec_beside(video, spec, ' ')}", PipelineWarning, stacklevel=2)
    if kin.took_off and spec.kind == "rhomboid":
        for marker, a, b, _ in tracks.gaps:
            if marker == "F" and b is not None and a <= kin.takeoff_frame <= b + 1:
                warnings.warn(f"{video}: the foot is hidden in frames {a + start}–{b + start}, "
                              f"through the take-off (frame {summary.takeoff.frame:.1f}): "
                              "its lift is timed from the frames before and after, the knee "
                              "angle and the centre of mass there from the three joints seen "
                              "(the knee angle's sd wider)", PipelineWarning, stacklevel=2)
    apart = _disagreement(kin)
    if abs(apart) > GROUND_REACTION_DISAGREES_SD:
        warnings.warn(f"{video}: the foot leaves the ground {kin.lift_time.value * 1e3:.2f} ms "
                      f"in, but the centre of mass reaches −g (the ground stops pushing) at "
                      f"{kin.ground_reaction_time.value * 1e3:.2f} ± "
                      f"{kin.ground_reaction_time.sd * 1e3:.2f} ms: {abs(apart):.1f} sd apart",
                      PipelineWarning, stacklevel=2)
    apart = _apart(kin.lift_time, fitted.takeoff_time)
    if kin.took_off and abs(apart) > MODEL_DISAGREES_SD:
        warnings.warn(f"{video}: the foot leaves the ground {kin.lift_time.value * 1e3:.2f} ± "
                      f"{kin.lift_time.sd * 1e3:.2f} ms in, but the model fitted to the knee "
                      f"angle at {fitted.takeoff_time.value * 1e3:.2f} ± "
                      f"{fitted.takeoff_time.sd * 1e3:.3f} ms: {abs(apart):.1f} sd apart (the "
                      "take-off reported weighs both; does the linkage model describe this "
                      "robot?)", PipelineWarning, stacklevel=2)
    sc = summary.calibration.scale_change
    if askew(sc) and not (plane.camera is not None and plane.camera.has_plane):
        warnings.warn(f"{video}: the links measure {100 * sc.change:+.2f} ± "
                      f"{100 * sc.sd:.2f} % longer at frame {sc.frame} than standing: the "
                      "camera is not square to the robot's plane (or its lens is not "
                      "calibrated), so one scale does not hold and the take-off velocity is off "
                      "with it; give the plane's pose: analyse calibrate ... --plane "
                      "PHOTO_OF_THE_BOARD_IN_THE_ROBOTS_PLANE", PipelineWarning, stacklevel=2)
    for message in cross_checks(video, spec, plane, kin, m.centre_floor_m):
        warnings.warn(message, PipelineWarning, stacklevel=2)
    turned = summary.quality.out_of_plane
    if turned is not None and turned.takeoff.value > TURN_LARGE_DEG:
        warnings.warn(f"{video}: the robot turned {turned.takeoff.value:.1f} ± "
                      f"{turned.takeoff.sd:.1f}° about its axis out of the camera's plane by the "
                      f"take-off, which opens the knee angle seen by "
                      f"{turned.knee_angle_effect_deg:.2f}°: corrected as if seen from afar, "
                      "which a turn this large does not hold to (its near side looms larger); "
                      "film the robot square-on", PipelineWarning, stacklevel=2)
    misfit = spec_verdict(summary, spec)
    summary = replace(summary, quality=replace(
        summary.quality, spec=f"spec does not fit: {'; '.join(misfit)}" if misfit else "fits"))
    if misfit:
        warnings.warn(f"{video}: {_spec_named(spec)} does not fit this robot: "
                      f"{'; '.join(misfit)}{_spec_beside(video, spec, '; ')}", PipelineWarning,
                      stacklevel=2)
    return TrialResult(video, spec, tracks, plane, kin, fitted, nom, summary, crops)


SPEC_FIT_SD = 3.0
"""A fitted spring parameter is off its spec when it is this many of its sds away, and ..."""
SPEC_ANGLE_DEG = 10.0
"""... (the measured charge against the spec's nominal charge) this many degrees, or ..."""
SPEC_STIFFNESS_FACTOR = 1.5
"""... (stiffness) more than this factor either way: a real spring a little off its spec is
what the loss budget's spring part measures; this far off, the spec is not this robot's."""
SPEC_NATURAL_SD = 5.0
SPEC_NATURAL_DEG = 30.0
"""The fitted natural angle is off its spec, or outside (0°, 180°], this many sds (and, off
its spec, degrees) away: one stroke pins it only loosely (on rendered trials true to their
spec it comes out up to 3.7 reported sds, 24°, off the spec's)."""
UNPINNED_ANGLE_SD_DEG = 45.0
"""The fit leaves the spring unpinned when the natural angle's sd exceeds this ..."""
UNPINNED_STIFFNESS_SD = 0.5
"""... or the stiffness's relative sd this: the spec's masses cannot move as the knees did;
unless the push was filmed in fewer than ..."""
PINNING_FRAMES = 20
"""... this many frames (at 240 fps some 11): then it is no verdict on the spec, and the fit's
sds say how little the frames pin the spring; nor where ..."""
MISFIT_RESIDUAL = 5.0
"""... the fit's RMS residual is at most this many times the knee angle's noise: the model
follows the knee angle, whose noise (a lossy colour clip's chroma, 6 px markers) leaves the
spring unpinned (``tests/test_analyse.py``: a spec 200 g light is far above it, the samples'
own specs and a noisy colour clip's true spec below it)."""


def spec_verdict(s: TrialSummary, spec: RobotSpec) -> list[str]:
    """Why the spec does not describe the robot of this trial (empty: it fits), each with
    the numbers: an efficiency above 1, a fitted natural angle outside (0°, 180°], a fit that
    cannot pin the spring, a fitted spring or a measured charge far off the spec's."""
    out = []
    if s.efficiency is not None and s.efficiency.value > 1.0:
        out.append(f"the efficiency {s.efficiency.value:.3f} ± {s.efficiency.sd:.3f} is above 1 "
                   "(more kinetic energy than the spec's springs store)")
    p = s.fit.parameters
    theta, theta_sd = p.natural_angle.value, p.natural_angle.sd
    k, k_sd = p.stiffness_per_knee.value, p.stiffness_per_knee.sd
    outside = max(-theta, theta - 180.0)
    if outside > max(1.0, SPEC_NATURAL_SD * theta_sd):
        out.append(f"the fitted natural angle {theta:.1f} ± {theta_sd:.1f}° lies outside "
                   "(0°, 180°]")
    unpinned = theta_sd > UNPINNED_ANGLE_SD_DEG or not k > 0 or \
        k_sd > UNPINNED_STIFFNESS_SD * k
    if unpinned:
        push = s.fit.points if s.takeoff is None else s.takeoff.acceleration_time_s * s.video.fps
        misfit = _residual_over_noise(s)
        if push >= PINNING_FRAMES and not misfit <= MISFIT_RESIDUAL:
            residual = f"; its residual {misfit:.3g} times the knee angle's noise" \
                if math.isfinite(misfit) else ""
            out.append(f"the fit cannot pin the spring (stiffness {k:.3g} ± {k_sd:.2g} N m/rad, "
                       f"natural angle {theta:.1f} ± {theta_sd:.1f}°{residual}): the spec's "
                       "masses do not move as the robot did")
    elif abs(theta - spec.natural_angle_deg) > max(SPEC_NATURAL_DEG,
                                                   SPEC_NATURAL_SD * theta_sd):
        out.append(f"the fitted natural angle {theta:.1f} ± {theta_sd:.1f}° is far off the "
                   f"spec's {spec.natural_angle_deg:g}°")
    spec_k = spec.stiffness_per_knee_Nm_per_rad
    if k > 0 and k_sd <= UNPINNED_STIFFNESS_SD * k and \
            abs(math.log(k / spec_k)) > math.log(SPEC_STIFFNESS_FACTOR) and \
            abs(k - spec_k) > SPEC_FIT_SD * k_sd:
        out.append(f"the fitted stiffness {k:.3g} ± {k_sd:.2g} N m/rad is far off the spec's "
                   f"{spec_k:g}")
    if spec.charged_angle_rad is not None:
        charged, charged_sd = s.charged_knee_angle.value, s.charged_knee_angle.sd
        nominal = math.degrees(spec.charged_angle_rad)
        if abs(charged - nominal) > max(SPEC_ANGLE_DEG, SPEC_FIT_SD * charged_sd):
            out.append(f"the measured charged angle {charged:.1f} ± {charged_sd:.1f}° is far "
                       f"off the spec's nominal charge {nominal:g}°")
    return out


def _residual_over_noise(s: TrialSummary) -> float:
    """The fit's RMS residual over the knee angle's measurement noise (its smoother's; NaN
    where either is not known)."""
    smoother = s.quality.smoothers.get("knee_angle")
    if s.fit.rms_residual_deg is None or smoother is None or not smoother.r > 0:
        return math.nan
    return s.fit.rms_residual_deg / math.degrees(math.sqrt(smoother.r))


def _spec_named(spec: RobotSpec) -> str:
    """The spec a trial was analysed with, in words: its file, or the default's."""
    if Path(spec.source) == default_robot_path():
        return "the default robot spec (the shipped demonstrator's)"
    return f"the robot spec {spec.source}"


def _spec_beside(video: Path, spec: RobotSpec, lead: str) -> str:
    """Where a spec lies beside the clip (``<stem>.robot.toml``) and the trial was analysed
    with another: ``lead`` and the option that gives it."""
    video = Path(video)
    beside = video.parent / f"{video.stem if video.suffix else video.name}.robot.toml"
    try:
        if not beside.is_file() or beside.resolve() == Path(spec.source).resolve():
            return ""
    except OSError:
        return ""
    return f"{lead}{beside} lies beside the clip: analyse it with --robot {beside}"


def cross_checks(video: Path, spec: RobotSpec, plane: PlaneCalibration, kin: Kinematics,
                 centre_floor_m: float) -> list[str]:
    """What the clip says against the files it was analysed with, each failure a message:
    the links' length at a camera file's scale against the spec's, the flight's fall
    against g (the scale and the frame rate together) and against the vertical used (the
    roll). Each fails beyond :data:`CROSS_CHECK_SD` combined sds and its own margin."""
    out = []
    camera = plane.camera
    # the standing robot's reference length (:func:`_reference_length`)
    reference = _reference_length(spec)
    if camera is not None and plane.scale_source in ("camera file", "plane photo") and \
            reference is not None:
        measured = plane.link_length_px * plane.metres_per_px
        sd = math.hypot(plane.link_spread / 2.0,
                        math.sqrt(2.0) * centre_floor_m / measured) if measured > 0 else 0.0
        off = measured / reference - 1.0
        if abs(off) > max(SCALE_WARN, CROSS_CHECK_SD * sd):
            where = "" if plane.scale_source == "camera file" else " (its plane photo)"
            what = {"rhomboid": "the links measure", "baton": "the rod measures",
                    "prismatic": "the charged B-F distance measures",
                    "markers": "the rigid link measures"}[spec.kind]
            out.append(f"{video}: at the scale of camera file {camera.source}{where} {what} "
                       f"{measured:.4f} m, {100 * abs(off):.1f} ± {100 * sd:.1f} % "
                       f"{'longer' if off > 0 else 'shorter'} than robot spec "
                       f"{spec.source}'s {reference:g} m: one of the two is off, "
                       "and the take-off velocity with it (the efficiency twice as much)")
    if not kin.took_off:
        return out
    a, a_sd = kin.flight_com_ay.value, kin.flight_com_ay.sd
    miss = abs(a + kin.flight_fall_mps2)
    if math.isfinite(miss) and miss > max(FREE_FALL_WARN * G_MPS2, CROSS_CHECK_SD * a_sd):
        out.append(f"{video}: after the take-off the centre of mass accelerates at {a:+.2f} ± "
                   f"{a_sd:.2f} m/s², {100 * miss / G_MPS2:.1f} % off free fall "
                   f"(−{kin.flight_fall_mps2:.2f}"
                   f"{' with the air drag' if kin.flight_fall_mps2 != G_MPS2 else ''}): the "
                   "frame rate (--fps) or the scale is off (a scale error goes one to one into "
                   "the take-off velocity)")
    tilt, tilt_sd = math.degrees(kin.flight_tilt.value), math.degrees(kin.flight_tilt.sd)
    if math.isfinite(tilt) and abs(tilt) > max(TILT_WARN_DEG, CROSS_CHECK_SD * tilt_sd):
        source = f"camera file {camera.source}" if plane.roll_source == "camera file" else \
            plane.roll_source
        out.append(f"{video}: in flight the centre of mass falls {abs(tilt):.2f} ± "
                   f"{tilt_sd:.2f}° {'right' if tilt > 0 else 'left'} of the vertical used "
                   f"(a roll of {math.degrees(plane.roll_rad):.2f}° from {source}): the "
                   "robot leans or stands on a slope, or the roll is off, and every velocity "
                   "leans with it (--gravity flight takes the vertical from the flight)")
    return out


def _reference_length(spec) -> float | None:
    """The length (m) the standing robot's calibration measured in pixels: the rhombus's
    links, a baton's rod, a hopper's charged B–F distance, a marker set's first rigid link
    (``None`` where the spec gives none)."""
    if spec.kind == "rhomboid":
        return spec.segment_length_m
    if spec.kind == "baton":
        return spec.rod_length_m
    if spec.kind == "prismatic":
        return spec.charged_length_m
    return next((link.length_m for link in spec.links if link.length_m is not None), None)


MODEL_DISAGREES_SD = 4.0
"""The foot's lift-off and the fitted model's take-off disagree when they lie this many
combined sds apart: a warning (a slow hop's foot, which rises by a tenth of a pixel in ten
frames, comes within 3.5)."""
GROUND_REACTION_DISAGREES_SD = 3.0
"""The foot's lift-off and the ground reaction's end (the CoM reaching −g) disagree when they
lie this many combined sds apart: a warning."""


def _apart(first: Estimate, second: Estimate) -> float:
    """``first − second`` in units of their combined sd (NaN if either is not known)."""
    sd = math.hypot(first.sd, second.sd)
    return (first.value - second.value) / sd if sd > 0 else math.nan


def _disagreement(kin: Kinematics) -> float:
    """(lift-off − ground reaction) in units of their combined sd."""
    return _apart(kin.lift_time, kin.ground_reaction_time)


def _pct(measured: float, model: float) -> float:
    return 100.0 * (measured / model - 1.0) if model else math.nan


def trial_summary(video: Path, spec: RobotSpec, tracks: Tracks, m: Measured, *,
                  frame_offset: int = 0, exposure_source: str = "blur",
                  name: str | None = None) -> TrialSummary:
    """What was measured, as written to ``summary.json`` (times in s from the first frame
    of the video)."""
    plane, kin, fitted, nom = m.plane, m.kinematics, m.fit, m.nominal
    centre_floor_m = m.centre_floor_m
    t0 = frame_offset / kin.fps
    m_t = spec.total_mass_kg
    deg = math.degrees
    stored = spec.elastic_energy_J(kin.charged_angle.value)
    stored_sd = abs(2 * spec.stiffness_per_knee_Nm_per_rad
                    * (spec.natural_angle_rad - kin.charged_angle.value)) * kin.charged_angle.sd
    fit_model = fitted.model.takeoff
    common = dict(
        trial=name or video.stem, program_version=__version__,
        video=video_info(video, tracks, kin.fps, frame_offset),
        robot=robot_info(spec, m.spec),
        charged_knee_angle=kin.charged_angle.in_degrees(),
        stored_energy=Estimate(stored, stored_sd, "J"),
        # the release: where the linkage model fitted to the knee angle starts to move (the
        # whole opening pins it better than its first frames, in which it is hardly seen); the
        # onset of the measured angle alone is the cross-check
        release=fitted.release_time.after(t0),
        release_frame=frame_offset + float(frames_at(fitted.release_time.value,
                                                     tracks.frame_offsets_s, kin.fps)),
        release_onset=kin.release_time.after(t0),
        model=_nominal_model(nom),
        fit=FitSummary(
            parameters=FitParameters(
                stiffness_per_knee=fitted.stiffness_per_knee,
                natural_angle=fitted.natural_angle.in_degrees(),
                damping_per_knee=fitted.damping_per_knee, release=fitted.release_time),
            rms_residual_deg=deg(fitted.rms_residual_rad), points=fitted.n_points,
            converged=fitted.success,
            takeoff_knee_angle_deg=None if fit_model is None else fit_model.knee_angle_deg,
            com_vertical_velocity_mps=None if fit_model is None else fit_model.com_vy_mps),
        calibration=plane.info(
            centre_floor_m=centre_floor_m,
            scale_change=scale_change(m.world_m, plane.static_frames,
                                      kin.takeoff_frame if kin.took_off else math.nan)),
        tracking=tracking_info(tracks, kin.exposure_s, exposure_source),
        quality=QualityInfo(
            knee_difference_deg=kin.knee_difference_deg,
            link_length_spread=plane.link_spread, axis_check_deg=plane.axis_check_deg,
            smoothers=smoother_fits(kin),
            out_of_plane=_out_of_plane(m)),
        classification=kin.classification)
    if not kin.took_off:
        return TrialSummary(
            **common, acceleration_start_time_s=None, takeoff=None, efficiency=None,
            jump_height=None, normalised_jump_height=None, measured_vs_model_percent=None,
            no_takeoff=NoTakeoff(
                reason=kin.no_takeoff_reason,
                max_knee_angle=kin.max_knee_angle.in_degrees(),
                nominal_model=_verdict(nom), fitted_model=_verdict(fitted.model)),
            loss_budget_reason="the robot does not take off")
    measured = measured_takeoff(kin, tracks, plane.roll_sd_rad, {"knee_angle": kin.takeoff_angle
                                                                  .in_degrees()},
                                mass_kg=m_t, stored=Estimate(stored, stored_sd, "J"),
                                length_m=spec.characteristic_length_m,
                                fitted_release=fitted.release_time,
                                fitted_takeoff=fitted.takeoff_time, frame_offset=frame_offset)
    eff, v = measured.efficiency, measured.takeoff.com_vertical_velocity
    stages.stage("loss budget")
    budget = loss_budget(m.spec or spec, fitted, {
        "efficiency": (eff.value, eff.sd), "com_vertical_velocity_mps": (v.value, v.sd),
        "takeoff_knee_angle_deg": (deg(kin.takeoff_angle.value), deg(kin.takeoff_angle.sd))},
        measured_charge_rad=kin.charged_angle.value,
        measured_charge_sd_rad=kin.charged_angle.sd)
    model = nom.takeoff
    return TrialSummary(
        **common, **measured.blocks(),
        measured_vs_model_percent=None if model is None else Comparison(
            com_vertical_velocity=_pct(v.value, model.com_vy_mps),
            efficiency=_pct(eff.value, model.efficiency),
            takeoff_knee_angle=_pct(kin.takeoff_angle.value, model.knee_angle_rad),
            acceleration_time=_pct(measured.acceleration_time_s, model.time_s)),
        loss_budget=None if isinstance(budget, str) else budget,
        loss_budget_reason=budget if isinstance(budget, str) else None)


@dataclass(frozen=True)
class MeasuredTakeoff:
    """The take-off's blocks of ``summary.json`` every robot kind has: the ``takeoff`` block,
    the efficiency, the jump height (and over the robot's length), the acceleration phase and
    the acceleration's start (s from the clip's first frame analysed)."""

    takeoff: Takeoff
    efficiency: Estimate
    jump_height: Estimate
    normalised_jump_height: Estimate
    acceleration_time_s: float
    acceleration_start_time_s: float

    def blocks(self) -> dict:
        """The :class:`TrialSummary` fields these are."""
        return dict(takeoff=self.takeoff, efficiency=self.efficiency,
                    jump_height=self.jump_height,
                    normalised_jump_height=self.normalised_jump_height,
                    acceleration_start_time_s=self.acceleration_start_time_s)


def measured_takeoff(kin: Kinematics, tracks: Tracks, roll_sd_rad: float, stroke: dict, *,
                     mass_kg: float, stored: Estimate, length_m: float,
                     fitted_release: Estimate, fitted_takeoff: Estimate,
                     frame_offset: int) -> MeasuredTakeoff:
    """What the take-off measured, for any kind: ``stroke`` its stroke at the take-off (the
    ``takeoff`` block's field for it: ``knee_angle``, ``spring_length``, ``rod_angle``), the
    velocity vector (:func:`velocity_vector`), the efficiency ½ m v² over ``stored``, the jump
    height v²/2g (and over ``length_m``), the measured parts of the stored energy, and the
    take-off's cross-checks: the foot's lift-off alone, the fitted model's take-off
    (``fitted_takeoff``, whose release ``fitted_release`` starts the acceleration phase), the
    ground reaction's end."""
    t0 = frame_offset / kin.fps
    vector = velocity_vector(kin, roll_sd_rad)
    v, v_sd = vector.vertical.value, vector.vertical.sd
    eff = 0.5 * mass_kg * v * v / stored.value
    eff_sd = eff * math.hypot(2 * v_sd / v, stored.sd / stored.value)
    energy = _takeoff_energy(vector, kin, mass_kg, stored)
    h = v * v / (2 * G_MPS2)
    h_sd = h * 2 * v_sd / v
    acceleration_time = kin.takeoff_time.value - fitted_release.value
    takeoff = Takeoff(
        time=kin.takeoff_time.after(t0),
        frame=frame_offset + float(frames_at(kin.takeoff_time.value, tracks.frame_offsets_s,
                                             kin.fps)),
        **stroke,
        com_vertical_velocity=vector.vertical, com_horizontal_velocity=vector.horizontal,
        com_speed=vector.speed, launch_angle=vector.launch_angle,
        energy_fractions={k: e.value for k, e in energy.items()},
        energy_fractions_sd={k: e.sd for k, e in energy.items()},
        classification=kin.classification, acceleration_time_s=acceleration_time,
        # the take-off: the foot's lift-off (where it starts to rise as the fitted model's
        # foot does) and the fitted model's take-off, weighed by their inverse variances;
        # each is kept, with their distance in sds, and the ground reaction's end
        lift=kin.lift_time.after(t0), model=fitted_takeoff.after(t0),
        lift_vs_model_sd=_apart(kin.lift_time, fitted_takeoff),
        ground_reaction=kin.ground_reaction_time.after(t0),
        lift_vs_ground_reaction_sd=_disagreement(kin),
        com_acceleration_at_takeoff=kin.takeoff_com_ay,
        smoother_com_vertical_velocity=kin.smoother_com_vy,
        flight_com_acceleration=kin.flight_com_ay)
    return MeasuredTakeoff(takeoff, Estimate(eff, eff_sd), Estimate(h, h_sd, "m"),
                           Estimate(h / length_m, h_sd / length_m), acceleration_time,
                           t0 + kin.acceleration_start_time_s)


def smoother_fits(kin: Kinematics) -> dict[str, SmootherFit]:
    """``quality.smoothers``: each smoother's process noise, measurement noise and NIS."""
    return {name: SmootherFit(q=s.q, r=s.r, nis=s.nis) for name, s in kin.smoothers.items()}


def video_info(video: Path, tracks: Tracks, fps: float, frame_offset: int) -> VideoInfo:
    """``summary.json``'s ``video``: the clip, its clock and what its file said."""
    md = tracks.video
    shutter = tracks.rolling_shutter
    return VideoInfo(path=str(video), fps=fps, frames=md.get("frames"),
                     width=tracks.width, height=tracks.height,
                     container_fps=md.get("container_fps"), reader=md.get("backend"),
                     first_frame_analysed=frame_offset, bit_depth=md.get("bit_depth", 8),
                     first_frame_number=md.get("first_frame_number"),
                     header_exposure_s=md.get("header_exposure_s"),
                     missing_frames=md.get("missing_frames", []),
                     repeated_frames=md.get("repeated_frames", []),
                     timing_faults=md.get("timing_faults", []),
                     capture_jitter_sd_s=None if tracks.frame_offsets_s is None else
                     float(np.std(tracks.frame_offsets_s)),
                     rolling_shutter_s=shutter and shutter.readout_s,
                     readout=shutter and shutter.direction)


def robot_info(spec, standing=None) -> RobotInfo:
    """``summary.json``'s ``robot``: the spec, and its lean as it stood (``standing``)."""
    return RobotInfo(name=spec.name, spec=spec.source, total_mass_kg=spec.total_mass_kg,
                     body_mass_fraction=spec.body_mass_fraction,
                     lean_deg=math.degrees((standing or spec).lean_rad), kind=spec.kind)


def tracking_info(tracks: Tracks, exposure_s: float, exposure_source: str) -> TrackingInfo:
    """``summary.json``'s ``tracking``: the markers, the noise, the exposure, the gaps."""
    md = tracks.video
    return TrackingInfo(
        markers="imported" if md.get("imported") else kind_of(tracks.polarity),
        units=tracks.units, marker_diameter_px=2 * tracks.marker_radius_px,
        noise_sigma=tracks.noise_sigma, exposure_s=exposure_s,
        exposure_source=exposure_source,
        gaps=[Gap(marker=m, first=a, last=b, reason=r) for m, a, b, r in tracks.gaps],
        lost=tracks.lost, colour=md.get("colour"),
        colour_weights_bgr=md.get("colour_weights_bgr"), colour_offset=md.get("colour_offset"))


def _out_of_plane(m: Measured) -> OutOfPlane | None:
    """``quality.out_of_plane`` of a trial that took off (``None`` where too few frames told
    the turn)."""
    turn, kin = m.turn, m.kinematics
    if turn is None or not kin.took_off:
        return None
    at = kin.takeoff_frame
    cos = math.cos(math.radians(turn.angle(at).value))
    half = kin.takeoff_angle.value / 2.0
    seen = 2.0 * math.atan(math.tan(half) / cos)   # the knee angle the camera sees
    if not m.turn_corrected:                       # the value measured is the seen one
        seen, half = kin.takeoff_angle.value, math.atan(math.tan(half) * cos)
    flight = at + TURN_FLIGHT_FRAMES
    return OutOfPlane(takeoff=turn.angle(at), flight=turn.angle(flight), flight_frame=flight,
                      corrected=m.turn_corrected,
                      knee_angle_effect_deg=math.degrees(seen - 2.0 * half))


@dataclass(frozen=True)
class VelocityVector:
    """The CoM's take-off velocity as a vector in the world (x across, y up)."""

    horizontal: Estimate          # m/s, + towards +x
    vertical: Estimate            # m/s
    speed: Estimate               # m/s
    launch_angle: Estimate        # deg from the horizontal (+x), anticlockwise


def velocity_vector(kin: Kinematics, roll_sd_rad: float = 0.0) -> VelocityVector:
    """:class:`VelocityVector` from the flight's fits. The angle's sd is the fits' and the
    vertical's (``roll_sd_rad``, where it was measured): a scale error stretches both
    components alike and leaves the direction be. The vertical's sd turns each component
    into the other too."""
    vx, vy = kin.takeoff_com_vx, kin.takeoff_com_vy
    turned = Estimate(vx.value, math.hypot(vx.sd, vy.value * roll_sd_rad), "mps")
    upright = Estimate(vy.value, math.hypot(vy.sd, vx.value * roll_sd_rad), "mps")
    speed = math.hypot(vx.value, vy.value)
    if not speed > 0:
        nan = math.nan
        return VelocityVector(turned, upright, Estimate(nan, nan, "mps"),
                              Estimate(nan, nan, "deg"))
    speed_sd = math.hypot(vx.value * vx.sd, vy.value * vy.sd) / speed
    rel = kin.velocity_scale_sd_rel

    def fit_sd(e: Estimate) -> float:
        return math.sqrt(max(e.sd**2 - (e.value * rel) ** 2, 0.0))

    angle_sd = math.hypot(math.hypot(vy.value * fit_sd(vx), vx.value * fit_sd(vy)) / speed**2,
                          roll_sd_rad)
    return VelocityVector(turned, upright, Estimate(speed, speed_sd, "mps"),
                          Estimate(math.degrees(math.atan2(vy.value, vx.value)),
                                   math.degrees(angle_sd), "deg"))


def _takeoff_energy(vector: VelocityVector, kin: Kinematics, mass_kg: float, stored: Estimate
                    ) -> dict[str, Estimate]:
    """The measured parts of the stored energy at the take-off: the CoM's vertical and
    horizontal kinetic energy and its rise from the charged pose (the rest is the springs'
    residual, the links' motion about the CoM and the losses, which the fitted model splits)."""
    def part(energy_J: float, sd_J: float) -> Estimate:
        frac = energy_J / stored.value
        return Estimate(frac, math.hypot(sd_J / stored.value, frac * stored.sd / stored.value))

    ts, t_to = kin.timeseries, kin.takeoff_time.value
    t = ts[col.T].to_numpy()
    rise = math.nan
    y, y_sd = ts[col.COM_Y].to_numpy(), ts[col.COM_Y + "_sd"].to_numpy()
    ok = np.isfinite(y)
    still = ts["com_y_raw_m"].to_numpy()[:kin.static_frames]
    if ok.sum() > 1 and np.isfinite(still).any():
        rise = float(np.interp(t_to, t[ok], y[ok])) - float(np.nanmean(still))
        rise_sd = float(np.interp(t_to, t[ok], y_sd[ok]))
    out = {}
    for key, v in (("ke_y_com", vector.vertical), ("ke_x_com", vector.horizontal)):
        out[key] = part(0.5 * mass_kg * v.value**2, mass_kg * abs(v.value) * v.sd)
    if math.isfinite(rise):
        out["gpe"] = part(mass_kg * G_MPS2 * rise, mass_kg * G_MPS2 * rise_sd)
    return out


def _nominal_model(nom: LinkageResult) -> NominalModel:
    model = nom.takeoff
    if model is None:       # the spec as given would not leave the ground
        return NominalModel(takeoff_knee_angle_deg=None, com_vertical_velocity_mps=None,
                            efficiency=None, no_takeoff_reason=nom.reason)
    return NominalModel(takeoff_knee_angle_deg=model.knee_angle_deg,
                        com_vertical_velocity_mps=model.com_vy_mps,
                        efficiency=model.efficiency,
                        takeoff_time_after_release_s=model.time_s,
                        jump_height_m=model.jump_height_m,
                        classification=model.classification,
                        energy_fractions=model.energy.fractions(model.stored_energy_J))


def _verdict(res: LinkageResult) -> str:
    """A model's take-off, or why it has none, in words."""
    if res.took_off:
        to = res.takeoff
        return (f"takes off {to.time_s * 1e3:.0f} ms after the release at "
                f"{to.knee_angle_deg:.1f}° and {to.com_vy_mps:.3f} m/s")
    return f"does not take off ({res.reason})"
