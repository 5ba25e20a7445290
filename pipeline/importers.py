"""Read marker trajectories already digitised by other tools into a tracks table.

* **Tracker** (physlets.org/tracker) exported data tables: delimited text (tab, comma or
  semicolon), an optional ``#multi:`` line, one row of point-mass names, then either Tracker's
  export layout — one shared ``t`` (or ``frame``) column followed by ``x, y`` for every mass,
  each name over its mass's ``x`` — or a per-mass ``t, x, y`` layout (a DataTool copy).
  Tracker's coordinates have y up; they become image-like coordinates (x, −y) in Tracker's
  units. The scale is recovered later from the robot's link length, and every threshold
  scales with the file's own link length (:data:`NOMINAL_LINK_PX`), so any unit gives the
  same result; the unit is found from the link length (m and cm, which no pixel track can be),
  or given (``units``); a camera file, which needs pixels, applies only to pixels.
* **Tracker** ``.trk`` project files (XML): each point mass's marked positions per video
  frame (``PointMass$FrameData`` ``x, y``: image pixels, y down, as Tracker keeps them; its
  coordinate system only turns them into its world units), the clip's ``startframe``,
  ``stepsize`` and frame duration (``delta_t``, ms).
* **DLTdv** ``xypts.csv``: one row per frame, columns ``<name>_cam1_X`` and ``<name>_cam1_Y``
  (or ``_U``/``_V``), NaN where a point is missing; pixels with the origin at the image's upper
  left (DLTdv8), or at its lower left (DLTdv7: ``y_px = height − Y``); B above F checks which.
* **DeepLabCut** predictions of a video (or its labels): CSV with the header rows ``scorer,
  bodyparts, coords`` (and ``individuals`` for several animals; ``x, y, likelihood`` per body
  part) or the same table in H5; pixels, y down. Points less likely than ``min_likelihood``
  are gaps.
* **CSV of pixel positions**: this program's own ``tracks.csv`` (long: ``frame, t_s, marker,
  x_px, y_px, …``) or one row per frame with ``B_x_px, B_y_px, …, F_y_px`` (and ``frame``).

``names`` maps each joint to the file's point name, e.g. ``{"B": "mass A", "A": "knee L", ...}``;
it may be omitted when the file's points are already called B, A, D and F.

A file's clock is its own: where it gives each row's time (Tracker's ``t``, ``t_s``) or frame
number, rows it skips become gaps and two rows for one time are an error; times at uneven
intervals are refused. A ``--fps`` that disagrees with the file's times is a warning (the
given rate is used).
"""

from __future__ import annotations

import csv
import io
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Mapping

import numpy as np
import pandas as pd

import warnings

from . import columns as col
from .errors import PipelineWarning, TrackingError, VideoError

if TYPE_CHECKING:
    from .tracking import Tracks

__all__ = ["read_tracker_table", "read_dltdv_xypts", "read_trk", "read_pixel_csv",
           "read_deeplabcut", "read_deeplabcut_table", "read_tracks", "MIN_LIKELIHOOD",
           "parse_names", "FORMATS", "UNITS", "NOMINAL_LINK_PX"]

UNITS = {"px": None, "mm": 1e-3, "cm": 1e-2, "m": 1.0}
"""The units of imported positions: pixels, or a length (metres per unit)."""
NOMINAL_LINK_PX = 150.0
"""Imported tracks are analysed as if their links were this many image pixels long: what
the thresholds set in pixels scale with (:attr:`pipeline.tracking.Tracks.pixel_size`), so a
file in any unit gives the same result."""
UNIT_MATCH = 0.25
"""A file's links measure the spec's link length in a unit within this fraction."""


def parse_names(text: str | None) -> dict[str, str] | None:
    """``"B=mass A,A=knee L,D=knee R,F=foot"`` → mapping (``None`` stays ``None``)."""
    if text is None:
        return None
    out = {}
    for part in text.split(","):
        if "=" not in part:
            raise TrackingError(f"marker names: expected JOINT=NAME pairs, got {part!r}")
        joint, name = (s.strip() for s in part.split("=", 1))
        if joint not in col.JOINTS:
            raise TrackingError(f"marker names: {joint!r} is not one of B, A, D, F")
        if joint in out:
            raise TrackingError(f"marker names: {joint} is given twice")
        out[joint] = name
    return out


def _resolve(names: Mapping[str, str] | None, available: list[str], path: Path) -> dict:
    names = dict(names) if names else {j: j for j in col.JOINTS}
    missing = [j for j in col.JOINTS if j not in names]
    if missing:
        raise TrackingError(f"tracks {path}: no point name given for joint {missing[0]}")
    for joint, name in names.items():
        if name not in available:
            raise TrackingError(f"tracks {path}: no point called {name!r} (for {joint}); the "
                                f"file has: {', '.join(available)}")
    twice = [n for n in set(names.values()) if list(names.values()).count(n) > 1]
    if twice:
        joints = [j for j in col.JOINTS if names[j] == twice[0]]
        raise TrackingError(f"tracks {path}: the point {twice[0]!r} is given for both "
                            f"{' and '.join(joints)} (--names): each joint needs its own")
    return names


