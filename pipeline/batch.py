"""Batches of trials: manifests, parallel or distributed runs, resume, group statistics.

A batch is a list of :class:`Trial` (a video with its robot spec, camera file, frame rate and
free-form labels), given on the command line or by a manifest (:func:`load_manifest`). Each
trial is analysed by :func:`run_trial`, which writes ``DIR/<name>/`` exactly as a single
``analyse VIDEO`` does, plus ``inputs.json``: the hashes of everything the result depends on
(video content, spec, camera file, frame rate, options, program version). The folder is staged
and renamed into place only when complete, so a folder with a matching ``inputs.json`` is a
finished trial and a rerun skips it; anything else is redone.

:func:`run_batch` runs the trials in parallel processes on this machine (each trial on one
core) or on a Dask distributed cluster (``scheduler=ADDRESS``; the workers must see the same
files under the same paths). A trial that fails is recorded with its error and the others go
on. :func:`batch_table` and :func:`group_table` turn the outcomes into ``batch_summary.csv``
and the per-group mean ± sd.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import csv
import dataclasses
import hashlib
import io
import json
import math
import multiprocessing as mp
import os
import signal
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence

import pandas as pd

from . import __version__
from .errors import PipelineError, PipelineWarning, parse_toml, read_text
from .robot import default_robot_path
from .summary import QUANTITIES

__all__ = ["Trial", "TrialOptions", "Outcome", "ManifestError", "load_manifest",
           "trials_from_videos", "run_trial", "run_batch", "batch_table", "group_table",
           "GROUP_METRICS", "INPUTS_FILE"]

INPUTS_FILE = "inputs.json"
HEARTBEAT_FILE = ".analyse-batch"
"""A running batch's heartbeat in its ``--out`` (:class:`Heartbeat`)."""
TRIAL_FILES = ("summary.json", "timeseries.csv", "tracks.csv", "report.html", INPUTS_FILE)
GROUP_METRICS = tuple(q.key for q in QUANTITIES)
"""The ``batch_summary.csv`` columns averaged per group: the headline results
(:data:`pipeline.summary.QUANTITIES`)."""


class ManifestError(PipelineError):
    """A manifest file is invalid."""


@dataclass(frozen=True)
class Trial:
    """One trial to analyse, with what it needs; paths are absolute. ``video`` is the trial's
    input: a video, or, with ``tracks_format``, a file of tracks digitised by another tool
    (:func:`pipeline.analysis.analyse_tracks`; ``names`` gives its joints' names)."""

    video: Path
    name: str                      # output folder name (default: the video's stem)
    robot: Path | None = None      # None: the shipped demonstrator
    camera: Path | None = None
    fps: float | None = None
    labels: tuple[tuple[str, str], ...] = ()
    tracks_format: str | None = None
    names: str | None = None
    units: str | None = None       # of imported tracks (None: found from the links)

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


@dataclass
class Outcome:
    """What became of one trial."""

    trial: Trial
    status: str                        # "ok", "failed", or "not run" (the batch stopped)
    reused: bool = False               # an earlier complete result with the same inputs
    summary: dict | None = None
    error: str = ""
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0
    inputs: dict = field(default_factory=dict)
    search_picture: bytes | None = field(default=None, repr=False)
    """PNG of the first frame's candidate blobs when the robot search failed (written into
    the batch's folder by :func:`run_batch`)."""


# ------------------------------------------------------------------------------------------
# trials and manifests
# ------------------------------------------------------------------------------------------
BATCH_FILES = ("batch_summary.csv", "batch_groups.csv", "batch_report.html", "batch_trials.png",
               "batch_mass_fraction.png")
"""What a batch writes into ``--out`` beside the trials' folders: no trial may take a name."""


def _check_names(trials: Sequence[Trial], source: str) -> None:
    from .output import LOCK_FILE, OWNER_FILE

    seen: dict[str, Path] = {}
    for t in trials:
        if t.name in BATCH_FILES or t.name in (OWNER_FILE, LOCK_FILE):
            raise ManifestError(f"{source}: {t.video}: the name {t.name!r} is one of the batch's "
                                "own files (give the trial another name)")
        if t.name in seen:
            raise ManifestError(f"{source}: {seen[t.name]} and {t.video} would both write "
                                f"'{t.name}/' (give one of them a different name)")
        seen[t.name] = t.video


