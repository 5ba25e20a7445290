"""One trial, from its inputs to its folder: the only way a trial is analysed.

A :class:`Trial` is a video (or a file of tracks) with its robot spec, camera file, frame rate,
name and labels; :func:`run_trial` analyses it with the :class:`TrialOptions` of the run and
writes ``DIR/<name>/`` (``summary.json``, the tables, the figures, the report, and
``inputs.json``: the hashes of everything the result depends on: video content, spec, camera
file, frame rate, options, program version). The folder is staged and renamed into place only
when complete, so a folder with a matching ``inputs.json`` is a finished trial, which a rerun
reuses; anything else is redone. The outcome says what became of it (:class:`Outcome`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from . import G_MPS2, __version__, progress as stages
from .frames.writer import VIEWING_FPS
from .errors import PipelineError, PipelineWarning
from .robot import default_robot_path
from .summary import TrialSummary

if TYPE_CHECKING:
    from .analysis import TrialResult
    from .flight import FlightResult
    from .calibrate import CameraCalibration
    from .capture import RollingShutter

__all__ = ["Trial", "TrialOptions", "Outcome", "Heartbeat", "analyse_trial", "run_trial",
           "trial_inputs", "INPUTS_FILE", "TRIAL_FILES"]


INPUTS_FILE = "inputs.json"


OUTPUT_FORMAT = 2
"""The layout of a trial's files, part of what its result depends on: a folder written in an
earlier layout (1: angles in radians in ``timeseries.csv``) is analysed again, never reused."""

TRIAL_FILES = ("summary.json", "timeseries.csv", "tracks.csv", "report.html", INPUTS_FILE)


@dataclass(frozen=True)
class Trial:
    """One trial to analyse, with what it needs (a batch's paths are absolute). ``video`` is
    the trial's input: a video, or, with ``tracks_format``, a file of tracks digitised by
    another tool (:func:`pipeline.analysis.analyse_tracks`; ``names`` gives its joints' names,
    ``units`` their length unit, ``height_px`` the image height of a lower-left origin,
    ``min_likelihood`` the least likelihood of a DeepLabCut point kept).
    ``points``: the markers' pixel positions in the first frame analysed, instead of the
    automatic search (joint name, (x, y))."""

    video: Path
    name: str                      # output folder name (default: the video's stem)
    robot: Path | None = None      # None: the shipped demonstrator
    camera: Path | None = None
    fps: float | None = None
    labels: tuple[tuple[str, str], ...] = ()
    tracks_format: str | None = None
    names: str | None = None
    units: str | None = None       # of imported tracks (None: found from the links)
    height_px: int | None = None   # dltdv7 tracks: the image height
    min_likelihood: float | None = None   # dlc tracks (None: importers.MIN_LIKELIHOOD)
    points: tuple[tuple[str, tuple[float, float]], ...] | None = None
    points_frame: int | None = None    # the clip's frame the points are in (None: the first)
    flight: Path | None = None         # the flight camera's clip of the same jump
    flight_camera: Path | None = None  # the flight camera's file (its lens and plane)

    @property
    def label_text(self) -> str:
        return ", ".join(v if k == "label" else f"{k}={v}" for k, v in self.labels)


@dataclass(frozen=True)
class TrialOptions:
    """Analysis options shared by every trial of a batch."""

    frames: tuple[int, int | None] = (0, None)
    markers: int | None = None
    marker_diameter_px: float | None = None
    exposure_ms: float | None = None
    backend: str = "auto"
    allow_gaps: bool = False
    roi: tuple[int, int, int, int] | None = None
    rolling_shutter_ms: float | None = None     # None: the camera file's, if it gives one
    readout: str | None = None                  # None: the camera file's, else top-down
    marker_colour: str | None = None            # a colour video's markers (None: found)
    gravity: str = "standing"                   # where gravity points (analysis.GRAVITY)

    @property
    def exposure_s(self) -> float | None:
        return None if self.exposure_ms is None else self.exposure_ms * 1e-3

    def rolling_shutter(self, camera: CameraCalibration | None) -> RollingShutter | None:
        """The rolling shutter: the readout time and order given, each else the camera
        file's (the order else top-down); ``None``: a global shutter."""
        from .capture import READOUTS, RollingShutter
        from .errors import CalibrationError

        filed = camera.rolling_shutter if camera is not None else None
        readout_s = self.rolling_shutter_ms * 1e-3 if self.rolling_shutter_ms is not None \
            else (filed.readout_s if filed else None)
        if readout_s is None:
            if self.readout is not None:
                raise CalibrationError("--readout is the order of a rolling shutter's rows: "
                                       "give its readout time too (--rolling-shutter-ms T, or "
                                       "rolling_shutter_ms in the camera file)")
            return None
        return RollingShutter(readout_s, self.readout or (filed.direction if filed
                                                          else READOUTS[0]))


@dataclass
class Outcome:
    """What became of one trial."""

    trial: Trial
    status: str                        # "ok", "failed", or "not run" (the batch stopped)
    reused: bool = False               # an earlier complete result with the same inputs
    summary: TrialSummary | None = None
    error: str = ""
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0
    inputs: dict = field(default_factory=dict)
    search_picture: bytes | None = field(default=None, repr=False)
    """PNG of the first frame's candidate blobs when the robot search failed (written into
    the batch's folder by :func:`run_batch`)."""


def check_regular_files(trial: Trial) -> None:
    """The trial's input is files or a folder, never a FIFO or a device (read, one waits for
    ever and the other never ends): an error naming it, before anything is read."""
    from .frames.highspeed import clip_files
    from .frames.video import check_regular

    try:
        files = [trial.video] if trial.video.is_dir() else clip_files(trial.video)
    except (OSError, PipelineError):
        files = [trial.video]          # (an MRAW without its header fails as its trial)
    for f in files:
        check_regular(f, "tracks" if trial.tracks_format else "video")
    for f, what in ((trial.flight, "flight clip"), (trial.flight_camera, "camera file")):
        if f is not None:
            check_regular(f, what)


FINGERPRINT_BYTES = 1 << 20
"""A clip's quick fingerprint: its size and this many bytes from each end."""


def fingerprint(path: Path) -> tuple:
    """Size and both ends of a clip's files (names and sizes for a folder of images)."""
    from .frames.highspeed import clip_files

    if path.is_dir():
        return tuple(sorted((p.name, p.stat().st_size) for p in path.iterdir() if p.is_file()))
    out = []
    for f in clip_files(path):
        size = f.stat().st_size
        with open(f, "rb") as fh:
            head = fh.read(FINGERPRINT_BYTES)
            fh.seek(max(size - FINGERPRINT_BYTES, 0))
            tail = fh.read(FINGERPRINT_BYTES)
        out.append((size, hashlib.sha256(head + tail).hexdigest()))
    return tuple(out)


# ------------------------------------------------------------------------------------------
# one trial
# ------------------------------------------------------------------------------------------
def file_hash(path: Path) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def video_hash(path: Path) -> str:
    """The clip's content: a folder of numbered images by names and contents, an MRAW clip
    by its header and its frames, else the file."""
    from .frames.highspeed import clip_files

    files = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else \
        clip_files(path)
    if len(files) == 1 and not path.is_dir():
        return file_hash(path)
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode() + b"\0" + file_hash(f).encode())
    return h.hexdigest()


