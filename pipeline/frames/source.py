"""The readers' common contract: :class:`VideoSource` (see :mod:`pipeline.frames.video`)."""

from __future__ import annotations

import math
import queue
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, NamedTuple, Sequence

import numpy as np

from ..errors import PipelineWarning, VideoError

__all__ = ["VideoSource", "FrameRateWarning", "PLAYBACK_RATE_LIMIT_FPS", "missing_frames",
           "read_ahead", "READ_AHEAD_FRAMES", "Clock", "CoarseClock", "clock_from_timestamps",
           "EVEN_TOLERANCE", "JITTER_LIMIT"]

PLAYBACK_RATE_LIMIT_FPS = 200.0
"""A container rate below this looks like a playback rate, not a high-speed capture rate."""

TRUNCATION_SLACK_FRAMES = 1
"""Containers may over-count by one frame; more missing frames mean truncation."""


class FrameRateWarning(PipelineWarning):
    """The container's frame rate looks like a playback rate; pass the capture rate."""


def missing_frames(numbers: list[int]) -> list[int]:
    """The places on the clock that ``numbers`` (ascending) skip."""
    have = np.asarray(numbers)
    return np.setdiff1d(np.arange(have[0], have[-1] + 1), have).tolist()


EVEN_TOLERANCE = 0.01
"""Timestamps within this fraction of a frame interval (and half a tick of the container's
time base) of a whole number of intervals from the first are on an even clock."""
COARSE_TICK = 0.02
"""A container's time base coarser than this fraction of the frame interval rounds each
interval its own way (240 fps in 1/600 s ticks: 2, 3, 2, 3 ticks): the interval then first
comes from the times :data:`SPAN_FRAMES` frames apart."""
SPAN_FRAMES = 8
REPEAT_FRACTION = 0.5
"""A frame less than this fraction of an interval after the previous one is no frame of its
own: it repeats the time before (within :data:`EVEN_TOLERANCE` and half a tick), or it is off
the clock (uneven)."""


JITTER_LIMIT = 0.3
"""A frame off its place on the clock by more than :data:`EVEN_TOLERANCE` but less than this
fraction of an interval was captured at its own time (a phone's variable frame rate): it is
timed by its timestamp. Farther off, its place is not clear, and the clip is refused."""


COARSE_ONE_TICK = 0.25
"""In a clock of one tick a frame, more steps than this fraction that are not one tick are
rounding (a rate below the time base's), not frames skipped."""
COARSE_REPEATS = 0.02
"""More frames than this fraction that share the timestamp before them: a rate above the
time base's, not frames written twice."""
COARSE_TICKS = 4.0
"""A container's time base with fewer ticks than this to a frame (and no whole number of
them) rounds the frames' times too coarsely to place them (:class:`CoarseClock`)."""


def _rounded_unevenly(steps: np.ndarray, tick_s: float) -> bool:
    """Whether frame intervals of a few ticks are no whole number of them: the rounding
    then makes steps of the next number of ticks (2, 3, 2, 3), which are no multiple of the
    usual step (a frame skipped makes one), or, in one-tick steps, so many two-tick ones that
    they cannot be frames skipped (a clock of one tick a frame, with honest gaps, is read as
    it is); frames sharing a timestamp now and then (a rate above the time base's) too."""
    ticks = np.rint(steps / tick_s).astype(int)
    if float(np.mean(ticks == 0)) > COARSE_REPEATS:
        return True
    moving = ticks[ticks > 0]
    usual = int(np.median(moving))
    if usual > 1:
        return bool(np.any(moving % usual))
    return float(np.mean(moving != 1)) > COARSE_ONE_TICK


class CoarseClock(VideoError):
    """A container's time base too coarse to tell a frame's place on the clock (fewer than
    :data:`COARSE_TICKS` ticks to a frame, and no whole number of them): its timestamps say
    nothing the frames' order does not."""


@dataclass(frozen=True)
class Clock:
    """Where each decoded frame lies on the capture clock, read off the container's
    timestamps: ``places[i]`` is decoded frame ``i``'s place in frame intervals from the
    first (a frame the camera or the chain dropped leaves its place empty), ``None`` for a
    frame whose timestamp repeats the one before (it is not read)."""

    places: tuple[int | None, ...]
    interval_s: float               # the container's frame interval (its own clock)
    offsets_s: tuple[float, ...] | None = None
    """Where frames were captured at uneven times (within :data:`JITTER_LIMIT` of their
    places): each decoded frame's time after its place's (s; ``None``: an even clock)."""

    @property
    def repeated(self) -> list[int]:
        """Decoded frames that repeat the previous frame's timestamp."""
        return [i for i, p in enumerate(self.places) if p is None]

    @property
    def missing(self) -> list[int]:
        """The places on the clock that no frame fills."""
        return missing_frames([p for p in self.places if p is not None])

    @property
    def even(self) -> bool:
        """One frame at each place, none left out or repeated."""
        return not self.repeated and not self.missing


