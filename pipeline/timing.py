"""Timing faults a capture chain leaves in the images: a frame written twice, a frame dropped.

A container whose timestamps skip or repeat frames says so (:class:`pipeline.frames.source.Clock`).
A chain that drops or repeats a frame but stamps the rest evenly leaves its mark only in the
motion: while the robot moves,

* a **repeated frame** shows every moving marker where it was one frame before (the same
  image: the same centres, within a small fraction of the markers' motion);
* a **dropped frame** moves every marker on by a whole extra frame of its motion: the
  frame after it lies one frame interval later than its place on the clock (and once a
  repeated frame that was written in addition to the others is left out, the frames after
  it lie one earlier).

:func:`find_faults` finds the first such fault in tracked positions; :func:`corrected_places`
gives the clock that undoes it (a repeat left out, the frames after a jump moved to their
true places), on which the clip is tracked again, until the motion shows none
(:func:`pipeline.analysis.track_video`). A robot at rest shows neither, and neither matters
there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["TimingFault", "UnresolvedFault", "find_faults", "corrected_places", "describe",
           "MIN_SPEED_PX"]

MIN_SPEED_PX = 1.0
"""A marker moving at least this far per frame interval shows a timing fault (slower ones
are not weighed)."""
REPEAT_FRACTION = 0.1
"""A frame repeats the one before when every moving marker moved less than this fraction of
its motion of the frame before."""
FIT_FRAMES = 6
"""A jump is measured against a quadratic through this many frames before it ..."""
SHIFT_AGREEMENT = 0.3
"""... and is a whole number of frame intervals: every moving marker lies within this
fraction of its motion per frame of where that quadratic puts it at its shifted place."""


@dataclass(frozen=True)
class TimingFault:
    """One fault on the clock: at place ``place`` (frame intervals from the first frame
    analysed), a frame that ``repeats`` the one before, or a jump of ``shift`` frame
    intervals (+1: a frame is missing before it; −1: the frames from here on are one
    interval earlier than their places)."""

    place: int
    kind: str                  # "repeated" or "jump"
    shift: int = 0


MIN_SEEN = 2
"""A fault moves every marker alike by whole frames of its own motion: it is judged only in
frames that show at least this many markers (one alone cannot tell a fault from a change of
its acceleration: a hopper's foot turning about on its spring in flight, its body out of
view)."""


def _repeats(pos: np.ndarray, min_speed: float) -> list[int]:
    """Frames whose moving markers all sit where they were in the last frame before them
    that is not itself a repeat (a frame written two or more times in a row), of the frames
    that show at least :data:`MIN_SEEN` markers."""
    out: list[int] = []
    prev, before = None, None            # the last two frames not repeated
    for k in range(len(pos)):
        if prev is not None and before is not None and \
                all(j in out for j in range(prev + 1, k)):
            speed = np.linalg.norm(pos[prev] - pos[before], axis=1) / (prev - before)
            step = np.linalg.norm(pos[k] - pos[prev], axis=1)
            moving = np.isfinite(speed) & np.isfinite(step) & (speed >= min_speed)
            if moving.any() and np.all(step[moving] < REPEAT_FRACTION * speed[moving]) and \
                    np.isfinite(pos[k]).all(axis=1).sum() >= MIN_SEEN:
                out.append(k)
                continue
        if np.isfinite(pos[k]).any():
            before, prev = prev, k
    return out


def _extrapolate(pos: np.ndarray, k: int, at: Sequence[float], *, frames: int = 0,
                 degree: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``(len(at), J, 2)`` at places ``at`` and velocities ``(J, 2)`` at ``k``
    from a polynomial of ``degree`` through the ``frames`` (default :data:`FIT_FRAMES`)
    frames before ``k`` (NaN where a marker was not measured in enough of them)."""
    frames = frames or FIT_FRAMES
    lo = max(k - frames, 0)
    t = np.arange(lo, k, dtype=float) - k
    window = pos[lo:k]
    n_joints = pos.shape[1]
    out = np.full((len(at), n_joints, 2), np.nan)
    vel = np.full((n_joints, 2), np.nan)
    for j in range(n_joints):
        for c in range(2):
            y = window[:, j, c]
            ok = np.isfinite(y)
            if ok.sum() < degree + 2:
                continue
            coef = np.polyfit(t[ok], y[ok], degree)
            out[:, j, c] = np.polyval(coef, np.asarray(at, float) - k)
            vel[j, c] = coef[-2]
    return out, vel


SHORT_FIT_FRAMES = 3
"""... or, where that quadratic fits no shift, against a line through this many frames."""
SHIFTS = (-2, -1, 1, 2)
"""The jumps looked for, in frame intervals."""
STILL_FRACTION = 0.25
"""A marker moving less than this fraction of the least speed weighed is at rest (its steps
then the noise's, some hundredths of a pixel)."""
JUDGED_FRAMES = 3
"""A jump at a frame is judged by it and the frames after it: a whole shift that most of
them agree on (the tracker may measure the first frame after a fault with the motion before
it)."""