def trial_inputs(trial: Trial, options: TrialOptions) -> dict:
    """Everything the trial's result depends on, hashed (``inputs.json``)."""
    record = {
        "video": str(trial.video),
        "video_sha256": video_hash(trial.video),
        "robot_sha256": file_hash(trial.robot or default_robot_path()),
        "camera_sha256": file_hash(trial.camera) if trial.camera else None,
        "fps": trial.fps,
        "tracks_format": trial.tracks_format,
        "names": trial.names,
        "units": trial.units,
        "height_px": trial.height_px,
        **({"min_likelihood": trial.min_likelihood} if trial.min_likelihood is not None
           else {}),
        "points": None if trial.points is None else dict(trial.points),
        **({"points_frame": trial.points_frame} if trial.points_frame is not None else {}),
        # (a second camera's, where the trial has one)
        **({"flight_sha256": video_hash(trial.flight),
            "flight_camera_sha256": file_hash(trial.flight_camera) if trial.flight_camera
            else None} if trial.flight is not None else {}),
        # an option at its default is left out: results made before it existed still hold
        # (the gravity's default, GRAVITY[0] of pipeline.calibrate)
        "options": {k: v for k, v in dataclasses.asdict(options).items()
                    if not (k == "gravity" and v == "standing")},
        "program_version": __version__,
        "output_format": OUTPUT_FORMAT,
    }
    key = {k: v for k, v in record.items() if k != "video"}   # moving the files is fine
    record["key"] = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()
    return record