def _placed(xy: dict[str, np.ndarray], places: np.ndarray) -> dict[str, np.ndarray]:
    """Rows at their places on the clock (``places``: ascending, from 0): the places no row
    fills become rows of NaN."""
    n = int(places[-1]) + 1 if len(places) else 0
    out = {}
    for j, a in xy.items():
        full = np.full((n, 2), np.nan)
        full[places] = a
        out[j] = full
    return out


def _clock_rows(path: Path, times: np.ndarray, fps: float | None, *, what: str,
                tick_s: float = 0.0) -> tuple[np.ndarray, float]:
    """Each row's place on the file's clock and the frame rate: from the rows' ``times``
    (s, printed to ``tick_s``; a row skipped is a gap, two rows for one time an error), the
    rate ``fps`` if given (a warning where the times disagree with it)."""
    from .frames.source import PLAYBACK_RATE_LIMIT_FPS, clock_from_timestamps

    finite = np.isfinite(times)
    if not finite.all():
        row = int(np.argmax(~finite))
        raise TrackingError(f"tracks {path}: row {row + 1} has no {what}")
    try:
        clock = clock_from_timestamps(times, path=path, tick_s=tick_s)
    except VideoError as exc:
        raise TrackingError(str(exc).replace(f"video {path}", f"tracks {path}")
                            .replace("frame ", "row ", 1)) from None
    if clock.repeated:
        row = clock.repeated[0]
        raise TrackingError(f"tracks {path}: rows {row} and {row + 1} give the same {what} "
                            f"({times[row]:g}): one frame twice")
    rate = 1.0 / clock.interval_s if np.isfinite(clock.interval_s) else None
    if fps is None:
        if rate is None:
            raise TrackingError(f"tracks {path}: the {what} column cannot give the frame "
                                "rate; pass --fps")
        fps = rate
    elif rate is not None and abs(rate / fps - 1.0) > 0.01 and \
            rate >= PLAYBACK_RATE_LIMIT_FPS:   # (a playback rate is there to be overridden)
        warnings.warn(f"tracks {path}: the file's {what} column runs at {rate:g} fps, but "
                      f"--fps says {fps:g}; --fps is used", PipelineWarning, stacklevel=3)
    return np.array(clock.places, dtype=int), float(fps)


def _check_topology(path: Path, pos: np.ndarray) -> None:
    """The first frame must show the linkage: B on top and F at the foot, with the knees A
    and D either side of the B–F axis and the four links of about one length; else the names
    (or the file's y axis) are wrong, and the error says which."""
    from .geometry import link_lengths

    first = pos[:1]
    links = link_lengths(first)[0]
    b, _, _, f = first[0]
    if b[1] > f[1]:
        raise TrackingError(f"tracks {path}: the body joint B comes out below the foot F in the "
                            "first frame: are the names of B and F swapped (--names), or does "
                            "the file's y axis run the other way?")
    spread = float(np.ptp(links) / np.mean(links))
    if spread > 0.3:
        raise TrackingError(f"tracks {path}: in the first frame the four links B-A, B-D, A-F, "
                            f"D-F measure {', '.join(f'{v:.4g}' for v in links)}: not a rhombus "
                            "of equal links; are the names right (B top, F foot, A and D the "
                            "knees; --names)?")


def missing_runs(pos: np.ndarray) -> list[tuple[str, int, int, str]]:
    """The runs of frames in which each joint has no position: ``(joint, first, last,
    reason)`` (the gaps of :class:`~pipeline.tracking.Tracks`)."""
    ok = np.isfinite(pos).all(axis=-1)
    n = len(pos)
    gaps = []
    for k, j in enumerate(col.JOINTS):
        run = None
        for i in range(n):
            if not ok[i, k] and run is None:
                run = i
            elif ok[i, k] and run is not None:
                gaps.append((j, run, i - 1, "missing in the file"))
                run = None
        if run is not None:
            gaps.append((j, run, n - 1, "missing in the file (to the end)"))
    return gaps