def clock_from_timestamps(times_s: Sequence[float], *, path: Path | str,
                          tick_s: float = 0.0) -> Clock:
    """The clock of a clip whose container gives each frame's time (``times_s``, in
    presentation order; ``tick_s``: the container's time base).

    The frame interval is the median interval (gaps and repeats are the exception); a frame
    less than half an interval after the previous one repeats its time. Every other frame
    lies a whole number of intervals from the first: within :data:`EVEN_TOLERANCE` on an
    even clock; frames captured at uneven times (jitter) within :data:`JITTER_LIMIT`, each
    with its offset (:attr:`Clock.offsets_s`). A frame farther off is a
    :class:`~pipeline.errors.VideoError` that names it.
    """
    t = np.asarray(times_s, dtype=float)
    if len(t) < 2:
        return Clock(tuple(range(len(t))), math.nan)
    steps = np.diff(t)
    if np.any(steps < 0):
        k = int(np.argmax(steps < 0)) + 1
        raise VideoError(f"video {path}: the timestamps run backwards at frame {k} "
                         f"({t[k] * 1e3:.3f} ms after {t[k - 1] * 1e3:.3f} ms)")
    moving = steps[steps > 0]
    if not len(moving):
        raise VideoError(f"video {path}: every frame has the same timestamp")
    interval = float(np.median(moving))
    keep = np.concatenate([[True], steps >= REPEAT_FRACTION * interval])
    if tick_s > 0 and interval < COARSE_TICKS * tick_s and _rounded_unevenly(steps, tick_s):
        raise CoarseClock(f"video {path}: its time base ({tick_s * 1e3:g} ms) is too coarse "
                          f"to place frames about {interval * 1e3:.3g} ms apart")
    spans = t[keep][SPAN_FRAMES:] - t[keep][:-SPAN_FRAMES]
    ticks = np.rint(moving / tick_s) if tick_s > 0 else None
    if tick_s > COARSE_TICK * interval and len(spans) and np.any(ticks % np.median(ticks)):
        # a time base this coarse rounds each interval its own way (where every step is a
        # whole number of the usual one, that is the interval); a gap only lengthens a span,
        # so the shorter spans hold none
        interval = float(np.percentile(spans, 25)) / SPAN_FRAMES
        keep = np.concatenate([[True], steps >= REPEAT_FRACTION * interval])
    # the interval and the clock's origin refined by a line through the frames' times at
    # their places, over ever more frames (a time base coarser than the interval rounds
    # each time its own way, so the median interval is off by up to half a tick), leaving
    # out the frames off the line
    kept = np.flatnonzero(keep)
    origin = t[0]
    tolerance = EVEN_TOLERANCE + 0.5 * tick_s / interval
    span = 2 * SPAN_FRAMES
    while True:                          # each doubling within what the fit so far pins
        use = kept[:span]
        n = np.rint((t[use] - origin) / interval)
        for off in (0.25, 4 * tolerance, 2 * tolerance):
            if len(use) < 2 or np.ptp(n) == 0:
                break
            interval, origin = (float(v) for v in np.polyfit(n, t[use], 1))
            close = np.abs(t[use] - origin - n * interval) <= off * interval
            use, n = use[close], n[close]
        if span >= len(kept):
            break
        span *= 2
    place = (t - origin) / interval
    tolerance = EVEN_TOLERANCE + 0.5 * tick_s / interval
    whole = np.rint(place)
    jittered = bool(np.any(np.abs(place - whole)[keep] > tolerance))
    near = keep & (np.abs(place - whole) <= JITTER_LIMIT)
    if jittered and near.sum() > 2:       # each frame at its own time: the clock through all
        interval, origin = (float(v) for v in np.polyfit(whole[near], t[near], 1))
        place = (t - origin) / interval
        whole = np.rint(place)
    limit = JITTER_LIMIT if jittered else tolerance
    places: list[int | None] = []
    first = int(whole[0])
    for k in range(len(t)):
        n_k = int(whole[k])
        if not keep[k] and t[k] - t[k - 1] <= tolerance * interval:
            places.append(None)                 # the time before it, repeated
            continue
        if not keep[k] or abs(place[k] - n_k) > limit:
            raise VideoError(
                f"video {path}: frame {k} is at {t[k] * 1e3:.3f} ms, {abs(place[k] - n_k):.0%} "
                f"of a frame interval off the clock of the others ({1 / interval:g} fps): "
                f"frames captured more than {JITTER_LIMIT:.0%} of an interval off an even "
                "clock (a frame rate that changes) are not analysed")
        places.append(n_k - first)
    offsets = tuple(float(v) for v in (place - whole) * interval) if jittered else None
    return Clock(tuple(places), interval, offsets)