def _inputs(trial: Trial, options: TrialOptions) -> dict:
    """:func:`trial_inputs`, a file that cannot be read an error naming it."""
    from .errors import TrackingError
    from .frames.video import check_present

    if trial.tracks_format:
        check_present(trial.video, "tracks", TrackingError)
    else:
        check_present(trial.video)
    try:
        return trial_inputs(trial, options)
    except OSError as exc:
        where = trial.video if not trial.video.exists() else exc.filename or trial.video
        reason = "file not found" if isinstance(exc, FileNotFoundError) else exc.strerror
        raise PipelineError(f"{where}: {reason}") from None


def _complete(folder: Path, key: str) -> TrialSummary | None:
    """The summary of a finished trial folder with this input key, else None."""
    try:
        if json.loads((folder / INPUTS_FILE).read_text()).get("key") != key:
            return None
        if not all((folder / f).is_file() for f in TRIAL_FILES):
            return None
        return TrialSummary.from_dict(json.loads((folder / "summary.json").read_text()))
    except (OSError, ValueError):
        return None


def finished_outcome(trial: Trial, options: TrialOptions, out_dir: Path) -> Outcome | None:
    """The outcome of a trial whose complete result with these inputs is in its folder
    (``None``: none is)."""
    try:
        inputs = trial_inputs(trial, options)
    except (OSError, PipelineError):
        return None
    summary = _complete(out_dir / trial.name, inputs["key"])
    return None if summary is None else Outcome(trial, "ok", summary=summary, inputs=inputs)


def analyse_trial(trial: Trial, options: TrialOptions, out_dir: str | Path, *,
                  inputs: dict | None = None, overlay: Path | None = None,
                  overlay_fps: float = VIEWING_FPS,
                  progress: Callable[[int], None] | None = None, decode_threads: int = 1,
                  wanted: Callable[[], str | None] | None = None) -> TrialResult:
    """Analyse one trial and write ``out_dir/<name>/``: the one path from a trial to its
    folder (:func:`run_trial` for a batch's trial, the command line for one video).

    ``inputs`` is its :func:`trial_inputs` (worked out here where not given), written as
    ``inputs.json``. ``overlay``: a video of the tracked markers to write as well, playing at
    ``overlay_fps`` (left behind only by a run that succeeds); ``progress`` is called once per
    frame tracked, and each stage is told to :mod:`pipeline.progress`'s listener;
    ``decode_threads=1`` keeps the run on one core (trials run side by side); ``wanted`` says
    why the result is no longer wanted (``None``: it is), asked before it is put in place.
    Raises the stages' :class:`~pipeline.errors.PipelineError` on bad input.
    """
    from .analysis import analyse_tracks, analyse_video
    from .calibrate import load_camera
    from .importers import parse_names
    from .output import check_replaceable, discard
    from .report.trial import trial_images, write_trial
    from .robot import load_robot

    out_dir = Path(out_dir)
    check_replaceable(out_dir / trial.name, inputs=[trial.video, trial.robot, trial.camera,
                                                    overlay, trial.flight,
                                                    trial.flight_camera])
    if inputs is None:
        check_regular_files(trial)
        inputs = _inputs(trial, options)
    new_overlay = overlay is not None and not overlay.exists()
    try:
        spec = load_robot(trial.robot)
        camera = load_camera(trial.camera) if trial.camera else None
        flight = None
        if trial.flight is not None:      # first: its drag slows the high-speed clip's flight
            stages.stage("flight")
            flight = _flight(trial, spec, options)
        if trial.tracks_format:
            result = analyse_tracks(trial.video, spec=spec, fmt=trial.tracks_format,
                                    names=parse_names(trial.names), camera=camera,
                                    fps=trial.fps, height_px=trial.height_px,
                                    exposure_s=options.exposure_s, units=trial.units,
                                    name=trial.name, min_likelihood=trial.min_likelihood,
                                    gravity=options.gravity)
        else:
            result = analyse_video(
                trial.video, spec=spec, camera=camera, fps=trial.fps, backend=options.backend,
                polarity=options.markers, marker_diameter_px=options.marker_diameter_px,
                frames=options.frames, exposure_s=options.exposure_s, overlay=overlay,
                overlay_fps=overlay_fps, progress=progress, decode_threads=decode_threads,
                allow_gaps=options.allow_gaps,
                points=None if trial.points is None else dict(trial.points),
                points_frame=trial.points_frame, roi=options.roi,
                rolling_shutter=options.rolling_shutter(camera),
                marker_colour=options.marker_colour, gravity=options.gravity,
                name=trial.name,
                drag_per_m=0.0 if flight is None else _flight_drag(flight))
        extra = {INPUTS_FILE: json.dumps(inputs, indent=2) + "\n"}
        flown = None
        if flight is not None:
            flown = _with_flight(result, trial, flight)
            result, extra["flight.csv"] = flown.result, flown.table_csv
        stages.stage("figures and report")
        images = trial_images(result, backend=options.backend, offset=options.frames[0])
        if flown is not None:
            images["flight"] = flown.png
        write_trial(result, out_dir, images=images, wanted=wanted, extra=extra)
    except BaseException:
        if new_overlay:          # a failed run leaves no overlay of its own behind
            discard(overlay)
        raise
    return result


