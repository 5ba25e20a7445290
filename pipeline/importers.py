"""Read marker trajectories already digitised by other tools into a tracks table.

* **Tracker** (physlets.org/tracker) exported data tables: delimited text (tab, comma or
  semicolon), an optional ``#multi:`` line, one row of point-mass names, then either Tracker's
  export layout — one shared ``t`` (or ``frame``) column followed by ``x, y`` for every mass,
  each name over its mass's ``x`` — or a per-mass ``t, x, y`` layout (a DataTool copy). Tracker's coordinates have y up; they become image-like coordinates
  (``x_px = x``, ``y_px = −y``) in Tracker's units. The scale is recovered later from the
  robot's link length, so any unit works.
* **DLTdv** ``xypts.csv``: one row per frame, columns ``<name>_cam1_X`` and ``<name>_cam1_Y``
  (or ``_U``/``_V``), NaN where a point is missing; pixels with the origin at the image's upper
  left (DLTdv8), or at its lower left (DLTdv7: ``y_px = height − Y``); B above F checks which.

``names`` maps each joint to the file's point name, e.g. ``{"B": "mass A", "A": "knee L", ...}``;
it may be omitted when the file's points are already called B, A, D and F.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd

from . import columns as col
from .errors import TrackingError
from .kinematics import link_lengths
from .tracking import Tracks, _tracks_table

__all__ = ["read_tracker_table", "read_dltdv_xypts", "parse_names"]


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
    return names


def _finish(path: Path, xy: dict[str, np.ndarray], fps: float, kind: str) -> Tracks:
    n = len(next(iter(xy.values())))
    pos = np.stack([xy[j] for j in col.JOINTS], axis=1)         # (n, 4, 2)
    ok = np.isfinite(pos).all(axis=-1)
    pos[~ok] = np.nan
    if not ok[0].all():
        raise TrackingError(f"tracks {path}: every joint needs a position in the first frame")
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
    links = link_lengths(pos[:1])[0]
    quality = np.where(ok, 1.0, 0.0)
    return Tracks(_tracks_table(pos, quality, fps), fps, 0, 0, 0, math.nan, math.nan,
                  float(np.mean(links)), n, gaps, {},
                  {"path": str(path), "fps": fps, "frames": n, "width": None, "height": None,
                   "backend": kind})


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

    data = np.array([[num(v) for v in r] + [math.nan] * (len(head) - len(r))
                     for r in rows[2:]], dtype=float)
    x_b = columns[names["B"]][0]
    clock = x_b - 1 if head[x_b - 1] in ("t", "frame") else 0   # B's own clock, or the shared
    if fps is None:
        if head[clock] != "t":
            raise TrackingError(f"tracks {path}: the table counts frames, not time; pass the "
                                "capture rate (--fps)")
        t = data[:, clock]
        dt = np.diff(t[np.isfinite(t)])
        if not len(dt) or not np.all(dt > 0):
            raise TrackingError(f"tracks {path}: the t column cannot give the frame rate; "
                                "pass --fps")
        fps = 1.0 / float(np.median(dt))
    xy = {}
    for joint, name in names.items():
        ix, iy = columns[name]
        xy[joint] = np.stack([data[:, ix], -data[:, iy]], axis=1)
    return _finish(path, xy, float(fps), "tracker")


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
