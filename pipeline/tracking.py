"""Follow the joint markers B, A, D, F through a clip.

Identities come from the linkage topology in the first (static) frame: B on top, F at the
bottom, A left, D right (:func:`pipeline.markers.find_robot`). Each later frame is searched only
near the predicted positions, so the cost does not grow with the image size: B and F are
predicted from their recent motion; the knees A and D from the measured B and F and the link
length (the two intersections of circles of radius L about B and F: A the left one, D the
right one), which also keeps them from swapping. Candidates inside each search window are
matched to the predictions by optimal assignment (``scipy.optimize.linear_sum_assignment``).
Missed detections, and knees so close that their markers touch (the legs straighten in flight),
become flagged gaps, never a wrong blob; a marker missing for ``max_gap`` frames, or leaving the
image, is lost for good and reported with the frame where it was lost.
"""

from __future__ import annotations

import itertools
import logging
import math
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from . import columns as col
from .errors import TrackingError, VideoError
from .markers import (Measurement, RobotDetection, blur_crop, centroid, crop_blur_variance,
                      estimate_noise, find_robot, measure, window)
from .video import VideoSource

log = logging.getLogger(__name__)

__all__ = ["Tracks", "track", "TRACK_COLUMNS"]

TRACK_COLUMNS = (col.FRAME, col.T, col.MARKER, col.X_PX, col.Y_PX, col.DETECTED, col.QUALITY)
B, A, D, F = range(4)
PREFETCH = 0
BLUR_SAMPLES = 64
BLUR_CROPS = BLUR_SAMPLES + 8   # spares for samples whose blur cannot be measured
LIFT_PX = 1.5  # the foot has clearly left the ground (for on_lift)
_GAP_ROW = (math.nan,) * 8 + (0.0,) * 4   # a frame's row with every marker in a gap


@dataclass(frozen=True, eq=False)
class Tracks:
    """Tracked marker positions.

    ``table`` is long-format, one row per frame and marker, columns ``frame, t_s, marker, x_px,
    y_px, detected, quality`` (``quality``: marker contrast over noise σ; 0 in gaps, where the
    position is NaN). ``gaps`` lists ``(marker, first_frame, last_frame, reason)``; ``lost``
    maps a marker lost for good to the frame where it was lost.
    """

    table: pd.DataFrame
    fps: float
    width: int
    height: int
    polarity: int
    marker_radius_px: float
    noise_sigma: float
    link_length_px: float
    n_frames: int
    gaps: list = field(default_factory=list)
    lost: dict = field(default_factory=dict)
    video: dict = field(default_factory=dict)
    exposure_frames: float = math.nan   # exposure from motion blur, in frame intervals
    exposure_samples: int = 0
    crops: dict = field(default_factory=dict, repr=False)   # frame → the robot's region
    crop_origin: tuple = (0, 0)                              # (x0, y0) of the crops in px

    def positions(self) -> np.ndarray:
        """Array ``(n_frames, 4, 2)`` of pixel positions (B, A, D, F), NaN in gaps."""
        out = np.full((self.n_frames, 4, 2), np.nan)
        t = self.table
        for k, name in enumerate(col.JOINTS):
            rows = t[t[col.MARKER] == name]
            out[rows[col.FRAME].to_numpy(), k, 0] = rows[col.X_PX].to_numpy()
            out[rows[col.FRAME].to_numpy(), k, 1] = rows[col.Y_PX].to_numpy()
        return out

    def wide(self) -> pd.DataFrame:
        """One row per frame: ``frame, t_s, B_x_px, B_y_px, ..., F_y_px``."""
        pos = self.positions()
        data = {col.FRAME: np.arange(self.n_frames), col.T: np.arange(self.n_frames) / self.fps}
        for k, name in enumerate(col.JOINTS):
            data[f"{name}_x_px"], data[f"{name}_y_px"] = pos[:, k, 0], pos[:, k, 1]
        return pd.DataFrame(data)