def trials_from_videos(videos: Iterable[Path], *, robot: Path | None = None,
                       camera: Path | None = None, fps: float | None = None) -> list[Trial]:
    """Trials for videos given on the command line, all with the same spec and camera."""
    trials = [Trial(Path(v).absolute(), Path(v).stem,
                    robot=Path(robot).absolute() if robot else None,
                    camera=Path(camera).absolute() if camera else None, fps=fps)
              for v in videos]
    _check_names(trials, "command line")
    return trials


_TRIAL_KEYS = {"video", "tracks", "format", "names", "units", "name", "robot", "camera", "fps",
               "label", "labels"}


def _trial_from(entry: dict, base: Path, defaults: dict, where: str) -> Trial:
    unknown = set(entry) - _TRIAL_KEYS
    if unknown:
        raise ManifestError(f"{where}: unknown key {sorted(unknown)[0]!r} (known: "
                            f"{', '.join(sorted(_TRIAL_KEYS))})")
    merged = {**defaults, **{k: v for k, v in entry.items() if v not in (None, "")}}
    if not merged.get("video") and not merged.get("tracks"):
        raise ManifestError(f"{where}: missing key 'video' (or 'tracks': a file of tracks "
                            "digitised by another tool, with 'format')")
    if merged.get("video") and merged.get("tracks"):
        raise ManifestError(f"{where}: give either 'video' or 'tracks', not both")
    fmt = merged.get("format")
    if merged.get("tracks"):
        from .importers import FORMATS

        if fmt not in FORMATS:
            raise ManifestError(f"{where}: 'tracks' needs 'format', one of "
                                f"{', '.join(FORMATS)} (got {fmt!r})")
    elif fmt or merged.get("names") or merged.get("units"):
        raise ManifestError(f"{where}: 'format', 'names' and 'units' describe 'tracks', not a "
                            "video")
    units = merged.get("units")
    if units not in (None, "px", "mm", "cm", "m"):
        raise ManifestError(f"{where}: 'units' must be px, mm, cm or m, got {units!r}")

    def path(key):
        value = merged.get(key)
        if value in (None, ""):
            return None
        if not isinstance(value, str):
            raise ManifestError(f"{where}: {key!r} must be a path, got {value!r}")
        p = Path(value).expanduser()
        return (p if p.is_absolute() else base / p).absolute()

    fps = merged.get("fps")
    if fps is not None:
        if isinstance(fps, bool):
            raise ManifestError(f"{where}: 'fps' must be a number, got {fps!r}")
        try:
            fps = float(fps)
        except (TypeError, ValueError):
            raise ManifestError(f"{where}: 'fps' must be a number, got {fps!r}") from None
        if not (math.isfinite(fps) and fps > 0):
            raise ManifestError(f"{where}: 'fps' must be > 0, got {fps!r}")
    labels: list[tuple[str, str]] = []
    if merged.get("label") not in (None, ""):
        labels.append(("label", str(merged["label"])))
    extra = merged.get("labels") or {}
    if not isinstance(extra, dict):
        raise ManifestError(f"{where}: 'labels' must be a table of names and values")
    labels += [(str(k), str(v)) for k, v in extra.items()]
    video = path("video") or path("tracks")
    name = str(merged.get("name") or video.stem)
    if not name or "/" in name or "\\" in name or "\0" in name or name.startswith("."):
        raise ManifestError(f"{where}: 'name' must be a plain folder name, got {name!r}")
    names = merged.get("names")
    if names is not None and not isinstance(names, str):
        raise ManifestError(f"{where}: 'names' must be text like \"B=body,A=knee L,...\", "
                            f"got {names!r}")
    return Trial(video, name, robot=path("robot"), camera=path("camera"), fps=fps,
                 labels=tuple(labels), tracks_format=fmt if merged.get("tracks") else None,
                 names=names, units=units)