def _finish(path: Path, xy: dict[str, np.ndarray], fps: float, kind: str,
            extra: dict | None = None) -> Tracks:
    from .geometry import link_lengths
    from .tracking import Tracks, _tracks_table

    n = len(next(iter(xy.values())))
    pos = np.stack([xy[j] for j in col.JOINTS], axis=1)         # (n, 4, 2)
    if n < 2:
        raise TrackingError(f"tracks {path}: {n} frame{'' if n == 1 else 's'}: nothing to "
                            "analyse")
    infinite = np.isinf(pos)
    if infinite.any():
        row, k = (int(v) for v in np.argwhere(infinite)[0][:2])
        raise TrackingError(f"tracks {path}: an infinite coordinate for {col.JOINTS[k]} in row "
                            f"{row + 1}")
    ok = np.isfinite(pos).all(axis=-1)
    pos[~ok] = np.nan
    if not ok[0].all():
        raise TrackingError(f"tracks {path}: every joint needs a position in the first frame")
    _check_topology(path, pos)
    gaps = missing_runs(pos)
    links = link_lengths(pos[:1])[0]
    quality = np.where(ok, 1.0, 0.0)
    link = float(np.mean(links))
    return Tracks(_tracks_table(pos, quality, fps), fps, 0, 0, 0, math.nan, math.nan,
                  link, n, gaps, {},
                  {"path": str(path), "fps": fps, "frames": n, "width": None, "height": None,
                   "backend": kind, "imported": True, **(extra or {})},
                  pixel_size=link / NOMINAL_LINK_PX, centre_floor=math.nan)


def _with_units(tracks: Tracks, units: str | None, link_length_m: float | None, path: Path
                ) -> Tracks:
    """The tracks' unit: ``units`` if given, else found from the links' length against the
    spec's (metres and centimetres, which no pixel track can be; anything else is taken as
    pixels, as millimetres and pixels cannot be told apart and the analysis is the same)."""
    from dataclasses import replace

    if units is not None and units not in UNITS:
        raise TrackingError(f"tracks {path}: unknown unit {units!r} (one of "
                            f"{', '.join(UNITS)})")
    found = units
    if found is None and link_length_m:
        ratio = tracks.link_length_px / link_length_m        # file units per metre
        for unit in ("m", "cm"):
            if abs(ratio * UNITS[unit] - 1.0) <= UNIT_MATCH:
                found = unit
        if found is None and tracks.link_length_px < 5.0:
            raise TrackingError(
                f"tracks {path}: the links measure {tracks.link_length_px:.4g} in the file's "
                f"unit, too short for pixels and no length for a {link_length_m:g} m link in "
                "mm, cm or m: give the unit (--units px|mm|cm|m) or check the spec")
    return replace(tracks, units=found or "px",
                   video={**tracks.video, "units": found or "px"})


def _delimiter(header: str) -> str:
    """The delimiter of the ``t x y ...`` header row: the most frequent of tab, ``;`` and ``,``."""
    counts = {d: header.count(d) for d in ("\t", ";", ",")}
    best = max(counts, key=counts.get)
    return best if counts[best] else "\t"


