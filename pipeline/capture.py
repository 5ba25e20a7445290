"""When each marker was imaged: a rolling shutter's rows and an uneven capture clock.

A frame's time is that of its centre row, the middle of its exposure (the footage's
convention: frame ``i`` at ``i / fps`` on an even clock). Two things image a marker at another
time:

* a **rolling shutter** reads the rows one after the other over its readout time ``T``: row
  ``r`` (0 at the top) of an ``H``-row frame is exposed around ``t_i + s (r + 0.5 − H/2)/H · T``,
  ``s = +1`` for rows read top to bottom, ``−1`` bottom to top; a marker centred on row ``y``
  (pixel centres integer) is imaged then;
* an **uneven capture clock** (a phone's variable frame rate, whose container's timestamps are
  the capture times) shifts a whole frame off its place on the even clock
  (:attr:`pipeline.frames.source.Clock.offsets_s`).

:func:`retimed` moves each measured position to its frame's time: each marker's coordinates
are smoothed (:func:`pipeline.smoothing.smooth`) with every measurement taken at its own time,
and each measurement is moved by the smoothed motion between its time and its frame's. The
measurement's own noise is kept (the move is the smoothed track's, whose error over a fraction
of a frame interval is far below the noise), so the analysis after it is that of an even clock
and a global shutter. Where the motion's velocity jumps (the legs' straight-pose stops in
flight), a smoother run across the jump moves the measurements around it by a fraction of the
jump: given those frames (``breaks``), each stretch between them is smoothed on its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["RollingShutter", "READOUTS", "marker_offsets", "retimed", "frames_at"]

READOUTS = ("top-down", "bottom-up")
"""The directions a rolling shutter reads its rows."""


@dataclass(frozen=True)
class RollingShutter:
    """A rolling shutter that reads a frame's rows over ``readout_s`` seconds, in
    ``direction`` (one of :data:`READOUTS`)."""

    readout_s: float
    direction: str = "top-down"

    def __post_init__(self) -> None:
        if isinstance(self.readout_s, bool) or not isinstance(self.readout_s, (int, float)):
            raise TypeError(f"a rolling shutter's readout_s is a number of seconds, not "
                            f"{self.readout_s!r}")
        if not (math.isfinite(self.readout_s) and self.readout_s >= 0):
            raise ValueError(f"a rolling shutter's readout must be ≥ 0 s, got {self.readout_s!r}")
        if self.direction not in READOUTS:
            raise ValueError(f"a rolling shutter reads {' or '.join(READOUTS)}, not "
                             f"{self.direction!r}")

    def row_offsets_s(self, y_px: np.ndarray, height: int) -> np.ndarray:
        """When the rows ``y_px`` (pixel centres integer, 0 at the top) of a ``height``-row
        frame are exposed, after the frame's time (its centre row's)."""
        sign = 1.0 if self.direction == "top-down" else -1.0
        return sign * (np.asarray(y_px, float) + 0.5 - 0.5 * height) / height * self.readout_s


def marker_offsets(positions_px: np.ndarray, *, height: int,
                   frame_offsets_s: np.ndarray | None = None,
                   shutter: RollingShutter | None = None) -> np.ndarray:
    """When each marker ``(n, m, 2)`` (image pixels) was imaged after its frame's time (s),
    ``(n, m)``: its frame's offset on the capture clock plus its row's in the readout (NaN
    where the marker was not found)."""
    pos = np.asarray(positions_px, float)
    out = np.zeros(pos.shape[:2])
    if frame_offsets_s is not None:
        out += np.asarray(frame_offsets_s, float)[:, None]
    if shutter is not None:
        out = out + shutter.row_offsets_s(pos[..., 1], height)
    return out


NOISE_FLOOR_PX = 0.01
"""No position is taken as measured better than this (px) when its noise is estimated."""


def _noise_variance(z: np.ndarray) -> float:
    """The measurement variance of a track ``z`` from its second differences (their robust
    spread: the motion's curvature affects a few of them, the noise every one; white noise of
    variance σ² gives second differences of variance 6σ²)."""
    d2 = np.diff(z, 2)
    d2 = d2[np.isfinite(d2)]
    if len(d2) < 5:
        return NOISE_FLOOR_PX ** 2
    mad = 1.4826 * float(np.median(np.abs(d2 - np.median(d2))))
    return max(mad * mad / 6.0, NOISE_FLOOR_PX ** 2)


MIN_MEASURED = 10
"""A track with fewer measurements than this is not moved (too few to smooth)."""


def retimed(positions_px: np.ndarray, offsets_s: np.ndarray, fps: float, *,
            breaks: Sequence[int] = ()) -> np.ndarray:
    """The positions ``(n, m, 2)`` each moved from the time it was imaged (its frame's time
    plus ``offsets_s`` ``(n, m)``) to its frame's time (see the module's notes). ``breaks``:
    frames where the velocity may jump (the step into that frame); each stretch between them
    with at least :data:`MIN_MEASURED` measurements is smoothed on its own, a shorter one with
    the whole track."""
    pos = np.array(positions_px, float)
    out = pos.copy()
    bounds = [0, *sorted(b for b in set(breaks) if 0 < b < len(pos)), len(pos)]
    for j in range(pos.shape[1]):
        d = np.nan_to_num(np.asarray(offsets_s, float)[:, j])
        if not np.any(d):
            continue
        for c in range(pos.shape[2]):
            whole = None                    # the whole track's move, where a stretch needs it
            for a, b in zip(bounds[:-1], bounds[1:]):
                if np.isfinite(pos[a:b, j, c]).sum() >= MIN_MEASURED:
                    _move(out[a:b, j, c], pos[a:b, j, c], d[a:b], fps)
                    continue
                if whole is None:
                    whole = pos[:, j, c].copy()
                    _move(whole, pos[:, j, c], d, fps)
                out[a:b, j, c] = whole[a:b]
    return out


def _move(out: np.ndarray, z: np.ndarray, offsets_s: np.ndarray, fps: float) -> None:
    """``out`` (in place): the track ``z`` moved from its measurements' times to its frames'
    (its smoothed velocity and acceleration times each offset), where it has at least
    :data:`MIN_MEASURED` measurements."""
    from .smoothing import smooth          # (scipy and filterpy: not for the command's help)

    seen = np.isfinite(z)
    if seen.sum() < MIN_MEASURED:
        return
    lo, hi = np.flatnonzero(seen)[[0, -1]]
    z, d = z[lo:hi + 1], offsets_s[lo:hi + 1]
    s = smooth(z, dt=1.0 / fps, r=_noise_variance(z), offsets_s=d)
    out[lo:hi + 1] = z - (s.x[:, 1] * d + 0.5 * s.x[:, 2] * d * d)


def frames_at(times_s: np.ndarray, frame_offsets_s: np.ndarray | None, fps: float
              ) -> np.ndarray:
    """The (fractional) frames at times ``times_s`` on the even clock (frame ``i`` at
    ``i / fps``), interpolated between the frames' capture times (``i / fps`` plus
    ``frame_offsets_s[i]``; ``None``: an even clock)."""
    t = np.asarray(times_s, float)
    if frame_offsets_s is None:
        return t * fps
    off = np.asarray(frame_offsets_s, float)
    k = np.arange(len(off), dtype=float)
    captured = k / fps + off
    inside = np.interp(t, captured, k)
    # beyond the clip's first and last frames: on at the frame rate
    return np.where(t < captured[0], (t - captured[0]) * fps,
                    np.where(t > captured[-1], k[-1] + (t - captured[-1]) * fps, inside))