def _tracks_table(pos: np.ndarray, quality: np.ndarray, fps: float) -> pd.DataFrame:
    n = pos.shape[0]
    frames = np.repeat(np.arange(n), 4)
    return pd.DataFrame({
        col.FRAME: frames,
        col.T: frames / fps,
        col.MARKER: np.tile(np.array(col.JOINTS), n),
        col.X_PX: pos[:, :, 0].ravel(),
        col.Y_PX: pos[:, :, 1].ravel(),
        col.DETECTED: np.isfinite(pos[:, :, 0]).ravel(),
        col.QUALITY: quality.ravel(),
    })


def _knees_from(b: tuple, f: tuple, l_ba: float, l_af: float):
    """Left and right intersections of circles |P−B| = l_ba, |P−F| = l_af (image coords)."""
    ax, ay = f[0] - b[0], f[1] - b[1]
    dist = math.hypot(ax, ay)
    if dist < 1e-9:
        return None
    ux, uy = ax / dist, ay / dist
    along = (l_ba * l_ba - l_af * l_af + dist * dist) / (2 * dist)
    off = math.sqrt(max(l_ba * l_ba - along * along, 0.0))
    bx, by = b[0] + along * ux, b[1] + along * uy
    p, q = (bx + off * uy, by - off * ux), (bx - off * uy, by + off * ux)
    return (p, q) if p[0] <= q[0] else (q, p)


class _Marker:
    """A marker's recent detections (frame, x, y) and its gap state."""

    __slots__ = ("name", "history", "contrast_ref", "gap_start", "gap_reason", "lost_at",
                 "last", "vel", "background", "background_age")

    def __init__(self, name: str, pos) -> None:
        self.name = name
        self.history: deque[tuple[int, float, float]] = deque(maxlen=3)
        self.contrast_ref = 0.0
        self.gap_start: int | None = None
        self.gap_reason = ""
        self.lost_at: int | None = None
        self.last = (float(pos[0]), float(pos[1]))
        self.vel = (0.0, 0.0)
        self.background = 0.0
        self.background_age = 1 << 30   # no surround level known yet

    @property
    def speed(self) -> float:
        return math.hypot(*self.vel)

    @property
    def surround_known(self) -> bool:
        """Whether the last surround (background) level may stand in for the ring's: it
        changes slowly, so it is measured afresh every 8 frames and after a gap."""
        return self.gap_start is None and self.background_age < 8

    def age_surround(self) -> None:
        """Count a measurement at the prediction (see :attr:`surround_known`)."""
        self.background_age = self.background_age + 1 if self.surround_known else 0

    def predict(self, i: int) -> tuple[float, float]:
        h = self.history
        if not h:
            return self.last
        i1, x1, y1 = h[-1]
        if len(h) == 3 and i - i1 == 1 and i1 - h[0][0] == 2:
            (_, xa, ya), (_, xb, yb) = h[0], h[1]
            return (3 * x1 - 3 * xb + xa, 3 * y1 - 3 * yb + ya)  # constant acceleration
        return (x1 + self.vel[0] * (i - i1), y1 + self.vel[1] * (i - i1))

    def accept(self, i: int, x: float, y: float) -> None:
        h = self.history
        if h:
            i0, x0, y0 = h[-1]
            di = i - i0 if i - i0 > 1 else 1
            self.vel = ((x - x0) / di, (y - y0) / di)
        h.append((i, x, y))
        self.last = (x, y)