@dataclass(frozen=True, eq=False)
class _Flown:
    """A trial with its flight camera's clip measured: the result with the flight in its
    summary, the flight's table (CSV) and its figure (PNG)."""

    result: TrialResult
    table_csv: str
    png: bytes


def _flight(trial: Trial, spec, options: TrialOptions) -> FlightResult:
    """The trial's flight camera clip measured (:func:`pipeline.flight.analyse_flight`), its
    warnings said."""
    from .calibrate import load_camera
    from .flight import analyse_flight

    camera = load_camera(trial.flight_camera) if trial.flight_camera else None
    flight = analyse_flight(trial.flight, spec=spec, camera=camera, backend=options.backend)
    for note in flight.warnings:
        warnings.warn(note, PipelineWarning, stacklevel=2)
    return flight


def _flight_drag(flight: FlightResult) -> float:
    """The flight's drag k to put into the high-speed clip's early flight: its fitted k where
    the flight passes its gravity check and k stands above 2 of its sds, else 0 (with a
    warning: a flight that misreads gravity misreads its drag too)."""
    from .flight import GRAVITY_WARN

    tr = flight.trajectory
    k, k_sd = tr.drag_per_m, float(tr.sds[5])
    if abs(tr.gravity_mps2 / G_MPS2 - 1.0) > GRAVITY_WARN or not k > 2.0 * k_sd:
        warnings.warn(f"flight clip {flight.video}: its drag ({k:.4f} ± {k_sd:.4f} /m, the "
                      f"flight falling at {tr.gravity_mps2:.2f} m/s²) is not put into the "
                      "high-speed clip's take-off velocity (gravity off 9.81 m/s² by more "
                      f"than {100 * GRAVITY_WARN:g} %, or a drag not above 2 sd)",
                      PipelineWarning, stacklevel=2)
        return 0.0
    return k


def _with_flight(result: TrialResult, trial: Trial, flight: FlightResult) -> _Flown:
    """The flight put beside the take-off (:func:`pipeline.flight.with_takeoff`): the
    predicted rise v²/2g of the high-speed clip's take-off velocity, the measured rise's
    shortfall from it, the clips' clocks' offset (each shows the take-off)."""
    from .errors import MeasurementError
    from .flight import with_takeoff
    from .report.flight import flight_png

    if result.summary.takeoff is None:
        raise MeasurementError(f"{trial.video}: no take-off in the high-speed clip, so the "
                               f"flight clip {trial.flight} cannot be put beside it")
    summary = with_takeoff(flight.flight_summary(), result.summary)
    flown = dataclasses.replace(result, summary=dataclasses.replace(
        result.summary, flight=summary, warnings=[*result.summary.warnings, *flight.warnings]))
    return _Flown(flown, flight.table.to_csv(index=False), flight_png(flight, flown))