READ_AHEAD_FRAMES = 4
"""Frames a reader decodes ahead, in a thread, while the caller works on the previous ones."""

_END = object()


class _Failed(NamedTuple):
    error: BaseException


def read_ahead(frames: Iterator, depth: int = READ_AHEAD_FRAMES) -> Iterator:
    """The items of ``frames``, produced by a thread up to ``depth`` ahead of the caller.

    Decoding (FFmpeg, OpenCV, file reads) runs outside the GIL, so it overlaps the caller's
    work on the frames already decoded. An error in ``frames`` is raised here, after the items
    produced before it. When the caller stops early (or is interrupted), the thread stops
    after the item it is producing and closes ``frames``; at most ``depth + 1`` items are held.
    """
    items: queue.Queue = queue.Queue(depth)
    stop = threading.Event()

    def put(item) -> bool:
        while not stop.is_set():
            try:
                items.put(item, timeout=0.05)
                return True
            except queue.Full:
                pass
        return False

    def produce() -> None:
        try:
            for item in frames:
                if not put(item):
                    return
            put(_END)
        except BaseException as exc:     # handed to the caller, raised there
            put(_Failed(exc))
        finally:
            close = getattr(frames, "close", None)
            if close is not None:
                close()

    worker = threading.Thread(target=produce, name="read-ahead", daemon=True)
    worker.start()
    try:
        while True:
            item = items.get()
            if item is _END:
                return
            if isinstance(item, _Failed):
                raise item.error
            yield item
    finally:
        stop.set()
        worker.join()


def _place(numbers: list[int | None], k: int) -> int | None:
    """Decoded frame ``k``'s place on the clock (a decoder that gives more frames than the
    container listed: the clock runs on from the last)."""
    if k < len(numbers):
        return numbers[k]
    last = next((n for n in reversed(numbers) if n is not None), -1)
    return last + k - len(numbers) + 1