def _csv_rows(text: str, path: Path) -> list[tuple[int, dict[str, str]]]:
    """The rows of a CSV manifest with their line numbers, parsed strictly: an unclosed quote,
    or a row whose number of cells differs from the header's, is an error naming its line."""
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    rows, line = [], 1
    try:
        header = next(reader, None)
        if not header or "video" not in [h.strip() for h in header]:
            raise ManifestError(f"manifest {path}: needs a header row with a 'video' column "
                                "and one row per trial")
        header = [h.strip() for h in header]
        while True:
            line = reader.line_num + 1                      # where the next row starts
            cells = next(reader, None)
            if cells is None:
                break
            if not cells or not any(c.strip() for c in cells):
                continue                                    # a blank line
            if len(cells) != len(header):
                raise ManifestError(f"manifest {path}: line {line}: {len(cells)} cells for "
                                    f"{len(header)} columns")
            rows.append((line, dict(zip(header, cells))))
    except csv.Error as exc:
        raise ManifestError(f"manifest {path}: line {line}: not valid CSV ({exc}; an "
                            "unclosed quote?)") from None
    if not rows:
        raise ManifestError(f"manifest {path}: needs a header row with a 'video' column and "
                            "one row per trial")
    return rows


def load_manifest(path: str | Path, *, defaults: dict | None = None) -> list[Trial]:
    """Read a TOML or CSV manifest; relative paths are relative to the manifest's folder.

    TOML::

        [defaults]                 # optional, for every trial
        robot = "robots/demonstrator.toml"
        camera = "camera.toml"
        fps = 1000
        [[trial]]
        video = "t01.mp4"
        label = "baseline"         # and/or labels = {payload = "150 g", at = "body"}
        [[trial]]
        video = "t02.mp4"
        robot = "robots/payload.toml"
        name = "t02-payload"       # output folder (default: the video's stem)
        [[trial]]
        tracks = "t03.trk"         # digitised in Tracker: tracks instead of a video
        format = "trk"             # tracker, trk, dltdv8, dltdv7 or csv
        names = "B=body,A=knee L,D=knee R,F=foot"

    CSV: a header row with ``video`` (or ``tracks`` and ``format``) and optionally ``names,
    name, robot, camera, fps, label``; any other column is a label. Empty cells take the
    defaults.

    ``defaults`` (``robot``, ``camera`` as absolute paths, ``fps``: the command line's) apply
    beneath the manifest's own.
    """
    outer = {k: str(v) if isinstance(v, Path) else v for k, v in (defaults or {}).items()
             if v is not None}
    path = Path(path)
    base = path.absolute().parent
    text = read_text(path, "manifest", ManifestError, encoding="utf-8-sig")
    trials = []
    if path.suffix.lower() == ".csv":
        for i, row in _csv_rows(text, path):
            known = {k: v.strip() if isinstance(v, str) else v for k, v in row.items()
                     if k in _TRIAL_KEYS - {"labels"}}
            labels = {k: v.strip() for k, v in row.items()
                      if k not in _TRIAL_KEYS and v and v.strip()}
            trials.append(_trial_from({**known, "labels": labels}, base, outer,
                                      f"manifest {path}: line {i}"))
    else:
        data = parse_toml(text, f"manifest {path}", ManifestError)
        unknown = set(data) - {"defaults", "trial"}
        if unknown:
            raise ManifestError(f"manifest {path}: unknown key {sorted(unknown)[0]!r} "
                                "(expected [defaults] and [[trial]] tables)")
        defaults = data.get("defaults", {})
        if not isinstance(defaults, dict):
            raise ManifestError(f"manifest {path}: 'defaults' must be a table")
        bad = set(defaults) - (_TRIAL_KEYS - {"video", "tracks", "name"})
        if bad:
            raise ManifestError(f"manifest {path}: [defaults]: unknown key {sorted(bad)[0]!r}")
        entries = data.get("trial", [])
        if not isinstance(entries, list) or not entries:
            raise ManifestError(f"manifest {path}: no [[trial]] tables")
        for i, entry in enumerate(entries, start=1):
            if not isinstance(entry, dict):
                raise ManifestError(f"manifest {path}: trial {i} must be a table")
            trials.append(_trial_from(entry, base, {**outer, **defaults},
                                      f"manifest {path}: trial {i}"))
    _check_names(trials, f"manifest {path}")
    return trials