def track(source: VideoSource, *, polarity: int | None = None,
          marker_diameter_px: float | None = None, start: int = 0, stop: int | None = None,
          max_gap: int = 60, overlay: str | Path | None = None,
          progress: Callable[[int], None] | None = None,
          on_lift: Callable[["Tracks"], None] | None = None, lift_window: int = 50,
          keep_crops: bool = False) -> Tracks:
    """Track B, A, D, F through ``source`` (streamed: frames are not kept).

    Parameters
    ----------
    source
        An opened video (:func:`pipeline.video.open_video`).
    polarity
        ``+1`` light markers, ``-1`` dark markers, ``None``: detected from the first frame.
    marker_diameter_px
        Marker disc diameter; ``None``: measured on the first frame.
    start, stop
        Frame range to track (0-based, stop exclusive).
    max_gap
        A marker missing for more frames than this is lost for good.
    overlay
        Write a video with the tracked markers and identities drawn, for checking by eye.
    progress
        Called with each frame index.
    on_lift
        Called once with the tracks so far when the foot has risen clearly (1.5 px) and
        ``lift_window`` more frames have been tracked: the take-off analysis can start while
        the rest of the clip is tracked.
    keep_crops
        Keep the robot's region of every other frame from just before it starts to move
        until ``lift_window`` frames after the lift (``Tracks.crops``; bounded memory), for
        a strip of frames in the report without decoding the clip again.

    Raises
    ------
    TrackingError
        If the first frame does not show the four markers of the robot.
    VideoError
        If the clip cannot be decoded.
    """
    fps = source.fps
    frames = source.frames(start, stop, prefetch=PREFETCH)
    try:
        i0, f0 = next(frames)
        f0 = f0.copy()
    except StopIteration:
        raise VideoError(f"video {source.path}: no frame in the range {start}:{stop}") from None
    try:
        i1, f1 = next(frames)
        f1 = f1.copy()
    except StopIteration:
        raise TrackingError(f"video {source.path}: a clip of one frame cannot be tracked") \
            from None
    noise = estimate_noise(f0, f1)
    det: RobotDetection = find_robot(f0, noise=noise, polarity=polarity,
                                     diameter_px=marker_diameter_px, path=str(source.path))
    radius, pol = det.radius, det.polarity
    if marker_diameter_px is None and radius < 2.0:
        raise TrackingError(f"video {source.path}: markers of {2 * radius:.1f} px are too small "
                            "to measure (need a diameter of at least 4 px)")
    pts = det.positions
    l_ba = float(np.mean([np.hypot(*(pts[B] - pts[A])), np.hypot(*(pts[B] - pts[D]))]))
    l_af = float(np.mean([np.hypot(*(pts[A] - pts[F])), np.hypot(*(pts[D] - pts[F]))]))
    state = _State(det, noise, l_ba, l_af, source.width, source.height, max_gap)
    try:
        state.calibrate_levels(f0)
    except TrackingError as exc:
        raise TrackingError(f"video {source.path}: {exc}") from None
    results = _Results()
    writer = _Overlay(overlay, fps, source.width, source.height) if overlay else None
    n = 0
    ok = False
    foot_rest, lift_at, moving_at = float(pts[F][1]), None, None
    meta = source.metadata()
    crops: dict[int, np.ndarray] = {}
    recent: list[tuple[int, np.ndarray]] = []
    box = _crop_box(pts, det.link_length_px, radius, source.width, source.height)

    def partial(n_: int) -> Tracks:
        exposure_, samples_ = state.exposure()
        pos_, qual_ = results.arrays()
        return Tracks(_tracks_table(pos_, qual_, fps), fps, source.width,
                      source.height, pol, radius, noise, det.link_length_px, n_,
                      list(state.gaps), dict(state.lost), meta, exposure_, samples_,
                      dict(crops), box[:2])
    try:
        for i, frame in itertools.chain([(i0, f0), (i1, f1)], frames):
            k = i - start
            row = state.step(frame, k)
            results.append(row)
            if writer is not None:
                writer.write(frame, np.reshape(row[:8], (4, 2)), k)
            if progress is not None:
                progress(i)
            n = k + 1
            if lift_at is None and foot_rest - row[7] > LIFT_PX:
                lift_at = k
            if keep_crops and (lift_at is None or k <= lift_at + lift_window) and k % 2 == 0:
                crop = frame[box[1]:box[3], box[0]:box[2]].copy()
                if moving_at is None:
                    recent = (recent + [(k, crop)])[-5:]  # the frames just before it moves
                    if np.nanmax(np.abs(np.reshape(row[:8], (4, 2)) - pts)) > LIFT_PX:
                        moving_at = k
                        crops.update(recent)
                else:
                    crops[k] = crop
            if on_lift is not None and lift_at is not None and k == lift_at + lift_window:
                on_lift(partial(n))
                on_lift = None
        ok = True
    finally:
        if writer is not None:
            writer.close(keep=ok)
    pos, qual = results.arrays()
    state.finish(n)
    for name, frame in state.lost.items():
        log.warning("video %s: marker %s lost for good at frame %d", source.path, name,
                    frame + start)
    exposure, samples = state.exposure()
    return Tracks(_tracks_table(pos, qual, fps), fps, source.width, source.height, pol, radius,
                  noise, det.link_length_px, n, state.gaps, state.lost, source.metadata(),
                  exposure, samples, crops, box[:2])