class VideoSource:
    """Base class of the readers; use :func:`open_video`."""

    path: Path
    width: int
    height: int
    container_fps: float | None
    claimed_frames: int | None
    backend: str = ""
    bit_depth: int = 8
    """Significant bits of the grey levels (8 for ``uint8`` frames; 9–16 for ``uint16``)."""
    exposure_s: float | None = None
    """The exposure the file's header gives (``None``: not said)."""
    first_frame_number: int | None = None
    """The first frame's number relative to the trigger, where the header gives it."""
    header_trusted: bool = False
    """The header's frame rate is the capture rate (a high-speed camera's file), not a
    playback rate."""

    read_ahead: int = 0
    """Frames decoded ahead in a thread (:func:`read_ahead`; 0: none), set by
    :func:`pipeline.frames.video.open_video`."""

    frame_numbers: list[int | None] | None = None
    """Each decoded frame's place on the clock (frame intervals from the first), where frames
    are missing from the clip (see :class:`ImageFolder`, :class:`Clock`), ``None`` for a frame
    that repeats the previous frame's timestamp (not read); ``None``: one after the other."""
    repeated_frames: list[int] = []
    """Decoded frames left out because their timestamp repeats the previous frame's."""
    has_colour: bool = False
    """The file's frames have colour (8-bit chroma): :attr:`projection` can be set."""
    projection = None
    """How a colour frame is made grey (:class:`pipeline.markers.colour.Projection`); ``None``:
    the luma (a grey file's own levels)."""
    chroma_step: int = 1
    """A colour file's chroma planes have one sample every this many pixels (2: 4:2:0)."""
    colour_out: bool = False
    """Hand over the BGR frames themselves (``H×W×3``; to choose the projection from)."""
    capture_offsets_s: list[float] | None = None
    """Where the frames were captured at uneven times (the container's timestamps say so):
    each decoded frame's time after its place on the even clock (s); ``None``: even."""

    def __init__(self, path: Path, fps: float | None) -> None:
        self.path = path
        self._fps_override = fps
        self.decoded_frames: int | None = None
        self.notes: list[str] = []
        """What the reader found in the file worth telling (frames its clock skips or
        repeats), in words: the analysis warns of each."""

    @property
    def fps(self) -> float:
        """Capture rate used for timing: the override if given, else the container's."""
        if self._fps_override is not None:
            return float(self._fps_override)
        if not self.container_fps:
            raise VideoError(f"video {self.path}: the container gives no frame rate; "
                             "pass --fps with the capture rate")
        return float(self.container_fps)

    def check_frame_rate(self) -> None:
        """Warn if no override was given and the container's rate looks like a playback rate,
        or if an override disagrees with a camera header's record rate."""
        if self.header_trusted and self._fps_override is not None and self.container_fps and \
                abs(self._fps_override / self.container_fps - 1) > 1e-3:
            warnings.warn(f"video {self.path}: --fps {self._fps_override:g} differs from the "
                          f"record rate in the camera's header ({self.container_fps:g} fps); "
                          "the header's is the capture rate unless the camera was set wrong",
                          FrameRateWarning, stacklevel=2)
        if self._fps_override is None and self.container_fps and not self.header_trusted and \
                self.container_fps < PLAYBACK_RATE_LIMIT_FPS:
            warnings.warn(f"video {self.path}: the container says {self.container_fps:g} fps, "
                          "which looks like a playback rate, not a high-speed capture rate; "
                          "pass --fps with the capture rate", FrameRateWarning, stacklevel=2)

    def _decode(self) -> Iterator[np.ndarray]:  # pragma: no cover - abstract
        raise NotImplementedError

    def frames(self, start: int = 0, stop: int | None = None
               ) -> Iterator[tuple[int, np.ndarray]]:
        """Stream ``(index, grey frame)`` for ``start <= index < stop``: the index is the
        frame's place on the clock (:attr:`frame_numbers`; a missing frame is skipped). A
        colour file's frames are made grey by :attr:`projection` (or are BGR, with
        :attr:`colour_out`).

        One frame is held at a time (and :attr:`read_ahead` more, decoding). After a complete
        pass ``decoded_frames`` holds the count; a clip with fewer frames than its container
        claims raises :class:`VideoError` (truncated).
        """
        if start < 0 or (stop is not None and stop < start):
            raise ValueError(f"bad frame range {start}:{stop}")
        gen = self._decode()
        if self.read_ahead > 0:
            gen = read_ahead(gen, self.read_ahead)
        n = 0
        numbers = self.frame_numbers
        try:
            for n, frame in enumerate(gen, start=1):
                i = n - 1 if numbers is None else _place(numbers, n - 1)
                if i is None:                 # its timestamp repeats the previous frame's
                    continue
                if stop is not None and i >= stop:
                    return
                if i >= start:
                    yield i, frame
        finally:
            close = getattr(gen, "close", None)
            if close is not None:
                close()
        if stop is not None and n >= stop:  # the decoder was told where to stop
            return
        self.decoded_frames = n
        if n == 0:
            raise VideoError(f"video {self.path}: no frame could be decoded (corrupt or not "
                             "a video)")
        if self.claimed_frames and n + TRUNCATION_SLACK_FRAMES < self.claimed_frames:
            raise VideoError(f"video {self.path}: truncated or corrupt: the container claims "
                             f"{self.claimed_frames} frames but only {n} could be decoded")

    def count_frames(self) -> int:
        """Decode the whole clip and return its true frame count."""
        for _ in self.frames():
            pass
        return int(self.decoded_frames)

    def metadata(self) -> dict:
        meta = {"path": str(self.path), "fps": self.fps, "container_fps": self.container_fps,
                "frames": self.decoded_frames if self.decoded_frames is not None
                else self.claimed_frames, "width": self.width, "height": self.height,
                "backend": self.backend, "bit_depth": self.bit_depth}
        if self.frame_numbers is not None:
            meta["missing_frames"] = missing_frames([n for n in self.frame_numbers
                                                     if n is not None])
        if self.repeated_frames:
            meta["repeated_frames"] = list(self.repeated_frames)
        if self.exposure_s is not None:
            meta["header_exposure_s"] = self.exposure_s
        if self.first_frame_number is not None:
            meta["first_frame_number"] = self.first_frame_number
        return meta

    def close(self) -> None:
        pass

    def __enter__(self) -> "VideoSource":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
