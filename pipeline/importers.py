"""Read marker trajectories already digitised by other tools into a tracks table.

* **Tracker** (physlets.org/tracker) exported data tables: delimited text (tab, comma or
  semicolon), an optional ``#multi:`` line, one row of point-mass names, then ``t, x, y``
  columns per point mass. Tracker's coordinates have y up; they become image-like coordinates
  (``x_px = x``, ``y_px = −y``) in Tracker's units. The scale is recovered later from the
  robot's link length, so any unit works.
* **DLTdv8** ``xypts.csv``: one row per frame, columns ``<name>_cam1_X`` and ``<name>_cam1_Y``
  (or ``_U``/``_V``), NaN where a point is missing; pixels with the origin at the image's lower
  left, so ``y_px = height − Y`` (or ``−Y`` when the height is not given).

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
    p0 = pos[0]
    links = [math.hypot(*(p0[a] - p0[b])) for a, b in ((0, 1), (1, 3), (0, 2), (2, 3))]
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
    name_row, head = rows[0], [h.strip() for h in rows[1]]
    starts = [i for i, h in enumerate(head) if h == "t"]
    if not starts or any(head[i + 1:i + 3] != ["x", "y"] for i in starts):
        raise TrackingError(f"tracks {path}: expected columns t, x, y for each point mass, "
                            f"got {head[:6]}")
    point_names = [n.strip() for n in name_row if n.strip()]
    if len(point_names) != len(starts):
        raise TrackingError(f"tracks {path}: {len(point_names)} point names for "
                            f"{len(starts)} groups of t, x, y columns")
    names = _resolve(names, point_names, path)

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
    groups = {point_names[g]: i for g, i in enumerate(starts)}
    t = data[:, groups[names["B"]]]
    if fps is None:
        dt = np.diff(t[np.isfinite(t)])
        if not len(dt) or not np.all(dt > 0):
            raise TrackingError(f"tracks {path}: the t column cannot give the frame rate; "
                                "pass --fps")
        fps = 1.0 / float(np.median(dt))
    xy = {}
    for joint, name in names.items():
        i = groups[name]
        xy[joint] = np.stack([data[:, i + 1], -data[:, i + 2]], axis=1)
    return _finish(path, xy, float(fps), "tracker")


def read_dltdv_xypts(path: str | Path, *, fps: float, names: Mapping[str, str] | None = None,
                     height: int | None = None, camera: int = 1) -> Tracks:
    """Read a DLTdv8 ``xypts.csv`` (one row per frame) for camera ``camera``."""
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
        xy[joint] = np.stack([x, (height - y) if height is not None else -y], axis=1)
    return _finish(path, xy, float(fps), "dltdv")