FINGERPRINT_BYTES = 1 << 20
"""A clip's quick fingerprint: its size and this many bytes from each end."""


def _fingerprint(path: Path) -> tuple:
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


def check_trials(trials: Sequence[Trial]) -> None:
    """Before any work: every trial's input is a file or a folder (never a FIFO or a
    device), and no two trials are the same clip analysed the same way (a trial counted
    twice makes a group's sd shrink and its joint fit narrower than it is), which is an
    error naming both."""
    from .errors import PipelineError
    from .frames.highspeed import clip_files
    from .frames.video import check_regular

    seen: dict[tuple, list[Trial]] = {}
    for t in trials:
        try:
            files = [t.video] if t.video.is_dir() else clip_files(t.video)
        except (OSError, PipelineError):
            files = [t.video]          # (an MRAW without its header fails as its trial)
        for f in files:
            check_regular(f, "tracks" if t.tracks_format else "video")
        try:
            quick = _fingerprint(t.video)
        except (OSError, PipelineError):
            continue                   # unreadable: the trial fails with its own error
        how = (_spec_key(t.robot), t.camera and _spec_key(t.camera), t.fps, t.tracks_format,
               t.names, t.units)
        for earlier in seen.get((quick, how), []):
            if _video_hash(earlier.video) == _video_hash(t.video):
                raise ManifestError(f"trials {earlier.name} ({earlier.video}) and {t.name} "
                                    f"({t.video}) are the same clip analysed the same way: "
                                    "counted twice, a group's sd would shrink; leave one of "
                                    "them out")
        seen.setdefault((quick, how), []).append(t)


# ------------------------------------------------------------------------------------------
# one trial
# ------------------------------------------------------------------------------------------
def _file_hash(path: Path) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _video_hash(path: Path) -> str:
    """The clip's content: a folder of numbered images by names and contents, an MRAW clip
    by its header and its frames, else the file."""
    from .frames.highspeed import clip_files

    files = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else \
        clip_files(path)
    if len(files) == 1 and not path.is_dir():
        return _file_hash(path)
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode() + b"\0" + _file_hash(f).encode())
    return h.hexdigest()


def trial_inputs(trial: Trial, options: TrialOptions) -> dict:
    """Everything the trial's result depends on, hashed (``inputs.json``)."""
    record = {
        "video": str(trial.video),
        "video_sha256": _video_hash(trial.video),
        "robot_sha256": _file_hash(trial.robot or default_robot_path()),
        "camera_sha256": _file_hash(trial.camera) if trial.camera else None,
        "fps": trial.fps,
        "tracks_format": trial.tracks_format,
        "names": trial.names,
        "units": trial.units,
        "options": dataclasses.asdict(options),
        "program_version": __version__,
    }
    key = {k: v for k, v in record.items() if k != "video"}   # moving the files is fine
    record["key"] = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()
    return record


def _complete(folder: Path, key: str) -> dict | None:
    """The summary of a finished trial folder with this input key, else None."""
    try:
        if json.loads((folder / INPUTS_FILE).read_text()).get("key") != key:
            return None
        if not all((folder / f).is_file() for f in TRIAL_FILES):
            return None
        return json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return None


def _finished(trial: Trial, options: TrialOptions, out_dir: Path) -> Outcome | None:
    """The outcome of a trial whose complete result with these inputs is in its folder
    (``None``: none is)."""
    try:
        inputs = trial_inputs(trial, options)
    except (OSError, PipelineError):
        return None
    summary = _complete(out_dir / trial.name, inputs["key"])
    return None if summary is None else Outcome(trial, "ok", summary=summary, inputs=inputs)


