"""What is done with the frames while they are tracked: consumers of
:meth:`pipeline.tracking.Tracking.rows`, which the caller connects.

* :class:`Overlay` writes a video with the tracked markers drawn, for checking by eye (H.264
  at a viewing rate);
* :class:`Crops` keeps the robot's region of some frames around the take-off, for the strip
  of frames in the report without decoding the clip again.

Each is called with every :class:`~pipeline.tracking.TrackedFrame`, in order.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from .columns import A, B, D, F
from .errors import VideoError
from .frames.video import to_8bit
from .frames.writer import VIEWING_FPS, PyAVWriter
from .output import staged_files
from .tracking import TrackedFrame, Tracking

__all__ = ["Crops", "FrameCrops", "Overlay", "staged_overlay", "LIFT_PX", "crop_box"]

LIFT_PX = 1.5
"""The foot has clearly left the ground (and the robot has started to move) when it is this
far from its first position."""


class Overlay:
    """Writes the tracked markers, their links and identities over the frames into ``path``:
    H.264 played at ``fps`` (a viewing rate: the capture's slow motion, said in each frame's
    label with its frame number and time), rings the size of the markers. A context manager:
    on an error the file is removed. (Write it into a staging folder: :func:`staged_overlay`.)
    """

    COLOURS = {0: (60, 60, 255), 1: (60, 220, 60), 2: (255, 160, 40), 3: (0, 220, 255)}
    LINKS = ((B, A), (B, D), (A, F), (D, F))

    def __init__(self, path: str | Path, tracking: Tracking, fps: float = VIEWING_FPS) -> None:
        src = tracking.source
        self.path = Path(path)
        self.bit_depth = src.bit_depth
        self.size = (src.width, src.height)
        self.capture_fps = src.fps
        self.slower = src.fps / fps
        self.ring_px = max(1.6 * tracking.marker_radius_px, tracking.marker_radius_px + 3.0)
        self.joints = tracking.joints
        even = (src.width + src.width % 2, src.height + src.height % 2)   # for yuv420p
        try:
            self.writer = PyAVWriter.viewing(self.path, fps, *even)
        except Exception as exc:        # FFmpeg's own errors: a folder, a full disk, a codec
            raise VideoError(f"overlay {self.path}: cannot be written ({exc})") from None
        self.pad = (even[0] - src.width, even[1] - src.height)

    def __call__(self, row: TrackedFrame) -> None:
        if row.frame is None:             # missing from the clip: a black frame, labelled
            img = np.zeros((self.size[1], self.size[0], 3), np.uint8)
        else:
            img = to_8bit(row.frame, self.bit_depth)
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()
        scale = 16
        pos = row.positions
        for i, j in (self.LINKS if len(pos) == 4 else ((0, 1),)):
            if np.isfinite(pos[[i, j]]).all():
                cv2.line(img, tuple(int(round(v * scale)) for v in pos[i]),
                         tuple(int(round(v * scale)) for v in pos[j]), (200, 200, 200), 1,
                         cv2.LINE_AA, 4)
        for k, name in enumerate(self.joints):
            x, y = pos[k]
            if not np.isfinite(x):
                continue
            c = self.COLOURS[3 * k if len(pos) == 2 else k % 4]
            cv2.circle(img, (int(round(x * scale)), int(round(y * scale))),
                       int(round(self.ring_px * scale)), c, 1, cv2.LINE_AA, 4)
            cv2.putText(img, name, (int(x + self.ring_px) + 2, int(y - self.ring_px)),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.5, c, 1, cv2.LINE_AA)
        pace = f"{self.slower:.3g}x slower" if self.slower >= 1 else \
            f"{1 / self.slower:.3g}x faster"
        label = (f"frame {row.number}  {row.number / self.capture_fps * 1e3:.1f} ms  ({pace})"
                 + ("  missing" if row.frame is None else ""))
        cv2.putText(img, label, (6, img.shape[0] - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, label, (6, img.shape[0] - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (255, 255, 255), 1, cv2.LINE_AA)
        if any(self.pad):
            img = cv2.copyMakeBorder(img, 0, self.pad[1], 0, self.pad[0], cv2.BORDER_REPLICATE)
        self.writer.write(img)

    def __enter__(self) -> "Overlay":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        try:
            self.writer.release()
        finally:
            if exc_type is not None:
                self.path.unlink(missing_ok=True)


@contextlib.contextmanager
def staged_overlay(path: str | Path | None) -> Iterator[Path | None]:
    """The file to write an overlay video into (``None`` without one): in a staging folder
    beside ``path``, moved into place when the block ends without an error, else removed
    (:func:`pipeline.output.staged_files`: never over a file the program did not write)."""
    if path is None:
        yield None
        return
    path = Path(path)
    if path.is_dir():
        raise VideoError(f"overlay {path}: is a folder (give a video file's name)")
    with staged_files(path.parent, [path.name]) as stage:
        yield stage / path.name


@dataclass(frozen=True, eq=False)
class FrameCrops:
    """The robot's region of some frames: frame index → image, and the region's top-left
    pixel in the frame."""

    images: dict
    origin: tuple[int, int]


def crop_box(tracking: Tracking) -> tuple[int, int, int, int]:
    """The region the robot occupies from the charged pose to its early flight (x0, y0, x1,
    y1): 1.8 links either side of the foot, from below it to 4.5 links above it."""
    fx, fy = tracking.start_positions[tracking.foot_index]      # the marker on the ground
    link, radius = tracking.link_length_px, tracking.marker_radius_px
    width, height = tracking.source.width, tracking.source.height
    x0, x1 = int(max(fx - 1.8 * link, 0)), int(min(fx + 1.8 * link, width))
    y0, y1 = int(max(fy - 4.5 * link, 0)), int(min(fy + 4 * radius, height))
    return x0, y0, x1, y1


class Crops:
    """Keeps the robot's region (:func:`crop_box`) of the frames around the take-off for the
    report's strip, in bounded memory: every other frame from just before the robot starts to
    move until ``window`` frames after the foot's lift, and every frame from ``near`` frames
    before the lift to ``near`` after it (the take-off is just before the lift)."""

    def __init__(self, tracking: Tracking, window: int = 50, near: int = 8) -> None:
        self.box = crop_box(tracking)
        self.rest = tracking.start_positions.copy()
        self.foot = tracking.foot_index
        self.window, self.near = window, near
        self.kept: dict[int, np.ndarray] = {}
        self.recent: list[tuple[int, np.ndarray]] = []   # before the robot moves
        self.odd: list[tuple[int, np.ndarray]] = []      # the latest odd frames before the lift
        self.moving_at: int | None = None
        self.lift_at: int | None = None

    def __call__(self, row: TrackedFrame) -> None:
        k, pos = row.index, row.positions
        if self.lift_at is None and self.rest[self.foot, 1] - pos[self.foot, 1] > LIFT_PX:
            self.lift_at = k
            self.kept.update((j, c) for j, c in self.odd if j >= k - self.near)
            self.odd = []
        if row.frame is None or (self.lift_at is not None and k > self.lift_at + self.window):
            return
        near_after = self.lift_at is not None and k <= self.lift_at + self.near
        if k % 2 and not near_after and (self.moving_at is None or self.lift_at is not None):
            return
        x0, y0, x1, y1 = self.box
        crop = row.frame[y0:y1, x0:x1].copy()
        if self.moving_at is None:
            self.recent = (self.recent + [(k, crop)])[-5:]   # the frames just before it moves
            if np.nanmax(np.abs(pos - self.rest)) > LIFT_PX:
                self.moving_at = k
                self.kept.update(self.recent)
        elif k % 2 and self.lift_at is None:
            self.odd = (self.odd + [(k, crop)])[-(self.near // 2 + 1):]
        else:
            self.kept[k] = crop

    def crops(self) -> FrameCrops:
        return FrameCrops(dict(self.kept), self.box[:2])