def read_tracker_table(path: str | Path, *, names: Mapping[str, str] | None = None,
                       fps: float | None = None) -> Tracks:
    """Read a Tracker data table (see the module notes).

    ``fps`` gives the capture rate; without it the rate is taken from the ``t`` column (which
    is only right if the frame rate was set correctly in Tracker).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise TrackingError(f"tracks {path}: cannot be read ({exc})") from None
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if lines and lines[0].strip().lower().startswith("#multi"):
        lines = lines[1:]
    if len(lines) < 3:
        raise TrackingError(f"tracks {path}: not a Tracker data table (too few lines)")
    delim = _delimiter(lines[1])
    rows = list(csv.reader(io.StringIO("\n".join(lines)), delimiter=delim))
    name_row, head = [n.strip() for n in rows[0]], [h.strip().lower() for h in rows[1]]
    columns = _tracker_columns(name_row, head, path)      # point name -> (x column, y column)
    names = _resolve(names, list(columns), path)
    def num(v: str) -> float:
        v = v.strip()
        if not v:
            return math.nan
        try:
            return float(v.replace(",", ".")) if delim != "," else float(v)
        except ValueError:
            raise TrackingError(f"tracks {path}: {v!r} is not a number") from None

    cells = [r + [""] * (len(head) - len(r)) for r in rows[2:]]
    data = np.array([[num(v) for v in r] for r in cells], dtype=float)
    # each mass on its own clock column (a DataTool copy's), or the shared one
    clocks = {j: columns[n][0] - 1 if head[columns[n][0] - 1] in ("t", "frame") else 0
              for j, n in names.items()}
    if any(head[c] != head[0] for c in clocks.values()):
        raise TrackingError(f"tracks {path}: the masses' clocks mix t and frame columns")
    rowed = {j: np.isfinite(data[:, c]) for j, c in clocks.items()}
    for j, c in clocks.items():
        ix, iy = columns[names[j]]
        lost = ~rowed[j] & (np.isfinite(data[:, ix]) | np.isfinite(data[:, iy]))
        if lost.any():
            raise TrackingError(f"tracks {path}: row {int(np.argmax(lost)) + 1} has a position "
                                f"of {names[j]!r} but no {head[c]}")
    values = np.unique(np.concatenate([data[rowed[j], c] for j, c in clocks.items()]))
    if head[0] == "t":
        texts = [cells[i][c] for j, c in clocks.items() for i in np.flatnonzero(rowed[j])]
        place_of, fps = _clock_rows(path, values, fps, what="t",
                                    tick_s=_printed_tick(texts))
    else:
        if fps is None:
            raise TrackingError(f"tracks {path}: the table counts frames, not time; pass the "
                                "capture rate (--fps)")
        place_of = _frame_places(path, values)
    where = dict(zip(values.tolist(), place_of.tolist()))
    n = int(place_of[-1]) + 1
    xy = {}
    for joint, name in names.items():
        ix, iy = columns[name]
        rows_of = np.flatnonzero(rowed[joint])
        full = np.full((n, 2), np.nan)
        full[[where[v] for v in data[rows_of, clocks[joint]].tolist()]] = \
            np.stack([data[rows_of, ix], -data[rows_of, iy]], axis=1)
        xy[joint] = full
    return _finish(path, xy, float(fps), "tracker")


def _printed_tick(texts: list[str]) -> float:
    """The resolution times are printed to (``0.004`` → 1 ms), the time base of a table."""
    decimals = 0
    for text in texts:
        text = text.strip().replace(",", ".").lower()
        if "e" in text:
            mantissa, _, exponent = text.partition("e")
            places = len(mantissa.partition(".")[2]) - int(exponent)
        else:
            places = len(text.partition(".")[2])
        decimals = max(decimals, places)
    return 10.0 ** -decimals


def _frame_places(path: Path, frames: np.ndarray) -> np.ndarray:
    """Rows' places on the clock from their frame numbers (ascending whole numbers; one
    skipped is a gap)."""
    frames = np.asarray(frames, dtype=float)
    if not np.isfinite(frames).all() or np.any(frames != np.round(frames)):
        raise TrackingError(f"tracks {path}: the frame column holds something other than "
                            "whole frame numbers")
    steps = np.diff(frames)
    if np.any(steps <= 0):
        row = int(np.argmax(steps <= 0)) + 1
        raise TrackingError(f"tracks {path}: frame {int(frames[row])} (row {row + 1}) does not "
                            f"follow frame {int(frames[row - 1])}: frames must ascend, each "
                            "once")
    return (frames - frames[0]).astype(int)


def _tracker_columns(name_row: list[str], head: list[str], path: Path
                     ) -> dict[str, tuple[int, int]]:
    """Where each point mass's x and y are in a Tracker table.

    The name row names each mass once, over the first of its columns; a mass's columns run to
    the next name. Among them are its ``x`` and ``y`` (other columns — speeds, pixel
    coordinates — are passed over). That covers Tracker's export (``ExportDataDialog``: ONE
    clock column, ``t`` or ``frame``, then the columns of every mass) and a per-mass layout
    (a DataTool copy: ``t, x, y`` for each mass, its name over its ``t``).
    """
    if not head or head[0] not in ("t", "frame"):
        raise TrackingError(f"tracks {path}: expected a t (or frame) column first, then x, y "
                            f"for each point mass, got {head[:6]}")
    cells = name_row + [""] * (len(head) - len(name_row))
    starts = [i for i, c in enumerate(cells[:len(head)]) if c]
    if not starts:
        raise TrackingError(f"tracks {path}: no point-mass names in the row above the column "
                            "names")
    out: dict[str, tuple[int, int]] = {}
    for k, i in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else len(head)
        group = head[i:end]
        if "x" not in group or "y" not in group:
            raise TrackingError(f"tracks {path}: no x and y columns under {cells[i]!r} (its "
                                f"columns: {', '.join(group)})")
        if cells[i] in out:
            raise TrackingError(f"tracks {path}: the point-mass name {cells[i]!r} appears "
                                "twice")
        out[cells[i]] = (i + group.index("x"), i + group.index("y"))
    return out


def read_dltdv_xypts(path: str | Path, *, fps: float, names: Mapping[str, str] | None = None,
                     height: int | None = None, camera: int = 1,
                     origin: str = "upper-left") -> Tracks:
    """Read a DLTdv ``xypts.csv`` (one row per frame) for camera ``camera``.

    ``origin`` is where the file's pixel coordinates start: ``"upper-left"`` (DLTdv8, as the
    image's rows run) or ``"lower-left"`` (DLTdv7 and earlier; ``y_px = height − Y``, or
    ``−Y`` without ``height``). The body joint B must come out above the foot F in the first
    frame; otherwise the origin is the other one, and that is an error saying so.
    """
    if origin not in ("upper-left", "lower-left"):
        raise TrackingError(f"tracks {path}: origin must be 'upper-left' (DLTdv8) or "
                            f"'lower-left' (DLTdv7), got {origin!r}")
    path = Path(path)
    try:
        table = pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise TrackingError(f"tracks {path}: cannot be read as CSV ({exc})") from None
    suffixes = [(f"_cam{camera}_X", f"_cam{camera}_Y"), (f"_cam{camera}_U", f"_cam{camera}_V")]
    available = {}
    for sx, sy in suffixes:
        for c in table.columns:
            if c.endswith(sx) and c[: -len(sx)] + sy in table.columns:
                available[c[: -len(sx)]] = (c, c[: -len(sx)] + sy)
    if not available:
        raise TrackingError(f"tracks {path}: no <name>_cam{camera}_X/_Y columns (not a DLTdv "
                            "xypts file?)")
    names = _resolve(names, list(available), path)
    xy = {}
    for joint, name in names.items():
        cx, cy = available[name]
        x = pd.to_numeric(table[cx], errors="coerce").to_numpy(float)
        y = pd.to_numeric(table[cy], errors="coerce").to_numpy(float)
        if origin == "lower-left":
            y = (height - y) if height is not None else -y
        xy[joint] = np.stack([x, y], axis=1)
    b_y, f_y = xy["B"][0, 1], xy["F"][0, 1]
    if np.isfinite(b_y) and np.isfinite(f_y) and b_y > f_y:
        other = "lower-left (DLTdv7)" if origin == "upper-left" else "upper-left (DLTdv8)"
        raise TrackingError(f"tracks {path}: the body joint B comes out below the foot F with "
                            f"the {origin} origin: the file's y axis runs the other way (origin "
                            f"{other})")
    return _finish(path, xy, float(fps), "dltdv")


def _trk_property(obj, name: str):
    """The ``<property name=...>`` child of an XML ``<object>`` (or ``None``)."""
    for p in obj.findall("property"):
        if p.get("name") == name:
            return p
    return None


def _trk_number(obj, name: str, default=None):
    p = _trk_property(obj, name) if obj is not None else None
    if p is None or p.text is None:
        return default
    try:
        return float(p.text)
    except ValueError:
        return default


def trk_point_masses(root) -> dict[str, dict[int, tuple[float, float]]]:
    """Each point mass of a parsed Tracker project (its XML root): name → {video frame:
    (x, y) image pixels}. Other tracks (axes, tape measures, protractors) are passed over."""
    masses: dict[str, dict[int, tuple[float, float]]] = {}
    for obj in root.iter("object"):
        if not (obj.get("class") or "").endswith("tracker.PointMass"):
            continue
        name_p = _trk_property(obj, "name")
        frames = _trk_property(obj, "framedata")
        steps: dict[int, tuple[float, float]] = {}
        for item in (frames if frames is not None else []):
            data = item.find("object")
            key = (item.get("name") or "").strip("[]")
            if data is None or not key.isdigit():
                continue
            x, y = _trk_number(data, "x"), _trk_number(data, "y")
            if x is not None and y is not None:
                steps[int(key)] = (x, y)
        masses[(name_p.text or "") if name_p is not None else ""] = steps
    return masses


def trk_clock(root) -> tuple[int, int, float | None]:
    """A parsed Tracker project's clip timing: its start frame, step size and frame
    duration (ms; ``None`` where the project gives none)."""
    clip = next((o for o in root.iter("object")
                 if (o.get("class") or "").endswith("media.core.VideoClip")), None)
    control = next((o for o in root.iter("object")
                    if (o.get("class") or "").endswith("ClipControl")), None)
    start = int(_trk_number(clip, "startframe", 0))
    step = max(int(_trk_number(clip, "stepsize", 1)), 1)
    delta_ms = _trk_number(control, "delta_t") or _trk_number(
        next((o for o in root.iter("object") if _trk_property(o, "delta_t") is not None),
             None), "delta_t")
    return start, step, delta_ms


def read_trk(path: str | Path, *, names: Mapping[str, str] | None = None,
             fps: float | None = None) -> Tracks:
    """Read a Tracker project file (see the module notes). ``fps`` gives the capture rate;
    without it the rate comes from the clip's frame duration in the file (right only if it
    was set to the capture rate in Tracker). Rows run from the first frame in which all four
    joints are marked, every ``stepsize`` frames of the clip."""
    import xml.etree.ElementTree as ET

    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise TrackingError(f"tracks {path}: not a readable Tracker project ({exc})") from None
    if "TrackerPanel" not in (root.get("class") or ""):
        raise TrackingError(f"tracks {path}: not a Tracker project (no TrackerPanel)")
    masses = trk_point_masses(root)
    if not masses:
        raise TrackingError(f"tracks {path}: the project has no point masses")
    names = _resolve(names, list(masses), path)
    start, step, delta_ms = trk_clock(root)
    marked = [set(masses[names[j]]) for j in col.JOINTS]
    common = sorted(set.intersection(*marked))
    if not common:
        raise TrackingError(f"tracks {path}: no frame in which all four joints are marked")
    first, last = common[0], max(max(m) for m in marked)
    if fps is None:
        if not delta_ms or delta_ms <= 0:
            raise TrackingError(f"tracks {path}: the project gives no frame duration; pass the "
                                "capture rate (--fps)")
        fps = 1000.0 / delta_ms
    frames = list(range(first, last + 1, step))
    xy = {j: np.array([masses[names[j]].get(f, (math.nan, math.nan)) for f in frames], float)
          for j in col.JOINTS}
    return _finish(path, xy, float(fps) / step, "trk",
                   {"first_frame_number": first, "clip_start_frame": start,
                    "frame_step": step})


def read_pixel_csv(path: str | Path, *, fps: float | None = None) -> Tracks:
    """Read pixel positions from CSV: this program's long ``tracks.csv`` (``frame, t_s,
    marker, x_px, y_px``) or one row per frame with ``B_x_px, B_y_px, …`` (see the module
    notes). The rate comes from ``t_s`` unless ``fps`` is given."""
    path = Path(path)
    try:
        table = pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise TrackingError(f"tracks {path}: cannot be read as CSV ({exc})") from None
    if {col.MARKER, col.X_PX, col.Y_PX, col.FRAME} <= set(table.columns):
        twice = table[table.duplicated([col.FRAME, col.MARKER], keep=False)]
        if len(twice):
            first = twice.groupby([col.FRAME, col.MARKER])[[col.X_PX, col.Y_PX]].nunique(
                dropna=False)
            clash = first[(first > 1).any(axis=1)]
            if len(clash):
                frame, marker = clash.index[0]
                raise TrackingError(f"tracks {path}: two rows for frame {frame}, marker "
                                    f"{marker} give different positions")
        wide = table.pivot_table(index=col.FRAME, columns=col.MARKER,
                                 values=[col.X_PX, col.Y_PX], aggfunc="first", dropna=False)
        missing = [j for j in col.JOINTS if (col.X_PX, j) not in wide.columns]
        if missing:
            raise TrackingError(f"tracks {path}: no rows for marker {missing[0]} (the file has "
                                f"{', '.join(map(str, sorted(set(table[col.MARKER]))))})")
        frames = wide.index.to_numpy()
        xy = {j: np.stack([wide[(col.X_PX, j)].to_numpy(float),
                           wide[(col.Y_PX, j)].to_numpy(float)], axis=1) for j in col.JOINTS}
        times = table.groupby(col.FRAME)[col.T].first().to_numpy(float) \
            if col.T in table.columns else None
    else:
        need = [f"{j}_{a}_px" for j in col.JOINTS for a in "xy"]
        absent = [c for c in need if c not in table.columns]
        if absent:
            raise TrackingError(f"tracks {path}: expected the columns frame, marker, x_px, y_px "
                                f"(long) or {', '.join(need[:2])} … (wide); {absent[0]} is "
                                "missing")
        frames = table[col.FRAME].to_numpy() if col.FRAME in table.columns else None
        xy = {j: table[[f"{j}_x_px", f"{j}_y_px"]].to_numpy(float) for j in col.JOINTS}
        times = table[col.T].to_numpy(float) if col.T in table.columns else None
    if frames is not None:
        places = _frame_places(path, frames)
        if times is not None:           # the rate from the times, checked against --fps
            fps = _clock_rows(path, times, fps, what="t_s")[1]
        elif fps is None:
            raise TrackingError(f"tracks {path}: no t_s column to give the frame rate; pass "
                                "--fps")
    elif times is not None:
        places, fps = _clock_rows(path, times, fps, what="t_s")
    else:
        if fps is None:
            raise TrackingError(f"tracks {path}: no t_s column to give the frame rate; pass "
                                "--fps")
        places = np.arange(len(table))
    return _finish(path, _placed(xy, places), float(fps), "csv",
                   {"first_frame_number": int(frames[0]) if frames is not None and len(frames)
                    else 0})


DLC_LEVELS = ("scorer", "individuals", "bodyparts", "coords")
"""The header rows of a DeepLabCut CSV (the column levels of its H5), in their order."""
MIN_LIKELIHOOD = 0.9
"""DeepLabCut points less likely than this are left out (gaps), unless told otherwise."""


def _dlc_csv(path: Path) -> tuple[list[tuple[str, str, str]], list[list[str]], np.ndarray]:
    """A DeepLabCut CSV: each data column's ``(individual, bodypart, coord)``, each row's
    index cells, and the values (rows × data columns, NaN where empty)."""
    try:
        rows = list(csv.reader(io.StringIO(path.read_text(encoding="utf-8-sig"))))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise TrackingError(f"tracks {path}: cannot be read ({exc})") from None
    levels: dict[str, list[str]] = {}
    for row in rows:                              # the header rows, each level once
        name = row[0].strip().lower() if row else ""
        if name not in DLC_LEVELS:
            break
        if name in levels:
            raise TrackingError(f"tracks {path}: the header row {name!r} comes twice")
        levels[name] = row
    if "bodyparts" not in levels or "coords" not in levels:
        raise TrackingError(f"tracks {path}: not a DeepLabCut file (its first rows name the "
                            "scorer, bodyparts and coords)")
    coords = [c.strip().lower() for c in levels["coords"]]
    data = [i for i, c in enumerate(coords) if c in ("x", "y", "likelihood")]
    if not data:
        raise TrackingError(f"tracks {path}: its coords row has no x, y columns")
    first = data[0]

    def level(name: str, i: int) -> str:
        row = levels.get(name)
        return row[i].strip() if row is not None and i < len(row) else ""

    keys = [(level("individuals", i), level("bodyparts", i), coords[i]) for i in data]
    body = [r for r in rows[len(levels):] if any(c.strip() for c in r)]
    values = np.full((len(body), len(data)), np.nan)
    for n, row in enumerate(body):
        for m, i in enumerate(data):
            cell = row[i].strip() if i < len(row) else ""
            if cell:
                try:
                    values[n, m] = float(cell)
                except ValueError:
                    raise TrackingError(f"tracks {path}: row {len(levels) + n + 1}: {cell!r} "
                                        "is not a number") from None
    return keys, [r[:first] for r in body], values


def _dlc_h5(path: Path) -> tuple[list[tuple[str, str, str]], list[list[str]], np.ndarray]:
    """A DeepLabCut H5 (a pandas table with the columns of :data:`DLC_LEVELS`), as
    :func:`_dlc_csv` gives a CSV."""
    from importlib.util import find_spec

    if find_spec("tables") is None:             # pandas reads HDF5 through PyTables
        raise TrackingError(f"tracks {path}: reading DeepLabCut's .h5 needs PyTables "
                            "(pip install tables), or give its .csv")
    try:
        with pd.HDFStore(path, mode="r") as store:
            keys = store.keys()
            key = "/df_with_missing" if "/df_with_missing" in keys else (keys or [None])[0]
            if key is None:
                raise TrackingError(f"tracks {path}: the HDF5 file holds no table")
            table = store[key]
    except TrackingError:
        raise
    except Exception as exc:              # PyTables' and HDF5's own errors, a damaged file
        raise TrackingError(f"tracks {path}: cannot be read as HDF5: not an HDF5 file, or a "
                            f"damaged one ({type(exc).__name__})") from None
    if not isinstance(table, pd.DataFrame):
        raise TrackingError(f"tracks {path}: not a DeepLabCut table (its HDF5 holds a "
                            f"{type(table).__name__}, not a table)")
    names = list(getattr(table.columns, "names", []) or [])
    if "bodyparts" not in names or "coords" not in names:
        raise TrackingError(f"tracks {path}: not a DeepLabCut table (its columns have no "
                            "bodyparts and coords levels)")

    def level(name: str) -> list[str]:
        return [str(v) for v in table.columns.get_level_values(name)] if name in names \
            else [""] * table.shape[1]

    keys = list(zip(level("individuals"), level("bodyparts"), [c.lower() for c in
                                                               level("coords")]))
    index = [list(map(str, i)) if isinstance(i, tuple) else [str(i)] for i in table.index]
    values = table.apply(pd.to_numeric, errors="coerce").to_numpy(float)
    return keys, index, values


def _dlc_frames(index: list[list[str]]) -> np.ndarray | None:
    """The rows' frame numbers: the index itself (analysed video), or the number an image's
    name ends with (labelled frames, ``img0067.png``); ``None`` if neither gives them."""
    out = []
    for cells in index:
        last = cells[-1].strip() if cells else ""
        try:
            out.append(float(last))
            continue
        except ValueError:
            pass
        found = re.search(r"(\d+)\D*$", Path(last).name)
        if found is None:
            return None
        out.append(float(found.group(1)))
    return np.array(out)


def read_deeplabcut_table(path: str | Path) -> pd.DataFrame:
    """DeepLabCut's table as it is, from its CSV or H5: columns ``(individual, bodypart,
    coord)`` (the individual ``""`` in a file of one animal; coords ``x, y, likelihood``, or
    ``x, y`` in labels), NaN where a cell is empty, indexed by each row's frame number (the
    file's index, or the number its image's name ends with; else the rows in order)."""
    path = Path(path)
    keys, index, values = (_dlc_h5 if path.suffix.lower() in (".h5", ".hdf5", ".hdf")
                           else _dlc_csv)(path)
    if not len(values):
        raise TrackingError(f"tracks {path}: no rows of positions")
    twice = next((k for i, k in enumerate(keys) if k in keys[:i]), None)
    if twice is not None:
        who = f"{twice[0]}/{twice[1]}" if twice[0] else twice[1]
        raise TrackingError(f"tracks {path}: the body part {who!r} has its {twice[2]} column "
                            "twice")
    frames = _dlc_frames(index)
    return pd.DataFrame(values, index=pd.Index(frames if frames is not None
                                               else np.arange(len(values)), name="frame"),
                        columns=pd.MultiIndex.from_tuples(
                            keys, names=["individuals", "bodyparts", "coords"]))


def read_deeplabcut(path: str | Path, *, fps: float, names: Mapping[str, str] | None = None,
                    min_likelihood: float = MIN_LIKELIHOOD) -> Tracks:
    """Read DeepLabCut's predictions (or labels) of one video: its CSV (three header rows,
    ``scorer, bodyparts, coords``; four with ``individuals`` for several animals) or its H5
    (the same columns as a pandas MultiIndex). Coordinates are image pixels, y down. A point
    is a body part, or ``individual/bodypart`` where several individuals have it. Points less
    likely than ``min_likelihood`` are gaps; rows skipped in the frame numbering too."""
    path = Path(path)
    if not 0.0 <= min_likelihood <= 1.0:
        raise TrackingError(f"tracks {path}: the least likelihood must be in [0, 1], got "
                            f"{min_likelihood:g}")
    table = read_deeplabcut_table(path)
    keys, values = list(table.columns), table.to_numpy(float)
    individuals = sorted({k[0] for k in keys})
    column = {key: i for i, key in enumerate(keys)}
    points: dict[str, tuple[str, str]] = {}
    for ind, part, _ in keys:
        owners = {k[0] for k in keys if k[1] == part}
        if len(individuals) > 1:
            points.setdefault(f"{ind}/{part}", (ind, part))
        if len(owners) == 1:
            points.setdefault(part, (ind, part))
    names = _resolve(names, list(points), path)
    xy = {}
    for joint, name in names.items():
        ind, part = points[name]
        if (ind, part, "x") not in column or (ind, part, "y") not in column:
            raise TrackingError(f"tracks {path}: the point {name!r} has no x and y columns")
        xy[joint] = values[:, [column[(ind, part, "x")], column[(ind, part, "y")]]].copy()
        likely = column.get((ind, part, "likelihood"))
        if likely is not None:
            low = values[:, likely] < min_likelihood        # (NaN: no likelihood, kept)
            if low[0]:
                raise TrackingError(f"tracks {path}: in the first row {name!r} ({joint}) has "
                                    f"likelihood {values[0, likely]:.3g}, below "
                                    f"{min_likelihood:g} (--min-likelihood): every joint "
                                    "needs a position in the first frame")
            xy[joint][low] = np.nan
    frames = table.index.to_numpy(float)
    return _finish(path, _placed(xy, _frame_places(path, frames)), float(fps), "dlc",
                   {"first_frame_number": int(frames[0]) if len(frames) else 0})


FORMATS = ("tracker", "trk", "dltdv8", "dltdv7", "dlc", "csv")
"""The ``--format`` of ``--tracks``: a Tracker export table, a Tracker project, DLTdv8 and
DLTdv7 ``xypts.csv`` (told apart only by this, never guessed), DeepLabCut's CSV or H5, a CSV
of pixel positions."""


def read_tracks(path: str | Path, *, fmt: str, names: Mapping[str, str] | None = None,
                fps: float | None = None, height: int | None = None,
                units: str | None = None, link_length_m: float | None = None,
                min_likelihood: float | None = None) -> Tracks:
    """Read imported tracks in one of :data:`FORMATS`, in ``units`` (one of :data:`UNITS`;
    ``None``: found from the links against ``link_length_m``, the robot's); ``min_likelihood``
    for DeepLabCut's (default :data:`MIN_LIKELIHOOD`)."""
    from .frames.video import check_regular

    path = Path(path)
    try:
        check_regular(path, "tracks")
    except VideoError as exc:
        raise TrackingError(str(exc)) from None
    if path.is_dir():
        raise TrackingError(f"tracks {path}: is a folder, not a file of tracks")
    if not path.is_file():
        raise TrackingError(f"tracks {path}: file not found")
    if min_likelihood is not None and fmt != "dlc":
        raise TrackingError(f"tracks {path}: a least likelihood is for DeepLabCut's files "
                            "(--format dlc)")
    return _with_units(_read(path, fmt, names, fps, height, min_likelihood), units,
                       link_length_m, path)


def _read(path: Path, fmt: str, names: Mapping[str, str] | None, fps: float | None,
          height: int | None, min_likelihood: float | None) -> Tracks:
    if fmt == "tracker":
        return read_tracker_table(path, names=names, fps=fps)
    if fmt == "trk":
        return read_trk(path, names=names, fps=fps)
    if fmt in ("dltdv8", "dltdv7"):
        if fps is None:
            raise TrackingError(f"tracks {path}: a DLTdv file holds no frame rate; pass the "
                                "capture rate (--fps)")
        return read_dltdv_xypts(path, fps=fps, names=names, height=height,
                                origin="upper-left" if fmt == "dltdv8" else "lower-left")
    if fmt == "dlc":
        if fps is None:
            raise TrackingError(f"tracks {path}: a DeepLabCut file holds no frame rate; pass "
                                "the capture rate (--fps)")
        return read_deeplabcut(path, fps=fps, names=names, min_likelihood=MIN_LIKELIHOOD
                               if min_likelihood is None else min_likelihood)
    if fmt == "csv":
        if names:
            raise TrackingError(f"tracks {path}: a CSV of pixel positions names its markers "
                                "B, A, D, F (no --names)")
        return read_pixel_csv(path, fps=fps)
    raise TrackingError(f"tracks {path}: unknown format {fmt!r} (one of {', '.join(FORMATS)})")