def run_trial(trial: Trial, options: TrialOptions, out_dir: str | Path, *,
              force: bool = False, heartbeat: Heartbeat | None = None) -> Outcome:
    """A batch's trial: analysed into ``out_dir/<name>/`` (:func:`analyse_trial`) unless an
    identical result is there.

    Never raises for a bad trial: the error is in the outcome. Runs on one core (no
    overlapping worker process, single-threaded decoding), as trials run side by side. With
    the ``heartbeat`` of the batch that asked for it, the result is written only while that
    batch runs.
    """
    from .markers.detect import RobotNotFound
    from .report.first_frame import search_picture

    out_dir = Path(out_dir)
    start = time.perf_counter()
    caught: list[str] = []
    try:
        inputs = _inputs(trial, options)
    except PipelineError as exc:         # e.g. an MRAW clip without its header
        return Outcome(trial, "failed", error=str(exc), seconds=time.perf_counter() - start)
    if not force:
        summary = _complete(out_dir / trial.name, inputs["key"])
        if summary is not None:
            return Outcome(trial, "ok", reused=True, summary=summary, inputs=inputs,
                           seconds=time.perf_counter() - start)
    try:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            try:
                result = analyse_trial(trial, options, out_dir, inputs=inputs,
                                       wanted=None if heartbeat is None else heartbeat.gone)
            finally:
                caught = [str(w.message) for w in seen
                          if issubclass(w.category, PipelineWarning)]
        return Outcome(trial, "ok", summary=result.summary, warnings=caught,
                       inputs=inputs, seconds=time.perf_counter() - start)
    except RobotNotFound as exc:       # the picture goes into the batch's folder
        return Outcome(trial, "failed", error=str(exc), warnings=caught, inputs=inputs,
                       seconds=time.perf_counter() - start,
                       search_picture=search_picture(exc))
    except PipelineError as exc:
        error = str(exc)
    except Exception as exc:  # a bug must not take the batch down; it is reported as such
        error = f"{trial.video}: internal error ({type(exc).__name__}: {exc})"
    return Outcome(trial, "failed", error=error, warnings=caught, inputs=inputs,
                   seconds=time.perf_counter() - start)


HEARTBEAT_S = 1.0
"""A running batch touches its heartbeat file this often ..."""


HEARTBEAT_STALE_S = 30.0
"""... and a trial whose batch's heartbeat is this old, or gone, is not written (the command
that asked for it has exited, or was killed)."""


@dataclass(frozen=True, eq=False)
class Heartbeat:
    """A running batch's heartbeat: a file in its ``--out`` holding the batch's token,
    touched every :data:`HEARTBEAT_S` and removed when the command ends (the workers, local
    or on a cluster, see the same folder)."""

    path: Path
    token: str
    _stop: threading.Event = field(default_factory=threading.Event, repr=False,
                                   compare=False)
    _thread: list = field(default_factory=list, repr=False, compare=False)

    def __getstate__(self) -> dict:           # what a worker needs: where, and whose
        return {"path": self.path, "token": self.token}

    def __setstate__(self, state: dict) -> None:
        object.__setattr__(self, "path", state["path"])
        object.__setattr__(self, "token", state["token"])
        object.__setattr__(self, "_stop", threading.Event())
        object.__setattr__(self, "_thread", [])

    def start(self) -> None:
        """Touch the file every :data:`HEARTBEAT_S` from now on, in a thread (started once;
        after a pool's workers are forked, so that none is forked beside it)."""
        if self._thread:
            return

        def touch() -> None:
            while not self._stop.wait(HEARTBEAT_S):
                with contextlib.suppress(OSError):
                    os.utime(self.path)

        thread = threading.Thread(target=touch, name="heartbeat", daemon=True)
        self._thread.append(thread)
        thread.start()

    def gone(self) -> str | None:
        """Why the batch no longer wants results (``None``: it does)."""
        try:
            if self.path.read_text() != self.token:
                return "another batch took over its output folder"
            age = time.time() - self.path.stat().st_mtime
        except OSError:
            return "the batch that asked for it has stopped"
        if age > HEARTBEAT_STALE_S:
            return f"the batch that asked for it has been silent for {age:.0f} s"
        return None


# ------------------------------------------------------------------------------------------
# tables
# ------------------------------------------------------------------------------------------
def spec_key(robot: Path | None) -> str:
    """A spec file's content (its hash; the path where it cannot be read)."""
    try:
        return file_hash(robot or default_robot_path())
    except OSError:
        return str(robot)
