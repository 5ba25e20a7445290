"""Trials from the command line or a manifest: each trial's video (or tracks), robot spec,
camera file, frame rate, name and labels (:class:`~pipeline.trial.Trial`), checked.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Iterable, Sequence

from .errors import PipelineError, parse_toml, read_text
from .trial import Trial

__all__ = ["ManifestError", "load_manifest", "trials_from_videos", "BATCH_FILES"]


class ManifestError(PipelineError):
    """A manifest file is invalid."""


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
                       camera: Path | None = None, fps: float | None = None,
                       flight: Path | None = None, flight_camera: Path | None = None
                       ) -> list[Trial]:
    """Trials for videos given on the command line, all with the same spec and camera (and
    one video's flight camera clip and file)."""
    videos = list(videos)
    if flight is None and flight_camera is not None:
        raise ManifestError("--flight-camera is the file of --flight's camera: give --flight "
                            "too")
    if flight is not None and len(videos) != 1:
        raise ManifestError(f"--flight is one jump's flight clip, but {len(videos)} videos are "
                            "given (a manifest gives each trial its own: flight = \"...\")")

    def absolute(p):
        return Path(p).absolute() if p else None

    trials = [Trial(Path(v).absolute(), Path(v).stem, robot=absolute(robot),
                    camera=absolute(camera), fps=fps, flight=absolute(flight),
                    flight_camera=absolute(flight_camera))
              for v in videos]
    _check_names(trials, "command line")
    return trials


_TRIAL_KEYS = {"video", "tracks", "format", "names", "units", "height", "min_likelihood",
               "name", "robot", "camera", "fps", "label", "labels", "flight", "flight_camera"}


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
    elif fmt or merged.get("names") or merged.get("units") or merged.get("height") or \
            merged.get("min_likelihood") is not None:
        raise ManifestError(f"{where}: 'format', 'names', 'units', 'height' and "
                            "'min_likelihood' describe 'tracks', not a video")
    least = merged.get("min_likelihood")
    if least is not None:
        try:
            least = float(least) if not isinstance(least, bool) else math.nan
        except (TypeError, ValueError):
            least = math.nan
        if not 0.0 <= least <= 1.0:
            raise ManifestError(f"{where}: 'min_likelihood' must be a number in [0, 1], got "
                                f"{merged['min_likelihood']!r}")
        if fmt != "dlc":
            raise ManifestError(f"{where}: 'min_likelihood' is for DeepLabCut's files "
                                "(format = \"dlc\")")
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

    height = merged.get("height")
    if height is not None:
        try:
            whole = not isinstance(height, bool) and float(height) == int(height)
        except (TypeError, ValueError):
            whole = False
        if not whole or int(height) < 1:
            raise ManifestError(f"{where}: 'height' must be the image height in pixels, a "
                                f"whole number, got {height!r}")
        height = int(height)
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
    if entry.get("flight_camera") and not merged.get("flight"):
        raise ManifestError(f"{where}: 'flight_camera' is the file of the 'flight' clip's "
                            "camera: give 'flight' too")
    if not merged.get("flight"):            # (a default camera file: for those that have one)
        merged.pop("flight_camera", None)
    if merged.get("flight") and merged.get("tracks"):
        raise ManifestError(f"{where}: 'flight' is put beside a video's take-off, not beside "
                            "'tracks'")
    return Trial(video, name, robot=path("robot"), camera=path("camera"), fps=fps,
                 labels=tuple(labels), tracks_format=fmt if merged.get("tracks") else None,
                 names=names, units=units, height_px=height, min_likelihood=least,
                 flight=path("flight"), flight_camera=path("flight_camera"))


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
        format = "trk"             # tracker, trk, dltdv8, dltdv7, dlc or csv
        names = "B=body,A=knee L,D=knee R,F=foot"

    CSV: a header row with ``video`` (or ``tracks`` and ``format``) and optionally ``names,
    units, height, min_likelihood, name, robot, camera, fps, label``; any other column is a
    label. Empty cells take the defaults.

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
        bad = set(defaults) - (_TRIAL_KEYS - {"video", "tracks", "name", "flight"})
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