class _Results:
    """The rows of :meth:`_State.step`, gathered into arrays in blocks."""

    BLOCK = 256

    def __init__(self) -> None:
        self.blocks: list[np.ndarray] = []
        self.rows: list[tuple] = []

    def append(self, row: tuple) -> None:
        self.rows.append(row)
        if len(self.rows) == self.BLOCK:
            self.blocks.append(np.array(self.rows, np.float64))
            self.rows = []

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(n, 4, 2)`` and qualities ``(n, 4)`` of the frames so far."""
        table = np.concatenate(self.blocks + [np.array(self.rows, np.float64).reshape(-1, 12)])
        return table[:, :8].reshape(-1, 4, 2), table[:, 8:]


def _crop_box(pts: np.ndarray, link_px: float, radius: float, width: int, height: int):
    """The region the robot occupies from the charged pose to its early flight (x0, y0, x1,
    y1): 1.8 links either side of the foot, from below it to 4.5 links above it."""
    fx, fy = pts[F]
    x0, x1 = int(max(fx - 1.8 * link_px, 0)), int(min(fx + 1.8 * link_px, width))
    y0, y1 = int(max(fy - 4.5 * link_px, 0)), int(min(fy + 4 * radius, height))
    return x0, y0, x1, y1


class _State:
    """Per-frame tracking state machine."""

    def __init__(self, det: RobotDetection, noise: float, l_ba: float, l_af: float,
                 width: int, height: int, max_gap: int) -> None:
        self.radius, self.pol, self.noise = det.radius, det.polarity, noise
        self.l_ba, self.l_af = l_ba, l_af
        self.width, self.height, self.max_gap = width, height, max_gap
        self.markers = [_Marker(n, det.positions[k]) for k, n in enumerate(col.JOINTS)]
        self.gaps: list = []
        self.lost: dict = {}
        self.merge_distance = 3.0 * self.radius
        self._kernel = np.ones((3, 3), np.uint8)
        self._peak_level = 0.0
        self._ref_masses: list[list[float]] = [[] for _ in range(4)]
        self._mass_limit = [math.inf] * 4
        self._blur: list[float] = []      # exposure² estimates (frames²) from B and F
        self._blur_crops: list[tuple] = []   # their pixels, measured when asked for (exposure)
        self._blur_taken = 0
        self._mass_known = False          # every marker's mass limit set (for _fast_step)
        self._windows: dict[int, tuple] = {}  # blur in half pixels → window, weights buffer
        self._half_r2, self._two_r2 = (0.5 * self.radius) ** 2, (2.0 * self.radius) ** 2
        self._q_scale = max(noise, 1e-6)       # quality: contrast in noise σ

    def calibrate_levels(self, frame: np.ndarray) -> None:
        """Reference contrast and background of each marker, from the first frame."""
        levels = []
        for m in self.markers:
            meas = measure(frame, *m.last, radius=self.radius, polarity=self.pol,
                           noise=self.noise)
            if meas is None:
                raise TrackingError(f"marker {m.name} cannot be measured in the first frame")
            m.contrast_ref = meas.contrast
            bg = meas.background if self.pol > 0 else 255.0 - meas.background
            levels.append(bg + 0.3 * meas.contrast)
        self._peak_level = min(levels)

    # -- measurement within a search window ---------------------------------------------
    def _search(self, frame: np.ndarray, p, speed: float, gap: int):
        r = self.radius
        half = int(math.ceil(r + 3 + speed + 2 * min(gap, 10)))
        x0, y0 = int(round(p[0])) - half, int(round(p[1])) - half
        x1, y1 = x0 + 2 * half + 1, y0 + 2 * half + 1
        margin = int(math.ceil(2 * r + 4))
        if x0 < -margin or y0 < -margin or x1 > self.width + margin or \
                y1 > self.height + margin:
            return "outside", []
        cx0, cy0 = max(x0, 0), max(y0, 0)
        roi = frame[cy0:min(y1, self.height), cx0:min(x1, self.width)]
        if roi.shape[0] < 3 or roi.shape[1] < 3:
            return "outside", []
        k = max(3, int(round(r)) | 1)
        sm = cv2.blur(roi, (k, k))
        if self.pol < 0:
            sm = 255 - sm
        peaks = sm == cv2.dilate(sm, self._kernel)
        peaks &= sm > self._peak_level
        ys, xs = np.nonzero(peaks)
        return "ok", [(float(x + cx0), float(y + cy0)) for x, y in zip(xs, ys)]

    def _measure_near(self, frame, p, speed, gap, exclude=(), k=0, trusted=False):
        """Measure marker ``k`` near ``p``: at ``p`` itself first when the prediction is good
        to a pixel (no gap, or ``trusted``: the knees from B, F and the link lengths), else
        at the best candidate of a search window around it."""
        ref = self.markers[k].contrast_ref
        two_r = 2 * self.radius
        mk = self.markers[k]
        if gap == 0 or trusted:
            c = self._quick(frame, k, p, exclude)
            mk.age_surround()
            if c is not None:
                mk.background = c[3]
                return "ok", Measurement(c[0], c[1], c[2], c[3], c[4], math.nan)
        status, cands = self._search(frame, p, speed, gap)
        if status != "ok":
            return status, None
        cands.sort(key=lambda c: (c[0] - p[0]) ** 2 + (c[1] - p[1]) ** 2)
        gate = self.radius + 3 + speed + 2 * min(gap, 10)
        for c in cands[:3]:
            m = measure(frame, c[0], c[1], radius=self.radius, polarity=self.pol,
                        noise=self.noise, blur_px=speed, with_radius=False)
            if m is None or m.contrast < 0.4 * ref:
                continue
            if math.hypot(m.x - p[0], m.y - p[1]) > gate:
                continue
            if any(math.hypot(m.x - q[0], m.y - q[1]) < two_r for q in exclude):
                continue
            mk.background, mk.background_age = m.background, 0
            return "ok", m
        return "missed", None

    # -- one frame --------------------------------------------------------------------------
    def step(self, frame: np.ndarray, i: int) -> tuple:
        """Track frame ``i``: returns ``(Bx, By, Ax, Ay, Dx, Dy, Fx, Fy, qB, qA, qD, qF)``,
        the positions (px; NaN in gaps) and qualities (0 in gaps)."""
        row = self._fast_step(frame, i)
        if row is not None:
            return row
        out = list(_GAP_ROW)
        mk = self.markers
        found: dict = {}
        reasons: dict[int, str] = {}
        # B and F first: their own motion predicts them
        for k in (B, F):
            m = mk[k]
            if m.lost_at is not None:
                continue
            status, meas = self._measure_near(frame, m.predict(i), m.speed, self._gap_len(m, i),
                                              k=k)
            if meas is not None and self._mass_ok(k, meas):
                found[k] = meas
            else:
                reasons[k] = status if meas is None else "merged"
        # the knees: from B and F by the link lengths when both were measured
        pa, pd_ = mk[A].predict(i), mk[D].predict(i)
        trusted = False
        if B in found and F in found:
            knees = _knees_from((found[B].x, found[B].y), (found[F].x, found[F].y),
                                self.l_ba, self.l_af)
            if knees is not None:
                pa, pd_ = knees
                trusted = True
        dv = math.hypot(mk[A].vel[0] - mk[D].vel[0], mk[A].vel[1] - mk[D].vel[1])
        if math.hypot(pa[0] - pd_[0], pa[1] - pd_[1]) < self.merge_distance + 0.5 * dv:
            for k in (A, D):
                if mk[k].lost_at is None:
                    reasons[k] = "merged"
        else:
            cands = {}
            exclude = [(found[j].x, found[j].y) for j in (B, F) if j in found]
            for k, p in ((A, pa), (D, pd_)):
                if mk[k].lost_at is not None:
                    continue
                status, meas = self._measure_near(frame, p, mk[k].speed,
                                                  self._gap_len(mk[k], i), exclude, k=k,
                                                  trusted=trusted)
                if meas is None:
                    reasons[k] = status
                elif not self._mass_ok(k, meas):
                    reasons[k] = "merged"
                else:
                    cands[k] = (p, meas)
            found.update(self._assign_knees(cands, reasons))
            self._check_sides(found, reasons)
        for k in range(4):
            m = mk[k]
            if m.lost_at is not None:
                continue
            if k in found:
                meas = found[k]
                out[2 * k], out[2 * k + 1] = meas.x, meas.y
                out[8 + k] = meas.contrast / self._q_scale
                self._close_gap(m, i)
                if k in (B, F) and self._blur_taken < BLUR_CROPS:
                    self._sample_blur(frame, m, meas.x, meas.y, i)
                m.accept(i, meas.x, meas.y)
            else:
                self._open_gap(m, i, reasons.get(k, "missed"))
        return tuple(out)

    def _fast_step(self, frame: np.ndarray, i: int) -> tuple | None:
        """The usual frame, in few steps: B and F tracked without a gap and found where they
        were predicted, and either both knees found where B, F and the link lengths put
        them (also after a gap) or the knees merged.
        Gives exactly the row the general path of :meth:`step` gives; returns None, having
        changed nothing, for any other frame.

        It runs between two frames' decoding, which leaves little of it in the processor's
        caches, so it keeps to few library calls: per marker two OpenCV calls and one small
        matrix product (:meth:`_quick`), plain floats otherwise."""
        mk = self.markers
        if not self._mass_known:
            self._mass_known = all(math.isfinite(v) for v in self._mass_limit)
            if not self._mass_known:
                return None
        mb, ma, md, mf = mk
        if mb.gap_start is not None or mb.lost_at is not None or \
                mf.gap_start is not None or mf.lost_at is not None:
            return None
        quick, limit = self._quick, self._mass_limit     # a heavier blob is two merged discs
        b = quick(frame, B, mb.predict(i))
        if b is None or b[4] >= limit[B]:
            return None
        f = quick(frame, F, mf.predict(i))
        if f is None or f[4] >= limit[F]:
            return None
        bx, by, fx, fy = b[0], b[1], f[0], f[1]
        knees = _knees_from((bx, by), (fx, fy), self.l_ba, self.l_af)
        if knees is None:
            return None
        pa, pd_ = knees
        va, vd = ma.vel, md.vel
        if math.hypot(pa[0] - pd_[0], pa[1] - pd_[1]) < \
                self.merge_distance + 0.5 * math.hypot(va[0] - vd[0], va[1] - vd[1]):
            a = d = None      # the knees' markers touch: both become gaps
        else:
            if ma.lost_at is not None or md.lost_at is not None:
                return None
            a = quick(frame, A, pa, ((bx, by), (fx, fy)))
            if a is None or a[4] >= limit[A]:
                return None
            d = quick(frame, D, pd_, ((bx, by), (fx, fy)))
            if d is None or d[4] >= limit[D]:
                return None
            ax, ay, dx, dy = a[0], a[1], d[0], d[1]
            if (ax - dx) * (ax - dx) + (ay - dy) * (ay - dy) < self._two_r2:  # one disc twice
                return None
            # each knee nearest its own prediction, and on its own side of the B→F axis
            if not (math.hypot(pa[0] - ax, pa[1] - ay) < math.hypot(pa[0] - dx, pa[1] - dy)
                    and math.hypot(pd_[0] - dx, pd_[1] - dy)
                    < math.hypot(pd_[0] - ax, pd_[1] - ay)):
                return None
            ux, uy = fx - bx, fy - by
            if ux * (ay - by) - uy * (ax - bx) < 0 or ux * (dy - by) - uy * (dx - bx) > 0:
                return None
        q_scale = self._q_scale
        sample = self._blur_taken < BLUR_CROPS
        row = list(_GAP_ROW)
        for k, c in enumerate((b, a, d, f)):
            m = mk[k]
            if c is None:
                if m.lost_at is None:
                    self._open_gap(m, i, "merged")
                continue
            m.age_surround()
            if m.gap_start is not None:
                self._close_gap(m, i)
            m.background = c[3]
            if sample and (k == B or k == F):
                self._sample_blur(frame, m, c[0], c[1], i)
            m.accept(i, c[0], c[1])
            row[2 * k], row[2 * k + 1], row[8 + k] = c[0], c[1], c[2] / q_scale
        return tuple(row)

    def _quick(self, frame: np.ndarray, k: int, p, exclude=()):
        """Marker ``k`` measured at its prediction ``p`` itself: the :func:`centroid` there if
        it lies within half a radius of ``p``, stands out (contrast above 0.6 of the first
        frame's) and is no other marker's (two radii from each point of ``exclude``), else
        None; changes nothing. The surround level is the last one known, measured afresh
        every 8 frames and after a gap (the surround changes slowly)."""
        m = self.markers[k]
        speed = m.speed
        blur = math.ceil(2.0 * speed)   # the window grows in steps of half a pixel
        win = self._windows.get(blur)
        if win is None:
            w = window(self.radius, speed)
            buf = np.empty((w[4], w[4]))
            win = self._windows[blur] = (w, (buf, buf.reshape(-1)))
        c = centroid(frame, p[0], p[1], win[0], self.pol, self.noise,
                     m.background if m.surround_known else None, 3, False, win[1])
        if c is None:
            return None
        ex, ey = c[0] - p[0], c[1] - p[1]
        if ex * ex + ey * ey >= self._half_r2 or c[2] <= 0.6 * m.contrast_ref:
            return None
        for qx, qy in exclude:
            ex, ey = c[0] - qx, c[1] - qy
            if ex * ex + ey * ey < self._two_r2:
                return None
        return c

    def _sample_blur(self, frame: np.ndarray, m: _Marker, x: float, y: float, i: int) -> None:
        """Exposure from the motion blur of a fast marker (its speed from the last frames).

        Only the marker's pixels are kept here; their blur is measured when the exposure is
        asked for, outside the loop over frames (whose decoding leaves the measuring code
        out of the processor's caches)."""
        if m.history and m.history[-1][0] == i - 1:
            _, x0, y0 = m.history[-1]
            vx, vy = x - x0, y - y0
            speed = math.hypot(vx, vy)
            if speed > 1.5:
                crop = blur_crop(frame, x, y, radius=self.radius, blur_px=speed)
                if crop is not None:
                    self._blur_crops.append((*crop, (vx / speed, vy / speed), speed))
                    self._blur_taken += 1

    def exposure(self) -> tuple[float, int]:
        """Median exposure (frames) from the first :data:`BLUR_SAMPLES` blur samples that
        could be measured, NaN without fast motion."""
        for crop, x, y, direction, speed in self._blur_crops:
            d = crop_blur_variance(crop, x, y, radius=self.radius, polarity=self.pol,
                                   direction=direction, blur_px=speed)
            if math.isfinite(d) and len(self._blur) < BLUR_SAMPLES:
                self._blur.append(12.0 * d / speed**2)
        self._blur_crops.clear()
        if len(self._blur) < 5:
            return math.nan, len(self._blur)
        return math.sqrt(max(float(np.median(self._blur)), 0.0)), len(self._blur)

    def _assign_knees(self, cands: dict, reasons: dict) -> dict:
        """Optimal assignment of the knee measurements to the knee predictions."""
        if len(cands) < 2:
            return {k: v[1] for k, v in cands.items()}
        keys = sorted(cands)
        (pa, ma), (pd_, md) = cands[keys[0]], cands[keys[1]]
        if math.hypot(ma.x - md.x, ma.y - md.y) < 2 * self.radius:  # the same disc twice
            for k in keys:
                reasons[k] = "merged"
            return {}
        cost = np.array([[math.hypot(p[0] - m.x, p[1] - m.y) for m in (ma, md)]
                         for p in (pa, pd_)])
        if cost[0, 0] < cost[0, 1] and cost[1, 1] < cost[1, 0]:  # each nearest its own
            return {keys[0]: ma, keys[1]: md}
        rows, cols = linear_sum_assignment(cost)
        meas = (ma, md)
        return {keys[r]: meas[c] for r, c in zip(rows, cols)}

    def _check_sides(self, found: dict, reasons: dict) -> None:
        """A must lie left of the B→F axis and D right of it; never keep a swapped pair."""
        if not (B in found and F in found):
            return
        bx, by = found[B].x, found[B].y
        ax, ay = found[F].x - bx, found[F].y - by
        for k, want in ((A, 1.0), (D, -1.0)):
            if k not in found:
                continue
            side = ax * (found[k].y - by) - ay * (found[k].x - bx)  # > 0: left of B→F
            if side * want < 0:
                del found[k]
                reasons[k] = "wrong side"

    def _mass_ok(self, k: int, meas) -> bool:
        """A blob much heavier than the marker was in the first frames is two merged discs."""
        refs = self._ref_masses[k]
        if len(refs) < 5:
            refs.append(meas.mass)
            if len(refs) == 5:
                self._mass_limit[k] = 1.6 * float(np.median(refs)) + 50 * self.noise
            return True
        return meas.mass < self._mass_limit[k]

    def _gap_len(self, m: _Marker, i: int) -> int:
        return 0 if m.gap_start is None else i - m.gap_start

    def _open_gap(self, m: _Marker, i: int, reason: str) -> None:
        if m.gap_start is None:
            m.gap_start, m.gap_reason = i, reason
        if reason == "outside" or i - m.gap_start >= self.max_gap:
            m.lost_at = m.gap_start
            self.lost[m.name] = m.gap_start
            why = "left the image" if reason == "outside" else f"not found ({m.gap_reason})"
            self.gaps.append((m.name, m.gap_start, None, f"lost: {why}"))

    def _close_gap(self, m: _Marker, i: int) -> None:
        if m.gap_start is not None:
            self.gaps.append((m.name, m.gap_start, i - 1, m.gap_reason))
            m.gap_start = None

    def finish(self, n: int) -> None:
        for m in self.markers:
            if m.gap_start is not None and m.lost_at is None:
                self.gaps.append((m.name, m.gap_start, n - 1, m.gap_reason + " (to the end)"))


class _Overlay:
    """Writes the tracked markers and identities over the frames (MPEG-4)."""

    COLOURS = {0: (60, 60, 255), 1: (60, 220, 60), 2: (255, 160, 40), 3: (0, 220, 255)}

    def __init__(self, path, fps: float, width: int, height: int) -> None:
        self.path = Path(path)
        # written beside under a temporary name, renamed into place when tracking succeeded
        self.partial = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix or '.mp4'}")
        self.writer = cv2.VideoWriter(str(self.partial), cv2.VideoWriter_fourcc(*"mp4v"),
                                      min(fps, 1000.0), (width, height), isColor=True)
        if not self.writer.isOpened():
            raise VideoError(f"overlay {self.path}: cannot be written")

    def write(self, frame: np.ndarray, pos: np.ndarray, i: int) -> None:
        img = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
        for k, name in enumerate(col.JOINTS):
            x, y = pos[k]
            if not np.isfinite(x):
                continue
            c = self.COLOURS[k]
            cv2.circle(img, (int(round(x * 16)), int(round(y * 16))), 10 * 16, c, 1,
                       cv2.LINE_AA, 4)
            cv2.putText(img, name, (int(x) + 12, int(y) - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, c,
                        1, cv2.LINE_AA)
        cv2.putText(img, f"#{i}", (8, img.shape[0] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (255, 255, 255), 1, cv2.LINE_AA)
        self.writer.write(img)

    def close(self, *, keep: bool) -> None:
        self.writer.release()
        if keep:
            self.partial.replace(self.path)
        else:
            self.partial.unlink(missing_ok=True)