def run_trial(trial: Trial, options: TrialOptions, out_dir: str | Path, *,
              force: bool = False, heartbeat: Heartbeat | None = None) -> Outcome:
    """Analyse one trial into ``out_dir/<name>/`` unless an identical result is there.

    Never raises for a bad trial: the error is in the outcome. Runs on one core (no
    overlapping worker process, single-threaded decoding), as trials run side by side. With
    the ``heartbeat`` of the batch that asked for it, the result is written only while that
    batch runs.
    """
    from .analysis import analyse_tracks, analyse_video
    from .calibrate import load_camera
    from .importers import parse_names
    from .markers.detect import RobotNotFound
    from .output import check_replaceable
    from .report.first_frame import search_picture
    from .report.trial import trial_images, write_trial
    from .robot import load_robot

    out_dir = Path(out_dir)
    start = time.perf_counter()
    caught: list[str] = []
    try:
        inputs = trial_inputs(trial, options)
    except OSError as exc:
        where = trial.video if not trial.video.exists() else exc.filename or trial.video
        reason = "file not found" if isinstance(exc, FileNotFoundError) else exc.strerror
        return Outcome(trial, "failed", error=f"{where}: {reason}",
                       seconds=time.perf_counter() - start)
    except PipelineError as exc:         # e.g. an MRAW clip without its header
        return Outcome(trial, "failed", error=str(exc), seconds=time.perf_counter() - start)
    folder = out_dir / trial.name
    if not force:
        summary = _complete(folder, inputs["key"])
        if summary is not None:
            return Outcome(trial, "ok", reused=True, summary=summary, inputs=inputs,
                           seconds=time.perf_counter() - start)
    try:
        check_replaceable(folder, inputs=[trial.video, trial.robot, trial.camera])
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            spec = load_robot(trial.robot)
            camera = load_camera(trial.camera) if trial.camera else None
            exposure_s = None if options.exposure_ms is None else options.exposure_ms * 1e-3
            if trial.tracks_format:
                result = analyse_tracks(trial.video, spec=spec, fmt=trial.tracks_format,
                                        names=parse_names(trial.names), camera=camera,
                                        fps=trial.fps, exposure_s=exposure_s,
                                        units=trial.units, name=trial.name)
            else:
                result = analyse_video(
                    trial.video, spec=spec, camera=camera, fps=trial.fps,
                    backend=options.backend, polarity=options.markers,
                    marker_diameter_px=options.marker_diameter_px, frames=options.frames,
                    decode_threads=1, allow_gaps=options.allow_gaps,
                    roi=options.roi, exposure_s=exposure_s, name=trial.name)
            images = trial_images(result, backend=options.backend, offset=options.frames[0])
            write_trial(result, out_dir, images=images,
                        wanted=None if heartbeat is None else heartbeat.gone,
                        extra={INPUTS_FILE: json.dumps(inputs, indent=2) + "\n"})
        caught = [str(w.message) for w in seen if issubclass(w.category, PipelineWarning)]
        return Outcome(trial, "ok", summary=result.summary.to_dict(), warnings=caught,
                       inputs=inputs,
                       seconds=time.perf_counter() - start)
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


# ------------------------------------------------------------------------------------------
# many trials
# ------------------------------------------------------------------------------------------
def _pool_context():
    fork = "fork" in mp.get_all_start_methods() and threading.active_count() == 1
    return mp.get_context("fork" if fork else "spawn")


HEARTBEAT_S = 1.0
"""A running batch touches its heartbeat file this often ..."""
HEARTBEAT_STALE_S = 30.0
"""... and a trial whose batch's heartbeat is this old, or gone, is not written (the command
that asked for it has exited, or was killed)."""
HELD_AT_START = {signal.SIGINT, signal.SIGHUP, signal.SIGTERM}
"""Signals held while a pool's workers start (their handlers are not set yet)."""
WATCH_PARENT_S = 0.5
"""A worker process checks this often that the batch that started it still runs."""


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


@contextlib.contextmanager
def _beating(out_dir: Path) -> Iterator[Heartbeat]:
    """A heartbeat for the batch writing into ``out_dir`` while the block runs (its
    :meth:`Heartbeat.start` starts the beating); its file is removed at the end, unless
    another batch has taken it over."""
    beat = Heartbeat(out_dir / HEARTBEAT_FILE, os.urandom(8).hex())
    try:
        beat.path.write_text(beat.token)
        yield beat
    finally:
        beat._stop.set()
        for thread in beat._thread:
            thread.join()
        with contextlib.suppress(OSError):
            if beat.path.read_text() == beat.token:
                beat.path.unlink()