def _shift_of(pos: np.ndarray, k: int, m: int, min_speed: float) -> int | None:
    """The whole shift (0 or one of :data:`SHIFTS`) by which frame ``m`` lies off its place,
    judged against the quadratic through the frames before ``k`` (or, where that fits no
    shift, as just after an abrupt change of the acceleration, the line through the last
    :data:`SHORT_FIT_FRAMES`): the one that puts every moving marker within
    :data:`SHIFT_AGREEMENT` of its motion per frame; ``None`` if none does, or nothing
    moves, or frame ``m`` shows fewer than :data:`MIN_SEEN` markers; and ``None`` where
    the quadratic's frames hold the start of a moving marker's motion from rest (a step into
    or within them below :data:`STILL_FRACTION` of ``min_speed``: the release): from rest
    the motion grows faster than either fit follows (at 240 fps without blur a line through
    the first frames of the push put the next one a whole frame of motion ahead)."""
    at = [float(m + n) for n in (0, *SHIFTS)]
    for fit in ({}, {"frames": SHORT_FIT_FRAMES, "degree": 1}):
        ahead, vel = _extrapolate(pos, k, at, **fit)
        speed = np.linalg.norm(vel, axis=1)
        seen = np.isfinite(pos[m]).all(axis=1)
        moving = np.isfinite(speed) & (speed >= min_speed) & seen
        if not moving.any() or seen.sum() < MIN_SEEN:
            return None
        window = pos[max(k - FIT_FRAMES - 1, 0):k][:, moving]
        steps = np.linalg.norm(np.diff(window, axis=0), axis=2)
        if np.any(steps[np.isfinite(steps)] < STILL_FRACTION * min_speed):
            return None
        off = np.linalg.norm(pos[m][moving] - ahead[:, moving], axis=2) / speed[moving]
        fits = np.all(off < SHIFT_AGREEMENT, axis=1)
        if fits.any():
            return (0, *SHIFTS)[int(np.argmax(fits))]
    return None


def _jump(votes: list[int | None]) -> int:
    """The whole number of frame intervals by which the frames judged (their shifts,
    :func:`_shift_of`) lie off their places, 0 if none: the first does not lie on its place,
    and most of the :data:`JUDGED_FRAMES` agree on one whole shift."""
    shifted = [v for v in votes if v]
    if len(votes) < JUDGED_FRAMES or votes[0] == 0 or not shifted:
        return 0
    n = max(set(shifted), key=shifted.count)
    return n if shifted.count(n) * 2 > len(votes) else 0


class UnresolvedFault(ValueError):
    """A fault no mended clock undoes, at ``place``: a jump back onto places other frames
    hold (not a frame written twice), or a frame off its place that the frames after it do
    not follow (frames out of order)."""

    def __init__(self, place: int, what: str) -> None:
        super().__init__(what)
        self.place = place
        self.what = what


def find_faults(positions: np.ndarray, *, min_speed: float = MIN_SPEED_PX
                ) -> list[TimingFault]:
    """The first timing fault in tracked positions ``(n, J, 2)`` on the clock (NaN where a
    marker was not found; markers slower than ``min_speed`` per frame, in the positions'
    unit, are not weighed): a frame repeated (with the repeats straight after it), or
    a jump; empty if there is none. The tracks after a fault are measured with the wrong
    motion, so what lies beyond it is judged once the clip is tracked again on the mended
    clock (:func:`pipeline.analysis.track_video`).

    Raises :class:`UnresolvedFault` where no mended clock undoes what the motion shows."""
    pos = np.array(positions, dtype=float)
    repeats = _repeats(pos, min_speed)
    first_repeat = repeats[0] if repeats else len(pos)
    for k in range(FIT_FRAMES, min(first_repeat, len(pos) - JUDGED_FRAMES + 1)):
        if not np.isfinite(pos[k]).any():
            continue
        votes = [_shift_of(pos, k, m, min_speed) for m in range(k, k + JUDGED_FRAMES)]
        if votes[0] is None and np.isfinite(pos[k - 1]).any():
            votes[0] = 0          # (unmeasured is a jump only just after a gap: a left-out
            #                        repeat, after which the tracker measured it with no motion)
        n = _jump(votes)
        contradicted = any(v is not None and v != votes[0] for v in votes[1:])
        if not n and votes[0] and contradicted:
            raise UnresolvedFault(k, f"frame {{}} lies {votes[0]:+d} frame intervals off its "
                                  "place, but the frames after it do not follow (frames out "
                                  "of order?)")
        if n < 0 and (k + n < 0 or np.isfinite(pos[k + n:k]).any()):
            raise UnresolvedFault(k, f"the frames from {{}} on lie {-n} frame interval(s) "
                                  "earlier than their places, onto frames the clip holds")
        if n:                           # (back onto places a left-out repeat emptied)
            return [TimingFault(k, "jump", n)]
    run = [j for i, j in enumerate(repeats) if j == first_repeat + i]
    return [TimingFault(j, "repeated") for j in run]


def corrected_places(places: Sequence[int | None], faults: Sequence[TimingFault], *,
                     start: int = 0) -> list[int | None]:
    """The clock ``places`` (each decoded frame's place, ``None``: not read) with ``faults``
    (on places counted from ``start``) undone: a repeated frame is not read, and every frame
    from a jump on moves by its shift."""
    out = list(places)
    shift_from: list[tuple[int, int]] = []
    for f in faults:
        target = f.place + start
        if f.kind == "repeated":
            out = [None if p == target else p for p in out]
        else:
            shift_from.append((target, f.shift))
    if shift_from:
        moved = []
        for p in out:
            if p is None:
                moved.append(None)
                continue
            moved.append(p + sum(s for at, s in shift_from if p >= at))
        out = moved
    return out


def describe(fault: TimingFault, frame: int) -> str:
    """A fault in words; ``frame`` is the clip's number of the frame at its place."""
    if fault.kind == "repeated":
        return (f"frame {frame} repeats frame {frame - 1} (the same image while the robot "
                "moves): left out")
    n = abs(fault.shift)
    many = "s" if n > 1 else ""
    if fault.shift > 0:
        return (f"{n} frame{many} missing before frame {frame} (the markers jump on by "
                f"{n + 1} frames of their motion): frame {frame} and the later ones are timed "
                f"{n} interval{many} later")
    return (f"frame {frame} and the later ones lie {n} interval{many} earlier than their "
            "places (a frame written in addition to the others): timed so")
