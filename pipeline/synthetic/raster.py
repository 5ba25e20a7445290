"""Frames of a trial drawn exactly: a :class:`~pipeline.pinhole.Camera` (pinhole, radial
distortion, roll) with a :class:`Sensor` (capture rate, exposure, noise) looking at a
:class:`Scene` (ground, textured and unevenly lit background, body casing, links, disc markers on
a contrasting backing, optional distractors). Frame ``i`` is exposed over ``[t_i − e/2, t_i +
e/2]`` with ``t_i = i / fps``; motion blur integrates sub-frames over the exposure. Each frame
comes with its truth row (:meth:`FrameRenderer.render`); :class:`RenderedClip` streams them as
a video with no codec between."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
import pandas as pd

from .. import columns as col
from ..frames.video import VideoSource
from ..capture import RollingShutter
from ..pinhole import Camera

from .motion import TrialMotion

__all__ = ["Sensor", "Scene", "FrameRenderer", "RenderedClip", "default_camera"]


# ------------------------------------------------------------------------------------------
# configuration
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Sensor:
    """Capture rate, the rate the container claims, exposure (0: no blur), noise, output.

    ``bit_depth`` above 8 gives ``uint16`` frames with that many significant bits (grey only):
    the scene's levels and ``noise_sigma`` are on the 8-bit scale, multiplied by
    ``(2**bit_depth − 1) / 255`` and rounded once, at the end. ``readout_s`` > 0: a rolling
    shutter that reads the rows over that time in ``readout`` order, each row exposed about
    its own time (:class:`pipeline.capture.RollingShutter`: the frame's time is its centre
    row's). ``jitter_s`` > 0: an uneven capture clock (a phone's), each frame captured off
    its place on the even clock by a seeded Gaussian offset of that sd (at most a quarter of
    a frame interval either way); a video file then carries the capture times as its
    timestamps."""

    fps: float = 1000.0
    container_fps: float | None = None
    exposure_s: float = 0.0
    noise_sigma: float = 2.0
    colour: bool = False
    max_blur_step_px: float = 0.5
    bit_depth: int = 8
    readout_s: float = 0.0
    readout: str = "top-down"
    jitter_s: float = 0.0

    @property
    def written_fps(self) -> float:
        return self.fps if self.container_fps is None else self.container_fps

    @property
    def rolling_shutter(self) -> RollingShutter | None:
        return RollingShutter(self.readout_s, self.readout) if self.readout_s > 0 else None


@dataclass(frozen=True)
class Scene:
    """What is in front of the camera (sizes in px refer to the recorded image).

    Levels of links and the ground line are fractions of the way from the background's level
    to the marker's (0: the background, 1: the marker; negative: away from the marker, e.g.
    links darker than the background under light markers). Flicker is mains lighting: the
    whole scene's brightness varies as ``1 + flicker_amplitude · sin(2π flicker_hz t)``,
    averaged over each exposure.
    """

    marker_diameter_px: float = 12.0
    backing_ratio: float = 2.0        # backing disc diameter / marker diameter (<= 1: none,
    #                                   the marker sits on its links)
    light_markers: bool = True        # light discs (on dark backings); else dark (on light)
    link_level: float = -0.385        # links' level (the default: dark links, 55 of 255)
    link_width_ratio: float = 0.4     # link width / marker diameter
    body_parts: bool = True           # a casing above B and a plate under F
    ground: str = "plate"             # "plate": the ground below the foot plate; "line": the
    #                                   foot marker on a bright ground line
    ground_line_level: float = 0.4    # (from the background towards white)
    ground_line_width_ratio: float = 0.35   # / marker diameter
    textured_background: bool = True
    uneven_lighting: float = 0.3      # peak-to-peak relative illumination change (vignetting)
    flicker_amplitude: float = 0.0
    flicker_hz: float = 100.0
    reflection_spot: bool = False
    timestamp: bool = False
    casing_size_m: tuple[float, float] = (0.09, 0.06)
    texture_seed: int = 7
    quadrant_markers: bool = False
    """Quadrant markers (black and white quarters, the knees' turning with their upper links)
    instead of discs of one level."""
    colours_bgr: tuple[tuple[float, float, float], ...] | None = None
    """Colour frames: the markers', the links' and the wall's BGR levels (in that order;
    ``None``: light or dark markers and links between them and a warm grey wall)."""
    occluder: bool = False
    """A dark paddle on a handle pushed in front of a knee's marker from outside and pulled
    back (drawn with ``texture_seed``: which knee, at the push's middle or at the take-off,
    how fast), the marker wholly hidden for a few frames; its handle points away from the
    robot."""
    occluded_joint: str = ""
    """The joint the :attr:`occluder` crosses, ``"B"``, ``"A"``, ``"D"`` or ``"F"`` (an end's
    paddle comes from the side ``texture_seed`` draws), instead of a knee drawn with
    ``texture_seed``."""
    clutter: bool = False
    """Things behind the robot (drawn with ``texture_seed``): a ruler nearly as bright (or
    dark) as the markers lying on the ground, its end touching F's marker from one side; a
    dark cable whose end touches a knee's marker from outside as the robot stands; and
    marker-like discs (the markers' size and polarity) scattered over the wall the robot flies
    past."""

    def __post_init__(self) -> None:
        if self.ground not in ("plate", "line"):
            raise ValueError(f"scene ground must be 'plate' or 'line', got {self.ground!r}")
        if not self.marker_diameter_px > 0 or not self.link_width_ratio >= 0:
            raise ValueError("marker_diameter_px must be > 0 and link_width_ratio >= 0")
        if self.occluded_joint not in ("", "B", "A", "D", "F"):
            raise ValueError("scene occluded_joint must be B, A, D, F or empty, got "
                             f"{self.occluded_joint!r}")
        if not 0.0 <= self.flicker_amplitude < 1.0:
            raise ValueError(f"flicker_amplitude must be in [0, 1), got {self.flicker_amplitude}")
        if self.colours_bgr is not None and (len(self.colours_bgr) != 3 or any(
                len(c) != 3 for c in self.colours_bgr)):
            raise ValueError("colours_bgr is three BGR triples: markers, links, wall")

    @property
    def has_backing(self) -> bool:
        return self.backing_ratio > 1.0


def default_camera(width_px: int = 640, height_px: int = 480, *, scale_px_per_m: float | None
                   = None, **kw) -> Camera:
    """A camera framing the robot: foot at the bottom centre, room above for early flight (also
    when ``pitch_deg``/``yaw_deg`` turn it: the foot stays where it would be seen square-on).
    """
    scale = scale_px_per_m if scale_px_per_m is not None else 0.9375 * height_px
    origin = (width_px / 2.0 - 0.5, height_px - 0.085 * height_px)
    camera = Camera(width_px, height_px, scale, origin,
                    focal_px=kw.pop("focal_px", 1.25 * width_px), **kw)
    if camera.tilted:        # the square-on origin the turned camera sees at `origin`
        square_on = Camera._apply(np.linalg.inv(camera._homography()), np.asarray(origin))
        camera = replace(camera, origin_px=tuple(float(v) for v in square_on))
    return camera


# ------------------------------------------------------------------------------------------
# drawing
# ------------------------------------------------------------------------------------------
SUBSAMPLES = 4


_SUB = (np.arange(SUBSAMPLES) + 0.5) / SUBSAMPLES - 0.5


def _disc_coverage(cx: float, cy: float, radii: tuple[float, ...], x0: int, y0: int, w: int,
                   h: int) -> list[np.ndarray]:
    """Fraction of each pixel of the box ``[x0, x0+w) × [y0, y0+h)`` inside concentric discs.

    4×4 sub-samples with a linear edge ramp one sub-sample wide: the coverage centroid is
    within 0.003 px of the disc centre (0.002 px RMS). Returns one ``(h, w)`` array per radius.
    """
    n = SUBSAMPLES
    xs = (np.arange(x0, x0 + w)[:, None] + _SUB).ravel() - cx
    ys = (np.arange(y0, y0 + h)[:, None] + _SUB).ravel() - cy
    d = np.sqrt(ys[:, None] ** 2 + xs[None, :] ** 2)
    out = []
    half = 0.5 / n
    for r in radii:
        cov = np.minimum(np.maximum(r + half - d, 0.0), 2 * half)
        out.append(cov.reshape(h, n, w, n).sum(axis=(1, 3)) * (1.0 / (2 * half * n * n)))
    return out


QUADRANT_LEVELS = (235.0, 20.0)
"""A quadrant marker's white and black quarters."""


def _quadrant_coverage(cx: float, cy: float, r: float, turn: float, x0: int, y0: int, w: int,
                       h: int) -> tuple[np.ndarray, np.ndarray]:
    """Fractions of each pixel of the box ``[x0, x0+w) × [y0, y0+h)`` in the white and the
    black quarters of a disc of radius ``r`` at ``(cx, cy)`` whose quarters' edges lie along
    ``turn`` and across it (rad): as :func:`_disc_coverage`, 4×4 sub-samples with linear
    ramps one sub-sample wide."""
    n = SUBSAMPLES
    xs = (np.arange(x0, x0 + w)[:, None] + _SUB).ravel() - cx
    ys = (np.arange(y0, y0 + h)[:, None] + _SUB).ravel() - cy
    d = np.sqrt(ys[:, None] ** 2 + xs[None, :] ** 2)
    half = 0.5 / n
    inside = np.minimum(np.maximum(r + half - d, 0.0), 2 * half) / (2 * half)
    c, s = math.cos(turn), math.sin(turn)
    along = xs[None, :] * c + ys[:, None] * s
    across = -xs[None, :] * s + ys[:, None] * c
    # each sub-sample white or black, with a linear ramp one sub-sample wide across the
    # quarters' edges (as the disc's rim: no bias from where the centre falls in a pixel)
    edge = np.minimum(np.abs(along), np.abs(across)) * np.sign(along * across)
    white = inside * np.clip(0.5 + edge * n, 0.0, 1.0)
    black = inside - white

    def pixels(a):
        return a.reshape(h, n, w, n).mean(axis=(1, 3))

    return pixels(white), pixels(black)


class FrameRenderer:
    """Renders frames of a trial one at a time (streamed; nothing but the background is kept).

    Parameters
    ----------
    motion, camera, sensor, scene
        The trial and how it is filmed.
    seed
        Seeds the sensor noise; the same seed gives the same frames.
    """

    def __init__(self, motion: TrialMotion, camera: Camera, *, sensor: Sensor = Sensor(),
                 scene: Scene = Scene(), seed: int = 0) -> None:
        self.motion, self.camera, self.sensor, self.scene = motion, camera, sensor, scene
        if not 8 <= sensor.bit_depth <= 16 or (sensor.bit_depth > 8 and sensor.colour):
            raise ValueError(f"a bit depth of {sensor.bit_depth} is not rendered (8, or 9-16 "
                             "for grey frames)")
        self.deep = sensor.bit_depth > 8      # float levels, rounded once to uint16
        self.n_channels = 3 if sensor.colour else 1
        self.rng = np.random.default_rng(seed)
        self.jitter_seed = seed
        self.marker_r = scene.marker_diameter_px / 2.0
        self.backing_r = self.marker_r * scene.backing_ratio if scene.has_backing \
            else self.marker_r
        light = scene.light_markers
        c = self.n_channels
        self.base_level = np.array([105.0] * c if c == 1 else [120.0, 105.0, 95.0])
        self.marker_level = np.array([235.0] * c if light else [22.0] * c)
        self.backing_level = np.array([20.0] * c if light else [238.0] * c)

        def towards_marker(f):
            return tuple(float(v) for v in np.clip(self.base_level + f * (
                self.marker_level - self.base_level), 0, 255))

        self.link_colour = towards_marker(scene.link_level)
        if scene.colours_bgr is not None and c == 3:
            marker, link, wall = (np.array(v, float) for v in scene.colours_bgr)
            self.base_level, self.marker_level = wall, marker
            self.link_colour = tuple(float(v) for v in link)
        # the ground line is bright whatever the markers are
        self.line_colour = np.clip(self.base_level + scene.ground_line_level * (
            235.0 - self.base_level), 0, 255).astype(np.float32)
        self.casing_colour = (175.0,) if not sensor.colour else (60.0, 110.0, 200.0)
        self.plate_colour = (120.0,) if not sensor.colour else (90.0, 90.0, 90.0)
        self._make_background()
        self._make_noise()
        self._paddle = self._paddle_path() if scene.occluder else None

    # -- static parts ------------------------------------------------------------------------
    def _illumination(self) -> np.ndarray:
        h, w = self.camera.height_px, self.camera.width_px
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        a = self.scene.uneven_lighting
        ramp = 1.0 + a * (0.5 - xx / max(w - 1, 1)) * 0.8
        vign = 1.0 - a * 0.4 * (((xx - w / 2) / w) ** 2 + ((yy - h / 2) / h) ** 2)
        return (ramp * vign).astype(np.float32)

    def _make_background(self) -> None:
        cam, scene = self.camera, self.scene
        h, w, c = cam.height_px, cam.width_px, self.n_channels
        rng = np.random.default_rng(scene.texture_seed)
        base = np.asarray(self.base_level, dtype=np.float32)
        img = np.broadcast_to(base, (h, w, c)).astype(np.float32).copy()
        if scene.textured_background:
            for sigma, amp in ((12.0, 14.0), (3.0, 6.0)):
                field_ = cv2.GaussianBlur(rng.normal(size=(h, w)).astype(np.float32), (0, 0), sigma)
                field_ *= amp / max(float(field_.std()), 1e-6)
                img += field_[:, :, None]
        # the ground: below the foot plate's underside, or below the foot marker's centre with
        # a bright line along its edge; traced through the lens
        grid = np.stack(np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float)), -1)
        world_y = cam.ideal_to_world(cam.undistort(grid.reshape(-1, 2)))[:, 1].reshape(h, w)
        depth = -world_y * cam.scale_px_per_m          # px below the foot's resting centre
        ground_y = 0.0 if scene.ground == "line" else -(self.backing_r + 6.0) / cam.scale_px_per_m
        m = np.clip(depth + ground_y * cam.scale_px_per_m + 0.5, 0.0, 1.0)
        m = m.astype(np.float32)[:, :, None]
        floor = np.array([70.0] * c if c == 1 else [60.0, 75.0, 85.0], dtype=np.float32)
        img = img * (1 - m) + (floor + 0.4 * (img - base)) * m
        if scene.ground == "line":
            half = 0.5 * scene.ground_line_width_ratio * scene.marker_diameter_px
            line = np.clip(np.minimum(depth + half, half - depth) + 0.5, 0.0, 1.0)
            line = line.astype(np.float32)[:, :, None]
            img = img * (1 - line) + self.line_colour * line
        if scene.clutter:
            img = self._paint_clutter(img, rng)
        self.ground_y_m = ground_y
        self.illumination = self._illumination()
        img *= self.illumination[:, :, None]
        if scene.reflection_spot:
            spot = cam.world_to_image(np.array([0.11, 0.16]))
            self.reflection_px = spot
            yy, xx = np.mgrid[0:h, 0:w]
            s = self.marker_r * 0.8
            img += (300.0 * np.exp(-((xx - spot[0]) ** 2 + (yy - spot[1]) ** 2) / (2 * s * s))
                    )[:, :, None].astype(np.float32)
        bg = img if self.deep else np.clip(np.rint(img), 0, 255).astype(np.uint8)
        self.background = bg[:, :, 0].copy() if c == 1 else bg

    def _paddle_path(self) -> tuple[np.ndarray, np.ndarray, float]:
        """:attr:`Scene.occluder`'s sweep: where the paddle's head is centred at ``t0`` (on a
        knee as it was then, px), its velocity (px/s, outward from the robot: it comes in
        to there and goes back out the way it came) and ``t0``."""
        rng = np.random.default_rng((self.scene.texture_seed, 1))
        m = self.motion
        push = m.release_time_s + 0.5 * (m.takeoff_time_s - m.release_time_s) \
            if m.took_off else m.release_time_s + 0.02
        t0 = push if rng.uniform() < 0.5 or not m.took_off else m.takeoff_time_s
        side = rng.uniform() < 0.5
        knee = "BADF".index(self.scene.occluded_joint) if self.scene.occluded_joint else \
            1 if side else 2
        at = self.camera.world_to_image(m.joints_world([t0])[0])
        outward = (1.0 if side else -1.0) if knee in (0, 3) else \
            1.0 if at[knee][0] > at[0][0] else -1.0
        speed = rng.uniform(3.0, 6.0) * self.marker_r * self.sensor.fps / 4.0
        return at[knee], np.array([outward * speed, 0.0]), t0

    def _paint_paddle(self, frame: np.ndarray, t: float) -> np.ndarray:
        """The paddle of :attr:`Scene.occluder` at ``t``, in front of everything."""
        centre, velocity, t0 = self._paddle
        c = centre + velocity * abs(t - t0)
        r = self.marker_r
        hw, hh = 3.0 * r, 2.5 * r                    # the head's half width and height
        out = 1.0 if velocity[0] > 0 else -1.0
        head = [c + [-hw, -hh], c + [hw, -hh], c + [hw, hh], c + [-hw, hh]]
        a, b = c[0] + out * hw, c[0] + out * (hw + 40 * r)
        handle = [[a, c[1] - 0.4 * r], [b, c[1] - 0.4 * r], [b, c[1] + 0.4 * r],
                  [a, c[1] + 0.4 * r]]
        mask = np.zeros(frame.shape[:2], np.uint8)
        for poly in (head, handle):
            cv2.fillConvexPoly(mask, np.round(np.asarray(poly) * 16).astype(np.int32), 255,
                               cv2.LINE_AA, 4)
        cover = mask.astype(np.float32) / 255.0
        if frame.ndim == 3:
            cover = cover[:, :, None]
        out = frame.astype(np.float32) * (1 - cover) + 35.0 * cover
        return out if self.deep else np.clip(np.rint(out), 0, 255).astype(np.uint8)

    def _paint_clutter(self, img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """:attr:`Scene.clutter`, painted on the wall (anti-aliased coverage, 1/16 px)."""
        h, w = img.shape[:2]
        r = self.marker_r
        rest = self.camera.world_to_image(self.motion.joints_world([0.0])[0])   # B, A, D, F
        wall = self.marker_level * 0.85 + self.base_level * 0.15

        def paint(mask_poly, level, closed=True, thickness=0):
            mask = np.zeros((h, w), np.uint8)
            pts = [np.round(np.asarray(mask_poly) * 16).astype(np.int32)]
            if closed:
                cv2.fillPoly(mask, pts, 255, cv2.LINE_AA, shift=4)
            else:
                cv2.polylines(mask, pts, False, 255, thickness, cv2.LINE_AA, shift=4)
            cover = (mask.astype(np.float32) / 255.0)[:, :, None]
            return img * (1 - cover) + np.asarray(level, np.float32) * cover

        # a ruler 1.5 marker widths wide lying on the ground, its end touching F's side (the
        # robot's markers never pass over it: a marker moving over something as bright as
        # itself is not seen)
        side = 1.0 if rng.uniform() < 0.5 else -1.0
        width, length = 3.0 * r, rng.uniform(8.0, 14.0) * r
        a = rest[3] + np.array([side * (r + 0.3), 0.0])
        b = a + np.array([side * length, 0.0])
        img = paint([a + [0.0, -width / 2], b + [0.0, -width / 2], b + [0.0, width / 2],
                     a + [0.0, width / 2]], wall)
        # a dark cable whose end touches a knee's outer side, sagging away from the robot
        knee = rest[1] if rng.uniform() < 0.5 else rest[2]
        out = 1.0 if knee[0] > rest[0][0] else -1.0
        thick = max(int(round(0.8 * r)), 1)
        x = np.linspace(0.0, 12.0 * r, 40)
        start = knee + np.array([out * (r + 0.5 * thick + 0.3), 0.0])
        cable = np.stack([start[0] + out * x, start[1] + 2.0 * r * np.sin(
            0.5 * np.pi * x / x[-1])], axis=1)
        img = paint(cable, np.asarray(self.backing_level) * 0.5 + 10.0, closed=False,
                    thickness=thick)
        # marker-like discs on the wall above the robot
        for _ in range(6):
            cx, cy = rng.uniform(2 * r, w - 2 * r), rng.uniform(2 * r, 0.6 * h)
            if np.min(np.hypot(rest[:, 0] - cx, rest[:, 1] - cy)) < 6 * r:
                continue
            ring = [(cx + r * math.cos(t), cy + r * math.sin(t))
                    for t in np.linspace(0, 2 * math.pi, 48, endpoint=False)]
            img = paint(ring, self.marker_level * 0.8 + self.base_level * 0.2)
        return img

    def _make_noise(self) -> None:
        sigma = self.sensor.noise_sigma
        self.noise_pad = 64
        if sigma <= 0 or self.deep:     # deep frames: fresh noise each frame (_add_noise)
            self.noise_bank = None
            return
        h, w = self.camera.height_px + self.noise_pad, self.camera.width_px + self.noise_pad
        shape = (h, w) if self.n_channels == 1 else (h, w, 3)
        bank = [np.rint(self.rng.normal(0.0, sigma, size=shape)).astype(np.int16)
                for _ in range(6)]
        self.noise_bank = [(np.clip(b, 0, 255).astype(np.uint8),
                            np.clip(-b, 0, 255).astype(np.uint8)) for b in bank]

    # -- per frame ---------------------------------------------------------------------------
    def frame_time(self, i: int) -> float:
        """When frame ``i`` was captured (its centre row, mid-exposure)."""
        jitter = self.sensor.jitter_s
        if jitter <= 0 or i == 0:           # (the clock starts at the first frame)
            return i / self.sensor.fps
        limit = 0.25 / self.sensor.fps
        offset = np.random.default_rng((self.jitter_seed, i)).normal(0.0, jitter)
        return i / self.sensor.fps + float(np.clip(offset, -limit, limit))

    def _subframe_times(self, i: int) -> np.ndarray:
        t = self.frame_time(i)
        e = self.sensor.exposure_s + self.sensor.readout_s   # a row's exposure, all rows'
        if e <= 0:
            return np.array([t])
        probe = t + e * np.array([-0.5, 0.0, 0.5])
        px = self.camera.world_to_image(self.motion.joints_world(probe))
        span = float(np.max(np.linalg.norm(px[2] - px[0], axis=-1)) +
                     np.max(np.linalg.norm(px[1] - px[0], axis=-1)))
        n = int(np.clip(math.ceil(span / self.sensor.max_blur_step_px), 1, 256))
        return t + e * ((np.arange(n) + 0.5) / n - 0.5)

    def _robot_polys(self, joints_px: np.ndarray, joints_m: np.ndarray
                     ) -> list[tuple[np.ndarray, tuple]]:
        """Polygons (image px) and colours of the body parts (casing, foot plate) and the four
        links (a hopper's telescopic tube: :meth:`_tube`), in drawing order."""
        cam, scene = self.camera, self.scene
        b, f = joints_m[0], joints_m[-1]
        gap = max(self.backing_r, 2.0 * self.marker_r) / cam.scale_px_per_m
        parts = []
        axes = self.motion.axes.T          # the robot's own frame, as it leans
        if scene.body_parts:
            cw, ch = scene.casing_size_m
            parts.append((cam.world_to_image(b + np.array([[-cw / 2, gap], [cw / 2, gap],
                                                           [cw / 2, gap + ch],
                                                           [-cw / 2, gap + ch]]) @ axes),
                          self.casing_colour))
            if scene.ground == "plate":
                pw = 0.06
                parts.append((cam.world_to_image(f + np.array(
                    [[-pw / 2, -gap - 0.004], [pw / 2, -gap - 0.004], [pw / 2, -gap + 0.002],
                     [-pw / 2, -gap + 0.002]]) @ axes), self.plate_colour))
        half = 0.5 * scene.link_width_ratio * scene.marker_diameter_px
        if len(joints_px) == 2:            # a hopper's telescope, a baton's rod
            if self.motion.spec.kind == "prismatic":
                return parts + self._tube(joints_px, half)
            p, q = joints_px
            d = q - p
            n = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-9) * half
            return parts + [(np.array([p + n, q + n, q - n, p - n]), self.link_colour)]
        for i, j in ((0, 1), (1, 3), (0, 2), (2, 3)):
            p, q = joints_px[i], joints_px[j]
            d = q - p
            n = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-9) * half
            parts.append((np.array([p + n, q + n, q - n, p - n]), self.link_colour))
        return parts

    def _tube(self, joints_px: np.ndarray, half: float) -> list[tuple[np.ndarray, tuple]]:
        """A hopper's telescopic tube from B to F: an outer tube down from B, half the natural
        length long (a little wider than a link), over an inner rod up from F (a link's
        width)."""
        b, f = joints_px
        d = f - b
        dist = max(float(np.hypot(*d)), 1e-9)
        e = d / dist
        n = np.array([-e[1], e[0]])
        outer = min(0.5 * self.motion.spec.natural_length_m * self.camera.scale_px_per_m, dist)
        wide = 1.6 * half
        end = b + e * outer
        return [(np.array([f + n * half, b + n * half, b - n * half, f - n * half]),
                 self.link_colour),
                (np.array([b + n * wide, end + n * wide, end - n * wide, b - n * wide]),
                 self.link_colour)]

    def render(self, i: int) -> tuple[np.ndarray, dict]:
        """Frame ``i`` as uint8 (``H×W`` grey or ``H×W×3`` BGR) and its truth row."""
        cam = self.camera
        times = self._subframe_times(i)
        joints_3d = self.motion.joints_3d(times)                  # (n, 4, 3)
        joints_m = joints_3d[..., :2]
        ideal = cam.world_to_ideal(joints_m, joints_3d[..., 2])
        joints_px = cam.distort(ideal)
        pad = int(math.ceil(self.backing_r)) + 4
        polys = [self._robot_polys(joints_px[k], joints_m[k]) for k in range(len(times))]
        pts = np.concatenate([poly for parts in polys for poly, _ in parts]
                             + [joints_px.reshape(-1, 2)])
        x0 = int(np.clip(np.floor(pts[:, 0].min()) - pad, 0, cam.width_px))
        x1 = int(np.clip(np.ceil(pts[:, 0].max()) + pad + 1, 0, cam.width_px))
        y0 = int(np.clip(np.floor(pts[:, 1].min()) - pad, 0, cam.height_px))
        y1 = int(np.clip(np.ceil(pts[:, 1].max()) + pad + 1, 0, cam.height_px))
        frame = self.background.copy()
        t = self.frame_time(i)
        rolling = self.sensor.rolling_shutter is not None
        if x1 > x0 and y1 > y0:
            acc = np.zeros((y1 - y0, x1 - x0, self.n_channels), np.float32)
            share = self._row_weights(times, t, np.arange(y0, y1)) if rolling else None
            for k in range(len(times)):
                drawn = self._draw_robot(polys[k], joints_px[k], x0, y0, x1, y1)
                acc += drawn if share is None else drawn * share[k][:, None, None]
            if share is None:
                acc /= len(times)
            region = acc if self.deep else np.clip(np.rint(acc), 0, 255).astype(np.uint8)
            frame[y0:y1, x0:x1] = region if self.n_channels == 3 else region[:, :, 0]
        if self.scene.occluder:
            frame = self._paint_paddle(frame, t)
        if self.scene.flicker_amplitude > 0:
            frame = frame * np.float32(self.flicker(t))
            if not self.deep:
                frame = np.clip(np.rint(frame), 0, 255).astype(np.uint8)
        self._add_noise(frame)
        if self.scene.timestamp:
            self._draw_timestamp(frame, i, t)
        if self.deep:
            full = 2 ** self.sensor.bit_depth - 1
            frame = np.clip(np.rint(frame * np.float32(full / 255.0)), 0, full).astype(np.uint16)
        if not rolling:
            seen = joints_px.mean(axis=0)
        else:                               # each marker as exposed about its own row's time
            rows_of = np.clip(np.rint(joints_px.mean(axis=0)[:, 1]), 0, cam.height_px - 1)
            w = self._row_weights(times, t, rows_of)                          # (n, 4)
            seen = (w[:, :, None] * joints_px).sum(axis=0)
        return frame, self._truth_row(i, t, seen)

    def _row_weights(self, times: np.ndarray, t: float, y: np.ndarray) -> np.ndarray:
        """Under a rolling shutter, how much each subframe of ``times`` counts in each of rows
        ``y``, ``(len(times), len(y))``: its overlap with the row's exposure about the row's
        own time (at least a subframe long), the shares of a row adding up to 1."""
        if len(times) < 2:
            return np.ones((len(times), len(y)), np.float32)
        step = float(times[1] - times[0])
        half = 0.5 * max(self.sensor.exposure_s, step)
        centre = t + self.sensor.rolling_shutter.row_offsets_s(y, self.camera.height_px)
        lo = np.maximum(times[:, None] - 0.5 * step, centre[None, :] - half)
        hi = np.minimum(times[:, None] + 0.5 * step, centre[None, :] + half)
        w = np.clip(hi - lo, 0.0, None)
        return (w / w.sum(axis=0, keepdims=True)).astype(np.float32)

    def _draw_robot(self, polys, joints_px, x0, y0, x1, y1) -> np.ndarray:
        region = self.background[y0:y1, x0:x1].copy()
        if region.ndim == 2:
            region = region[:, :, None]
        region = np.ascontiguousarray(region)
        shift = 4
        off = np.array([x0, y0])
        light = self._light_at(joints_px[0])
        for poly, colour in polys:
            p = np.round((poly - off) * (1 << shift)).astype(np.int32)
            cv2.fillConvexPoly(region, p, tuple(c * light for c in colour), cv2.LINE_AA, shift)
        out = region.astype(np.float32)
        h, w = out.shape[:2]
        for k, (cx, cy) in enumerate(joints_px):
            lx, ly = cx - x0, cy - y0
            light = float(self._light_at((cx, cy)))
            bx0 = int(math.floor(lx - self.backing_r - 2))
            by0 = int(math.floor(ly - self.backing_r - 2))
            size = int(math.ceil(2 * self.backing_r + 5))
            sx0, sy0 = max(bx0, 0), max(by0, 0)
            sx1, sy1 = min(bx0 + size, w), min(by0 + size, h)
            if sx1 <= sx0 or sy1 <= sy0:
                continue
            pw, ph = sx1 - sx0, sy1 - sy0
            patch = out[sy0:sy1, sx0:sx1]
            if self.scene.has_backing:
                back, disc = _disc_coverage(lx, ly, (self.backing_r, self.marker_r), sx0, sy0,
                                            pw, ph)
                patch += (self.backing_level * light - patch) * back[:, :, None]
            else:
                (disc,) = _disc_coverage(lx, ly, (self.marker_r,), sx0, sy0, pw, ph)
            if self.scene.quadrant_markers:       # the knees' turn with their upper links
                b = joints_px[0]
                turn = 0.0 if k in (0, 3) else math.atan2(b[1] - cy, b[0] - cx)
                white, black = _quadrant_coverage(lx, ly, self.marker_r, turn, sx0, sy0, pw, ph)
                patch += (QUADRANT_LEVELS[0] * light - patch) * white[:, :, None]
                patch += (QUADRANT_LEVELS[1] * light - patch) * black[:, :, None]
                continue
            patch += (self.marker_level * light - patch) * disc[:, :, None]
        return out

    def flicker(self, t: float) -> float:
        """The scene's brightness factor in the frame exposed about ``t`` (mains flicker,
        averaged over the exposure)."""
        sc, e = self.scene, self.sensor.exposure_s
        w = 2.0 * math.pi * sc.flicker_hz
        average = math.sin(0.5 * w * e) / (0.5 * w * e) if e > 0 else 1.0
        return 1.0 + sc.flicker_amplitude * average * math.sin(w * t)

    def _light_at(self, xy) -> float:
        u = min(max(int(round(float(xy[0]))), 0), self.camera.width_px - 1)
        v = min(max(int(round(float(xy[1]))), 0), self.camera.height_px - 1)
        return float(self.illumination[v, u])

    def _add_noise(self, frame: np.ndarray) -> None:
        if self.deep and self.sensor.noise_sigma > 0:
            frame += self.rng.normal(0.0, self.sensor.noise_sigma, frame.shape).astype(
                np.float32)
        if self.noise_bank is None:
            return
        pos, neg = self.noise_bank[self.rng.integers(len(self.noise_bank))]
        dy, dx = self.rng.integers(0, self.noise_pad, size=2)
        h, w = frame.shape[:2]
        cv2.add(frame, pos[dy:dy + h, dx:dx + w], dst=frame)
        cv2.subtract(frame, neg[dy:dy + h, dx:dx + w], dst=frame)

    def _draw_timestamp(self, frame: np.ndarray, i: int, t: float) -> None:
        text = f"{t * 1e3:10.3f} ms   #{i:06d}"
        scale = max(self.camera.height_px / 900.0, 0.4)
        (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        white = 255 if frame.ndim == 2 else (255, 255, 255)
        black = 0 if frame.ndim == 2 else (0, 0, 0)
        cv2.rectangle(frame, (4, 4), (12 + tw, 12 + th + base), black, -1)
        cv2.putText(frame, text, (8, 8 + th), cv2.FONT_HERSHEY_SIMPLEX, scale, white, 1,
                    cv2.LINE_AA)

    def _truth_row(self, i: int, t: float, exposure_px: np.ndarray) -> dict:
        m = self.motion
        st = m.state([t])
        j3 = m.joints_3d([t])[0]
        jm = j3[:, :2]
        ideal = self.camera.world_to_ideal(jm, j3[:, 2])
        px = self.camera.distort(ideal)
        com = m.com_world([t])
        stroke = m.spec.stroke
        row = {col.FRAME: i, col.T: t, "phase": st["phase"][0],
               "yaw_deg": float(np.degrees(m.yaw([t])[0])),
               stroke.column: st[stroke.column][0],
               stroke.rate_column: st[stroke.rate_column][0],
               col.FOOT_Y: st[col.FOOT_Y][0], col.COM_X: com["x"][0], col.COM_Y: com["y"][0],
               "com_vx_mps": com["vx"][0], col.COM_VY: com["vy"][0]}
        for k, j in enumerate(m.joints):
            row[f"{j}_x_m"], row[f"{j}_y_m"] = jm[k]
            row[f"{j}_x_px"], row[f"{j}_y_px"] = px[k]
            row[f"{j}_x_px_exp"], row[f"{j}_y_px_exp"] = exposure_px[k]
            row[f"{j}_x_ideal_px"], row[f"{j}_y_ideal_px"] = ideal[k]
        return row

    def frames(self, n_frames: int) -> Iterator[tuple[np.ndarray, dict]]:
        for i in range(n_frames):
            yield self.render(i)


class RenderedClip(VideoSource):
    """A :class:`~pipeline.frames.video.VideoSource` streaming frames straight from a renderer.

    No codec is involved, so tests measure the tracker on exactly what was rendered. The truth
    rows of the frames streamed so far are collected in :attr:`truth` (a DataFrame).
    """

    backend = "render"

    def __init__(self, renderer: FrameRenderer, n_frames: int, *, name: str = "<rendered>"):
        super().__init__(Path(name), None)
        self.renderer = renderer
        self.width, self.height = renderer.camera.width_px, renderer.camera.height_px
        self.container_fps = renderer.sensor.fps
        self.claimed_frames = n_frames
        self.bit_depth = renderer.sensor.bit_depth
        self._rows: list[dict] = []

    def _decode(self) -> Iterator[np.ndarray]:
        self._rows = []
        for i in range(self.claimed_frames):
            frame, row = self.renderer.render(i)
            self._rows.append(row)
            yield frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)

    @property
    def truth(self) -> pd.DataFrame:
        return pd.DataFrame(self._rows)