def _stop_worker(signum, frame) -> None:
    """A worker told to stop: its unfinished outputs removed, it exits at once (unwinding
    through whatever it was in would print tracebacks of the libraries it was in)."""
    from .output import abandon

    abandon()
    os._exit(128 + signum)


def _ignore(signum, frame) -> None:
    """Ctrl-C and a closed terminal reach the workers too; the batch's own process answers
    them (and stops the workers)."""


def _worker_init(parent: int) -> None:
    """A worker stops (:func:`_stop_worker`) when told to (SIGTERM from the batch) or when the
    batch that started it is gone (killed: the worker is then another process's child)."""
    from .output import deferred

    signal.signal(signal.SIGTERM, deferred(_stop_worker))
    for sig in (signal.SIGINT, signal.SIGHUP):
        signal.signal(sig, _ignore)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, HELD_AT_START)   # (see _run_local)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(WATCH_PARENT_S)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="watch-parent", daemon=True).start()


def _stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Cancel the queued trials and end the running ones (their workers clean up)."""
    workers = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for w in workers:
        if w.is_alive():
            w.terminate()                    # SIGTERM: see _worker_init
    for w in workers:
        w.join(timeout=10)
        if w.is_alive():
            w.kill()


def _start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker (the pool's helper process) deaf to a closed
    terminal, as it is to Ctrl-C: else SIGHUP kills it and it is started again, with
    tracebacks (an ignored signal stays ignored in the process it starts)."""
    from multiprocessing import resource_tracker

    try:
        previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    except ValueError:                   # not the main thread: as it is
        resource_tracker.ensure_running()
        return
    try:
        resource_tracker.ensure_running()
    finally:
        signal.signal(signal.SIGHUP, previous)


def _run_local(trials, options, out_dir, jobs, force, report, heartbeat):
    outcomes: dict[int, Outcome] = {}
    todo = list(range(len(trials)))
    if jobs == 1:
        heartbeat.start()
        for i in todo:
            outcomes[i] = run_trial(trials[i], options, out_dir, force=force,
                                    heartbeat=heartbeat)
            report(outcomes[i])
        return outcomes
    _start_resource_tracker()
    for attempt in range(2):   # a worker killed by the system breaks the pool: retry once
        broken = []
        pool = cf.ProcessPoolExecutor(max_workers=min(jobs, len(todo)),
                                      mp_context=_pool_context(), initializer=_worker_init,
                                      initargs=(os.getpid(),))
        try:
            # a worker is deaf to Ctrl-C from its first instant (it inherits the mask; its
            # handlers, once set, unblock them), and nothing is forked beside the heartbeat
            previous = signal.pthread_sigmask(signal.SIG_BLOCK, HELD_AT_START)
            try:
                futures = {pool.submit(run_trial, trials[i], options, out_dir, force=force,
                                       heartbeat=heartbeat): i for i in todo}
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, previous)
            heartbeat.start()
            for fut in cf.as_completed(futures):
                i = futures[fut]
                try:
                    outcomes[i] = fut.result()
                except cf.process.BrokenProcessPool:
                    broken.append(i)
                    continue
                report(outcomes[i])
        except BaseException:        # interrupted (SIGINT, SIGTERM): stop now, not after all
            _stop_pool(pool)
            raise
        pool.shutdown(wait=True)
        if not broken:
            break
        todo = sorted(broken)
        force = False     # what finished before the break is kept
    for i in todo:
        if i not in outcomes:
            outcomes[i] = Outcome(trials[i], "failed", error=f"{trials[i].video}: the worker "
                                  "process analysing it died (out of memory?)")
            report(outcomes[i])
    return outcomes


class BatchStopped(PipelineError):
    """A batch that could not go on (its Dask scheduler lost): the message says why, and
    ``outcomes`` are every trial's, those that did not finish marked ``"not run"``."""

    def __init__(self, message: str, outcomes: list[Outcome]) -> None:
        super().__init__(message)
        self.outcomes = outcomes


def _run_dask(trials, options, out_dir, scheduler, force, report, heartbeat):
    try:
        from distributed import Client, KilledWorker, as_completed
    except ImportError:
        raise PipelineError("--scheduler needs Dask's distributed scheduler: pip install "
                            "'takeoff-analysis[cluster]'") from None
    try:
        client = Client(scheduler, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise PipelineError(f"--scheduler {scheduler}: cannot reach the Dask scheduler "
                            f"({exc})") from None
    outcomes: dict[int, Outcome] = {}
    lost = None
    with client:
        heartbeat.start()
        futures = client.map(run_trial, trials, options=options, out_dir=str(out_dir),
                             force=force, heartbeat=heartbeat, pure=False,
                             key=[f"analyse-{t.name}-{os.urandom(4).hex()}" for t in trials])
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                i = index[fut.key]
                try:
                    outcomes[i] = fut.result()
                except KilledWorker as exc:   # the workers running it died: that trial
                    outcomes[i] = Outcome(trials[i], "failed", error=f"{trials[i].video}: "
                                          f"the Dask task failed ({type(exc).__name__}: {exc})")
                except Exception as exc:  # run_trial never raises: the cluster itself failed
                    lost = exc
                    break
                report(outcomes[i])
        except BaseException as exc:  # interrupted, or the scheduler gone under the loop
            if not isinstance(exc, Exception) or client.status == "running":
                with contextlib.suppress(Exception):
                    client.cancel(futures, force=True)
                raise
            lost = exc
    if lost is not None:
        left = []
        for i in range(len(trials)):
            if i in outcomes:
                continue
            done = _finished(trials[i], options, Path(out_dir))   # written, its word lost
            outcomes[i] = done or Outcome(trials[i], "not run", error=f"the Dask scheduler "
                                          f"at {scheduler} was lost before it ran")
            if done is None:
                left.append(i)
        raise BatchStopped(f"--scheduler {scheduler}: lost the Dask scheduler, "
                           f"{len(left)} of {len(trials)} trials not run",
                           [outcomes[i] for i in range(len(trials))])
    return outcomes


def run_batch(trials: Sequence[Trial], out_dir: str | Path, *,
              options: TrialOptions = TrialOptions(), jobs: int | None = None,
              scheduler: str | None = None, force: bool = False,
              report: Callable[[Outcome], None] | None = None,
              started: Callable[[], None] | None = None) -> list[Outcome]:
    """Run every trial (in parallel processes, or on a Dask cluster) and return their
    outcomes in the trials' order, after checking them (:func:`check_trials`, and that no
    output is an input); ``started`` is called once they pass, ``report`` as each trial
    finishes.

    ``jobs`` defaults to one per core; ``force`` redoes trials that are already complete.
    """
    from .output import check_paths

    out_dir = Path(out_dir).absolute()
    check_trials(trials)
    inputs = [p for t in trials for p in (t.video, t.robot, t.camera)]
    check_paths([out_dir / name for name in BATCH_FILES], inputs)
    for t in trials:
        check_paths([out_dir / t.name], inputs)
    out_dir.mkdir(parents=True, exist_ok=True)
    if started is not None:
        started()
    tell = report or (lambda outcome: None)

    def report(outcome: Outcome) -> None:
        if outcome.search_picture is not None:      # written here, by one process
            _write_search_picture(outcome, out_dir)
        tell(outcome)

    if not trials:
        return []
    with _beating(out_dir) as heartbeat:
        if scheduler:
            outcomes = _run_dask(trials, options, out_dir, scheduler, force, report,
                                 heartbeat)
        else:
            jobs = jobs or os.cpu_count() or 1
            if jobs < 1:
                raise ValueError("jobs must be >= 1")
            outcomes = _run_local(trials, options, out_dir, jobs, force, report, heartbeat)
    return [outcomes[i] for i in range(len(trials))]


def _write_search_picture(outcome: Outcome, out_dir: Path) -> None:
    """A trial whose robot search failed: its picture of the candidate blobs into
    ``out_dir``, named in its error (see :mod:`pipeline.report.first_frame`)."""
    from .report.first_frame import search_failure_message, write_search_picture

    try:
        picture = write_search_picture(outcome.search_picture, out_dir, outcome.trial.name)
        outcome.error = search_failure_message(outcome.error, picture)
    except (OSError, PipelineError) as err:
        outcome.error = search_failure_message(outcome.error, None, str(err))
    outcome.search_picture = None


# ------------------------------------------------------------------------------------------
# tables
# ------------------------------------------------------------------------------------------
def _spec_key(robot: Path | None) -> str:
    """A spec file's content (its hash; the path where it cannot be read)."""
    try:
        return _file_hash(robot or default_robot_path())
    except OSError:
        return str(robot)


def _group_names(outcomes: Sequence[Outcome]) -> list[str]:
    """The group of each trial: trials with the same labels and the same robot spec (by
    content) form a group, named by its labels ("unlabelled" without), and, where specs
    differ under one name, by its spec file (its path, where two files share a name)."""
    keys = [(o.trial.labels, o.inputs.get("robot_sha256") or _spec_key(o.trial.robot))
            for o in outcomes]
    base = [o.trial.label_text or "unlabelled" for o in outcomes]
    specs = [o.trial.robot or default_robot_path() for o in outcomes]
    names = base
    for spec_name in (lambda p: p.name, str):
        by_name: dict[str, set] = {}
        for n, k in zip(names, keys):
            by_name.setdefault(n, set()).add(k)
        if all(len(v) == 1 for v in by_name.values()):
            break
        names = [f"{b} · {spec_name(p)}" if len(by_name[n]) > 1 else n
                 for n, b, p in zip(names, base, specs)]
    return names


def batch_table(outcomes: Sequence[Outcome]) -> pd.DataFrame:
    """One row per trial: name, video, labels, group, status, error, then every summary
    field (nested keys joined by dots; lists as JSON)."""
    rows = []
    for o, group in zip(outcomes, _group_names(outcomes)):
        t = o.trial
        own = {"trial": t.name, "video": str(t.video), "group": group,
               "status": o.status, "reused": o.reused, "error": o.error,
               "warnings": " | ".join(o.warnings), "robot": str(t.robot or ""),
               "camera": str(t.camera or ""), "seconds": round(o.seconds, 3)}
        own.update({f"label.{k}": v for k, v in t.labels})
        row = {}
        if o.summary:                     # the trial's own columns are its identity
            flat = pd.json_normalize(o.summary, sep=".").iloc[0].to_dict()
            row.update({k: json.dumps(v) if isinstance(v, (list, dict)) else v
                        for k, v in flat.items() if k not in own})
        rows.append({**own, **row})
    return pd.DataFrame(rows)


def group_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per group (in order of appearance): trials, successful trials, the robot spec and its
    body-mass fraction, and the mean and sample sd (ddof 1) of each :data:`GROUP_METRICS`
    column over the successful trials (``<column>.mean``, ``<column>.sd``)."""
    order = list(dict.fromkeys(table["group"]))
    counts = table.groupby("group", sort=False).size().rename("trials")
    ok = table[table["status"] == "ok"]
    values = pd.DataFrame({c: pd.to_numeric(ok[c], errors="coerce") if c in ok else math.nan
                           for c in GROUP_METRICS}, index=ok.index)
    values["group"] = ok["group"]
    stats = values.groupby("group", sort=False).agg(["mean", lambda v: v.std(ddof=1)])
    stats.columns = [f"{c}.{'mean' if how == 'mean' else 'sd'}" for c, how in stats.columns]
    first = ok.groupby("group", sort=False).first()
    out = pd.DataFrame({"group": order, "trials": counts.reindex(order).to_numpy(),
                        "ok": ok.groupby("group").size().reindex(order, fill_value=0)
                        .to_numpy()})
    if "robot.body_mass_fraction" in first:
        out["body_mass_fraction"] = pd.to_numeric(
            first["robot.body_mass_fraction"].reindex(order), errors="coerce").to_numpy()
        out["robot"] = first["robot.spec"].reindex(order).to_numpy()
    stats = stats.reindex(order)
    for column in stats.columns:
        out[column] = stats[column].to_numpy(dtype=float)
    for column in GROUP_METRICS:            # no trial analysed at all
        for how in ("mean", "sd"):
            if f"{column}.{how}" not in out:
                out[f"{column}.{how}"] = math.nan
    return out
