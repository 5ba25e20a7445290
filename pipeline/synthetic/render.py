"""Synthetic high-speed footage of a whole trial, with exact ground truth.

A trial is a static hold at the charged knee angle, the release at a sub-frame instant, the
acceleration phase of the linkage model, take-off and free flight (:mod:`pipeline.model.flight`).
It is filmed by a :class:`~pipeline.pinhole.Camera` (pinhole, radial distortion, roll) with a
:class:`Sensor` (capture rate, exposure, noise) looking at a :class:`Scene` (ground, textured and
unevenly lit background, body casing, links, disc markers on a contrasting backing, optional
distractors). Frame ``i`` is exposed over ``[t_i − e/2, t_i + e/2]`` with ``t_i = i / fps``;
motion blur integrates sub-frames over the exposure.

Truth per frame (``<stem>.truth.csv``): ``frame, t_s, phase, knee_angle_rad, knee_rate_radps,
foot_y_m, com_y_m, com_vy_mps`` and for each joint J in B, A, D, F: ``J_x_m, J_y_m`` (world),
``J_x_px, J_y_px`` (recorded image, at mid-exposure), ``J_x_px_exp, J_y_px_exp`` (recorded image,
averaged over the exposure as rendered), ``J_x_ideal_px, J_y_ideal_px`` (undistorted image).
Per trial (``<stem>.truth.json``): release, take-off, stored energy, efficiency, the camera, the
sensor and the scene; the robot spec used is written as ``<stem>.robot.toml``.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import asdict, dataclass, field, replace
from fractions import Fraction
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
import pandas as pd

from .. import columns as col
from ..frames.video import VideoSource, available_backends
from ..model.flight import FlightSolution, fly
from ..model.linkage import Linkage, LinkageResult, joint_positions, simulate
from ..output import staged_files
from ..pinhole import Camera
from ..robot import RobotSpec

log = logging.getLogger(__name__)

__all__ = ["Sensor", "Scene", "Capture", "TrialMotion", "trial_motion", "FrameRenderer",
           "RenderedClip", "render_trial",
           "render_checkerboards", "render_circle_grids", "default_camera", "CheckerboardSet"]

HOLD, ACCELERATION, FLIGHT = "hold", "acceleration", "flight"


# ------------------------------------------------------------------------------------------
# motion
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class TrialMotion:
    """Continuous motion of a trial: hold, release at ``release_time_s``, stance, flight."""

    spec: RobotSpec
    linkage: Linkage
    charged_angle_rad: float
    release_time_s: float
    end_time_s: float
    stance: LinkageResult
    flight: FlightSolution | None

    @property
    def took_off(self) -> bool:
        return self.stance.took_off

    @property
    def takeoff_time_s(self) -> float | None:
        """Take-off instant in clip time (``None`` if it never takes off)."""
        return self.release_time_s + self.stance.takeoff.time_s if self.took_off else None

    def state(self, t) -> dict[str, np.ndarray]:
        """Knee angle and rate, foot height and rate at clip times ``t`` (1-D)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        theta = np.full(t.shape, self.charged_angle_rad)
        rate, y, yd = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
        phase = np.full(t.shape, HOLD, dtype=object)
        tau = t - self.release_time_s
        t_stance_end = float(self.stance.final[col.T])
        stance = (tau >= 0) & (tau <= t_stance_end)
        if stance.any():
            th, w, _ = self.stance.solution(tau[stance])
            theta[stance], rate[stance] = th, w
            phase[stance] = ACCELERATION
        after = tau > t_stance_end
        if after.any():
            if self.flight is not None:
                yf, th, ydf, w = self.flight(np.minimum(tau[after], self.flight.t_end))
                y[after], theta[after], yd[after], rate[after] = yf, th, ydf, w
                phase[after] = FLIGHT
            else:  # never took off: it stays where it stopped
                theta[after] = float(self.stance.final[col.KNEE_ANGLE])
                phase[after] = ACCELERATION
        return {"phase": phase, col.KNEE_ANGLE: theta, col.KNEE_RATE: rate,
                col.FOOT_Y: y, "foot_vy_mps": yd}

    def joints_world(self, t) -> np.ndarray:
        """World positions (m) of B, A, D, F at times ``t``: shape ``(n, 4, 2)``."""
        st = self.state(t)
        rel = joint_positions(st[col.KNEE_ANGLE], self.spec.segment_length_m)
        out = np.stack([rel[j] for j in col.JOINTS], axis=1)
        out[:, :, 1] += st[col.FOOT_Y][:, None]
        return out

    def com(self, t) -> tuple[np.ndarray, np.ndarray]:
        """CoM height (m) and vertical velocity (m/s) at times ``t``."""
        st = self.state(t)
        lk, th, w = self.linkage, st[col.KNEE_ANGLE], st[col.KNEE_RATE]
        return (st[col.FOOT_Y] + lk.com_height(th), st["foot_vy_mps"] + lk.com_velocity(th, w))


def trial_motion(spec: RobotSpec, *, charged_angle_rad: float, release_time_s: float,
                 end_time_s: float) -> TrialMotion:
    """Integrate a whole trial: stance from ``release_time_s``, then flight to ``end_time_s``."""
    lk = Linkage.from_spec(spec)
    horizon = max(end_time_s - release_time_s, 1e-6)
    stance = simulate(lk, charged_angle_rad=charged_angle_rad, t_max_s=horizon,
                      stop_at_stall=False)
    if stance.solution is None:
        raise ValueError(f"robot spec {spec.source}: {stance.reason}")
    flight = None
    if stance.took_off:
        to = stance.takeoff
        flight = fly(lk, t0=to.time_s, knee_angle_rad=to.knee_angle_rad,
                     knee_rate_radps=to.knee_rate_radps, t_end=max(horizon, to.time_s),
                     knee_stop=spec.knee_stop)
    return TrialMotion(spec, lk, charged_angle_rad, release_time_s, end_time_s, stance, flight)


# ------------------------------------------------------------------------------------------
# configuration
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Sensor:
    """Capture rate, the rate the container claims, exposure (0: no blur), noise, output.

    ``bit_depth`` above 8 gives ``uint16`` frames with that many significant bits (grey only):
    the scene's levels and ``noise_sigma`` are on the 8-bit scale, multiplied by
    ``(2**bit_depth − 1) / 255`` and rounded once, at the end."""

    fps: float = 1000.0
    container_fps: float | None = None
    exposure_s: float = 0.0
    noise_sigma: float = 2.0
    colour: bool = False
    max_blur_step_px: float = 0.5
    bit_depth: int = 8

    @property
    def written_fps(self) -> float:
        return self.fps if self.container_fps is None else self.container_fps


@dataclass(frozen=True)
class Capture:
    """Which of the camera's frames the file holds, and what its timestamps say: the faults
    of a capture chain (a frame dropped, a frame written twice) and honest gaps.

    ``sequence`` is the camera frame each written frame shows, in order (``None``: every
    frame once); a frame listed twice in a row is written twice (the same image). With
    ``timestamps`` ``"capture"`` the container's timestamps are the capture times (a dropped
    frame is a gap in them; a video file through PyAV only, and no frame twice); with
    ``"even"`` they run on at the container's rate whatever the sequence (the fault is in the
    images alone)."""

    sequence: tuple[int, ...] | None = None
    timestamps: str = "capture"

    def __post_init__(self) -> None:
        if self.timestamps not in ("capture", "even"):
            raise ValueError(f"timestamps must be 'capture' or 'even', got {self.timestamps!r}")
        seq = self.sequence
        if seq is not None:
            if not seq or min(seq) < 0:
                raise ValueError("a capture sequence lists camera frames >= 0")
            if self.timestamps == "capture" and any(b <= a for a, b in zip(seq, seq[1:])):
                raise ValueError("with capture timestamps the camera frames must increase")

    def frames(self, n_frames: int) -> tuple[int, ...]:
        """The camera frame each written frame shows."""
        return tuple(range(n_frames)) if self.sequence is None else self.sequence

    @property
    def faithful(self) -> bool:
        """Every camera frame, once, in order."""
        return self.sequence is None

    @classmethod
    def dropping(cls, n_frames: int, dropped, *, timestamps: str = "even") -> "Capture":
        """Every frame but ``dropped``."""
        gone = set(dropped)
        return cls(tuple(i for i in range(n_frames) if i not in gone), timestamps)

    @classmethod
    def repeating(cls, n_frames: int, repeated, *, replace: bool = False) -> "Capture":
        """Every frame, with each of ``repeated`` written twice (inserted: every later frame
        one place later), or, with ``replace``, written again in the next frame's place."""
        seq: list[int] = []
        twice = set(repeated)
        skip = {i + 1 for i in twice} if replace else set()
        for i in range(n_frames):
            if i in skip:
                continue
            seq.append(i)
            if i in twice:
                seq.append(i)
        return cls(tuple(seq), "even")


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

    def __post_init__(self) -> None:
        if self.ground not in ("plate", "line"):
            raise ValueError(f"scene ground must be 'plate' or 'line', got {self.ground!r}")
        if not self.marker_diameter_px > 0 or not self.link_width_ratio >= 0:
            raise ValueError("marker_diameter_px must be > 0 and link_width_ratio >= 0")
        if not 0.0 <= self.flicker_amplitude < 1.0:
            raise ValueError(f"flicker_amplitude must be in [0, 1), got {self.flicker_amplitude}")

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
        # the ground line is bright whatever the markers are
        self.line_colour = np.clip(self.base_level + scene.ground_line_level * (
            235.0 - self.base_level), 0, 255).astype(np.float32)
        self.casing_colour = (175.0,) if not sensor.colour else (60.0, 110.0, 200.0)
        self.plate_colour = (120.0,) if not sensor.colour else (90.0, 90.0, 90.0)
        self._make_background()
        self._make_noise()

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
        base = np.array([105.0] * c if c == 1 else [120.0, 105.0, 95.0], dtype=np.float32)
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
        return i / self.sensor.fps

    def _subframe_times(self, i: int) -> np.ndarray:
        t = self.frame_time(i)
        e = self.sensor.exposure_s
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
        links, in drawing order."""
        cam, scene = self.camera, self.scene
        b, f = joints_m[0], joints_m[3]
        gap = max(self.backing_r, 2.0 * self.marker_r) / cam.scale_px_per_m
        parts = []
        if scene.body_parts:
            cw, ch = scene.casing_size_m
            parts.append((cam.world_to_image(b + np.array([[-cw / 2, gap], [cw / 2, gap],
                                                           [cw / 2, gap + ch],
                                                           [-cw / 2, gap + ch]])),
                          self.casing_colour))
            if scene.ground == "plate":
                pw = 0.06
                parts.append((cam.world_to_image(f + np.array(
                    [[-pw / 2, -gap - 0.004], [pw / 2, -gap - 0.004], [pw / 2, -gap + 0.002],
                     [-pw / 2, -gap + 0.002]])), self.plate_colour))
        half = 0.5 * scene.link_width_ratio * scene.marker_diameter_px
        for i, j in ((0, 1), (1, 3), (0, 2), (2, 3)):
            p, q = joints_px[i], joints_px[j]
            d = q - p
            n = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-9) * half
            parts.append((np.array([p + n, q + n, q - n, p - n]), self.link_colour))
        return parts

    def render(self, i: int) -> tuple[np.ndarray, dict]:
        """Frame ``i`` as uint8 (``H×W`` grey or ``H×W×3`` BGR) and its truth row."""
        cam = self.camera
        times = self._subframe_times(i)
        joints_m = self.motion.joints_world(times)                # (n, 4, 2)
        ideal = cam.world_to_ideal(joints_m)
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
        if x1 > x0 and y1 > y0:
            acc = np.zeros((y1 - y0, x1 - x0, self.n_channels), np.float32)
            for k in range(len(times)):
                acc += self._draw_robot(polys[k], joints_px[k], x0, y0, x1, y1)
            region = acc / len(times) if self.deep else \
                np.clip(np.rint(acc / len(times)), 0, 255).astype(np.uint8)
            frame[y0:y1, x0:x1] = region if self.n_channels == 3 else region[:, :, 0]
        t = self.frame_time(i)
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
        return frame, self._truth_row(i, t, joints_px.mean(axis=0))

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
        for (cx, cy) in joints_px:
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
        jm = m.joints_world([t])[0]
        ideal = self.camera.world_to_ideal(jm)
        px = self.camera.distort(ideal)
        com_y, com_vy = m.com([t])
        row = {col.FRAME: i, col.T: t, "phase": st["phase"][0],
               col.KNEE_ANGLE: st[col.KNEE_ANGLE][0], col.KNEE_RATE: st[col.KNEE_RATE][0],
               col.FOOT_Y: st[col.FOOT_Y][0], col.COM_Y: com_y[0], col.COM_VY: com_vy[0]}
        for k, j in enumerate(col.JOINTS):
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


# ------------------------------------------------------------------------------------------
# whole trials on disk
# ------------------------------------------------------------------------------------------
FOURCC = {".mp4": "mp4v", ".avi": "MJPG", ".mkv": "FFV1", ".mov": "mp4v"}


def truth_summary(motion: TrialMotion, *, n_frames: int, camera: Camera, sensor: Sensor,
                  scene: Scene, seed: int, video: str) -> dict:
    """The per-trial truth (JSON-ready)."""
    fps = sensor.fps
    out = {
        "video": video, "fps": fps, "container_fps": sensor.written_fps, "frames": n_frames,
        "width": camera.width_px, "height": camera.height_px, "seed": seed,
        "robot": motion.spec.name,
        "charged_knee_angle_deg": math.degrees(motion.charged_angle_rad),
        "stored_energy_J": motion.stance.stored_energy_J,
        "release_time_s": motion.release_time_s, "release_frame": motion.release_time_s * fps,
        "took_off": motion.took_off,
        "camera": camera.as_dict(), "sensor": asdict(sensor), "scene": asdict(scene),
    }
    if motion.took_off:
        to = motion.stance.takeoff
        t_to = motion.takeoff_time_s
        out.update({
            "takeoff": {"time_s": t_to, "frame": t_to * fps, "knee_angle_deg": to.knee_angle_deg,
                        "knee_rate_radps": to.knee_rate_radps,
                        "com_vertical_velocity_mps": to.com_vy_mps,
                        "com_height_m": to.com_height_m, "classification": to.classification},
            "acceleration_time_s": to.time_s,
            "efficiency": to.efficiency, "jump_height_m": to.jump_height_m,
            "normalised_jump_height": to.normalised_jump_height,
            "energy_fractions": to.energy.fractions(to.stored_energy_J),
            "straight_pose_stops_s": [motion.release_time_s + s for s in motion.flight.stops_s],
            "landed_in_clip": motion.flight.landed,
        })
    else:
        out["no_takeoff_reason"] = motion.stance.reason
    return out


def render_outputs(path: Path) -> list[str]:
    """The names :func:`render_trial` writes beside each other: the video (or folder of
    frames) and its truth and spec."""
    stem = Path(path).stem
    return [Path(path).name, f"{stem}.truth.csv", f"{stem}.truth.json", f"{stem}.robot.toml"]


def render_trial(spec: RobotSpec, path: str | Path, *, camera: Camera | None = None,
                 sensor: Sensor = Sensor(), scene: Scene = Scene(),
                 charged_angle_rad: float = math.radians(25.0), hold_frames: int = 30,
                 release_phase: float = 0.37, flight_frames: int = 80,
                 n_frames: int | None = None, seed: int = 0, codec: str = "auto",
                 crf: int = 10, preset: str = "medium", capture: Capture = Capture()) -> dict:
    """Render a whole trial with ``<stem>.truth.csv``, ``.truth.json`` and ``.robot.toml`` beside.

    ``path`` is a video file or, without a suffix, a folder of numbered PNG frames (16-bit
    TIFF when ``sensor.bit_depth`` > 8). ``codec`` ``"auto"``: H.264 at constant quality
    ``crf`` for ``.mp4``/``.mov`` when PyAV is installed (``"x264"``), else OpenCV's MPEG-4
    (``"mp4v"``); MJPEG for ``.avi``; lossless FFV1 for ``.mkv`` (the only video file for more
    than 8 bits, through PyAV: ``gray10le``, ``gray12le`` ...). Lossy codecs drop marker
    motions much smaller than a pixel: keep ``crf`` low. The release is ``release_phase`` of a
    frame after frame ``hold_frames``; ``n_frames`` defaults to the hold, the acceleration phase
    and ``flight_frames``. Frames are streamed to the writer; everything is written to a staging
    folder and moved into place when complete. ``capture`` writes some of the camera's
    ``n_frames`` frames, or some twice, with honest or even timestamps (:class:`Capture`).
    Returns the truth summary.
    """
    path = Path(path)
    camera = camera or default_camera()
    if hold_frames < 0 or not 0.0 <= release_phase < 1.0:
        raise ValueError("hold_frames must be >= 0 and release_phase in [0, 1)")
    suffix = path.suffix.lower()
    if suffix and suffix not in FOURCC:
        raise ValueError(f"{path}: unsupported video extension (use one of {sorted(FOURCC)} "
                         "or no extension for a folder of PNG frames)")
    if sensor.bit_depth > 8 and suffix and (suffix != ".mkv" or codec not in ("auto", "FFV1")):
        raise ValueError(f"{path}: {sensor.bit_depth}-bit frames are written to a folder of "
                         "TIFFs (no extension) or to .mkv (FFV1)")
    fps = sensor.fps
    release = (hold_frames + release_phase) / fps
    if n_frames is None:
        probe = simulate(spec, charged_angle_rad=charged_angle_rad)
        accel = probe.takeoff.time_s if probe.took_off else 0.1
        n_frames = int(math.ceil((release + accel) * fps)) + flight_frames
    if max(capture.frames(n_frames)) >= n_frames:
        raise ValueError(f"the capture sequence names camera frames beyond the {n_frames} "
                         "rendered")
    motion = trial_motion(spec, charged_angle_rad=charged_angle_rad, release_time_s=release,
                          end_time_s=(n_frames + 1) / fps)
    renderer = FrameRenderer(motion, camera, sensor=sensor, scene=scene, seed=seed)
    stem = path.stem
    with staged_files(path.parent, render_outputs(path)) as tmp:
        rows = [row for _, row in _write_frames(renderer, n_frames, tmp / path.name, suffix,
                                                sensor, camera, codec, crf, preset, capture)]
        pd.DataFrame(rows).to_csv(tmp / f"{stem}.truth.csv", index=False)
        (tmp / f"{stem}.robot.toml").write_text(spec.to_toml())
        summary = truth_summary(motion, n_frames=n_frames, camera=camera, sensor=sensor,
                                scene=scene, seed=seed, video=path.name)
        summary["codec"] = _codec(suffix, codec) if suffix else \
            ("tiff" if sensor.bit_depth > 8 else "png")
        summary["robot_spec"] = f"{stem}.robot.toml"
        if not capture.faithful:
            summary["frames"] = len(rows)
            summary["capture"] = {"camera_frames": n_frames,
                                  "sequence": list(capture.frames(n_frames)),
                                  "timestamps": capture.timestamps}
        (tmp / f"{stem}.truth.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


class _PyAVWriter:
    """Frames through PyAV: ``codec`` with the stream's ``pix_fmt`` and ``options``, each
    frame handed over as ``frame_format``."""

    def __init__(self, path: Path, fps: float, width: int, height: int, *, codec: str,
                 pix_fmt: str, frame_format: str, options: dict | None = None) -> None:
        import av

        self._av = av
        self.container = av.open(str(path), "w")
        self.stream = self.container.add_stream(codec, rate=Fraction(fps).limit_denominator(
            1000))
        self.stream.width, self.stream.height = width, height
        self.stream.pix_fmt = pix_fmt
        if options:
            self.stream.options = options
        self.format = frame_format

    @classmethod
    def h264(cls, path: Path, fps: float, width: int, height: int, colour: bool, crf: int,
             preset: str) -> "_PyAVWriter":
        """H.264 (libx264) at a constant quality (CRF): small files, and at a low CRF the small
        motions that marker timing depends on survive the compression. "grain" keeps fine
        detail (without it the first sub-pixel steps of a marker that starts to move are
        dropped as noise); one thread and no rate-control lookahead make a rendered trial the
        same file every time (with it, libx264 here gives a different bitstream now and then
        from the same frames)."""
        return cls(path, fps, width, height, codec="libx264", pix_fmt="yuv420p",
                   frame_format="bgr24" if colour else "gray",
                   options={"crf": str(crf), "preset": preset, "tune": "grain", "threads": "1",
                            "x264-params": "rc-lookahead=0:mbtree=0"})

    @classmethod
    def deep_ffv1(cls, path: Path, fps: float, width: int, height: int, bits: int
                  ) -> "_PyAVWriter":
        """Lossless FFV1 at 9–16 bits (``gray{bits}le``): what the PyAV reader delivers back
        exactly."""
        fmt = f"gray{bits}le" if bits < 16 else "gray16le"
        return cls(path, fps, width, height, codec="ffv1", pix_fmt=fmt, frame_format=fmt)

    TIME_BASE = Fraction(1, 1_000_000)
    """Timestamps given with :meth:`write` are written to the microsecond."""

    def write(self, frame: np.ndarray, time_s: float | None = None) -> None:
        """Encode ``frame``, at ``time_s`` on the container's clock where given (else the
        next tick at the stream's rate)."""
        vf = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format=self.format)
        if time_s is not None:
            if self.stream.codec_context.time_base != self.TIME_BASE:
                self.stream.codec_context.time_base = self.TIME_BASE
                self.stream.time_base = self.TIME_BASE
            vf.pts = round(time_s / self.TIME_BASE)
            vf.time_base = self.TIME_BASE
        for packet in self.stream.encode(vf):
            self.container.mux(packet)

    def release(self) -> None:
        for packet in self.stream.encode():
            self.container.mux(packet)
        self.container.close()


def _write_tiff(path: Path, frame: np.ndarray, sensor: Sensor) -> None:
    """One deep frame as a 16-bit grey TIFF (baseline, uncompressed) with its significant
    bits in the standard MaxSampleValue tag, as camera software writes them."""
    import tifffile

    tifffile.imwrite(path, frame, photometric="minisblack",
                     extratags=[(281, "H", 1, 2 ** sensor.bit_depth - 1, True)])


class _OpenCVWriter:
    def __init__(self, path: Path, fourcc: str, fps: float, width: int, height: int,
                 colour: bool) -> None:
        self.writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps,
                                      (width, height), isColor=colour)
        if not self.writer.isOpened():
            raise RuntimeError(f"{path.name}: OpenCV cannot write this format ({fourcc})")

    def write(self, frame: np.ndarray, time_s: float | None = None) -> None:
        self.writer.write(frame)           # at the stream's rate (no timestamps of its own)

    def release(self) -> None:
        self.writer.release()


def _codec(suffix: str, codec: str) -> str:
    if codec == "auto":
        if suffix in (".mp4", ".mov") and "pyav" in available_backends():
            return "x264"
        return FOURCC[suffix]
    return codec


def _write_frames(renderer: FrameRenderer, n_frames: int, target: Path, suffix: str,
                  sensor: Sensor, camera: Camera, codec: str, crf: int, preset: str,
                  capture: Capture = Capture()) -> Iterator[tuple[np.ndarray, dict]]:
    """Render and write the frames ``capture`` lists; yields each written frame with its
    truth row (``t_s``: the capture time of what it shows; where ``capture`` is not every
    frame once, ``frame`` is its place in the file and ``camera_frame`` the camera frame it
    shows)."""
    sequence = capture.frames(n_frames)

    def written() -> Iterator[tuple[int, np.ndarray, dict]]:
        last: tuple[int, np.ndarray, dict] | None = None
        for place, i in enumerate(sequence):
            if last is None or last[0] != i:
                frame, row = renderer.render(i)
                last = (i, frame, row)
            yield place, last[1], last[2] if capture.faithful else \
                {**last[2], col.FRAME: place, "camera_frame": i}

    stamped = capture.timestamps == "capture" and not capture.faithful
    if not suffix:
        if capture.timestamps == "even" and not capture.faithful:
            raise ValueError(f"{target}: a folder of frames is numbered by the camera's frames: "
                             "render a faulty capture chain to a video file")
        target.mkdir()
        for place, frame, row in written():
            name = f"frame_{sequence[place]:06d}"
            if frame.dtype == np.uint8:
                cv2.imwrite(str(target / f"{name}.png"), frame)
            else:
                _write_tiff(target / f"{name}.tif", frame, sensor)
            yield frame, row
        return
    codec = _codec(suffix, codec)
    if stamped and not (codec == "x264" or sensor.bit_depth > 8):
        raise ValueError(f"{target}: capture timestamps with gaps are written through PyAV "
                         "(H.264 in .mp4/.mov, FFV1 in .mkv)")
    size = (sensor.written_fps, camera.width_px, camera.height_px, sensor.colour)
    if sensor.bit_depth > 8:
        writer = _PyAVWriter.deep_ffv1(target, sensor.written_fps, camera.width_px,
                                       camera.height_px, sensor.bit_depth)
    elif codec == "x264":
        writer = _PyAVWriter.h264(target, *size, crf, preset)
    else:
        writer = _OpenCVWriter(target, codec, *size)
    # the container's clock runs at its own rate (a playback rate for an export)
    scale = sensor.fps / sensor.written_fps
    try:
        for place, frame, row in written():
            writer.write(frame, time_s=row[col.T] * scale if stamped else None)
            yield frame, row
    finally:
        writer.release()


# ------------------------------------------------------------------------------------------
# checkerboards
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CheckerboardSet:
    paths: list[Path]
    object_points: np.ndarray          # (n_corners, 3) in metres, board frame
    image_points: list[np.ndarray]     # per image (n_corners, 2) recorded px (exact)
    pattern: tuple[int, int]
    square_m: float
    rvecs: list[np.ndarray] = field(default_factory=list)
    tvecs: list[np.ndarray] = field(default_factory=list)


def _board_poses(n: int, rng: np.random.Generator, camera: Camera, size_m: tuple[float, float]
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random board poses whose projections fill a good part of the image."""
    poses = []
    f = camera.focal_px
    w_m, h_m = size_m
    while len(poses) < n:
        # distance so the board spans 45–80 % of the image width
        frac = rng.uniform(0.45, 0.8)
        z = f * w_m / (frac * camera.width_px)
        rx, ry = np.radians(rng.uniform(-35, 35, size=2))
        rz = np.radians(rng.uniform(-20, 20))
        R, _ = cv2.Rodrigues(np.array([rx, ry, rz]))
        # centre the board somewhere in the middle 60 % of the image
        cx, cy = camera.principal
        u = rng.uniform(0.3, 0.7) * camera.width_px
        v = rng.uniform(0.3, 0.7) * camera.height_px
        centre = np.array([(u - cx) / f * z, (v - cy) / f * z, z])
        t = centre - R @ np.array([w_m / 2, h_m / 2, 0.0])
        corners = np.array([[0, 0, 0], [w_m, 0, 0], [w_m, h_m, 0], [0, h_m, 0]], float)
        cam_pts = corners @ R.T + t
        if (cam_pts[:, 2] <= 0.05).any():
            continue
        uv = cam_pts[:, :2] / cam_pts[:, 2:] * f + np.array([cx, cy])
        margin = 0.03 * camera.width_px
        if ((uv[:, 0] < margin) | (uv[:, 0] > camera.width_px - margin)
                | (uv[:, 1] < margin) | (uv[:, 1] > camera.height_px - margin)).any():
            continue
        poses.append((cv2.Rodrigues(R)[0].ravel(), t))
    return poses


def render_checkerboards(camera: Camera, out_dir: str | Path, *, n_images: int = 12,
                         pattern: tuple[int, int] = (9, 6), square_m: float = 0.025,
                         noise_sigma: float = 2.0, seed: int = 0, prefix: str = "board",
                         poses: list[tuple[np.ndarray, np.ndarray]] | None = None
                         ) -> CheckerboardSet:
    """Render checkerboard photos through ``camera`` (distortion included), exactly per pixel.

    ``pattern`` is the number of inner corners (columns, rows). Each pixel is traced back through
    the lens onto the board plane and 4×4 sub-sampled. The boards lie in random poses, or in
    ``poses`` (``rvec, tvec`` of the board's outer corner, e.g. :meth:`Camera.plane_pose`: a
    board lying in the marker plane). Returns the files and exact corners.
    """
    cols, rows = pattern
    size = ((cols + 1) * square_m, (rows + 1) * square_m)
    # inner corners in the board frame; the board's origin is its outer corner
    gx, gy = np.meshgrid(np.arange(1, cols + 1), np.arange(1, rows + 1))
    obj = np.stack([gx.ravel() * square_m, gy.ravel() * square_m, np.zeros(gx.size)], axis=1)
    margin = 0.6 * square_m  # white border around the squares

    def paint(bx, by):
        i, j = np.floor(bx / square_m), np.floor(by / square_m)
        inside = (bx > -margin) & (bx < size[0] + margin) & (by > -margin) \
            & (by < size[1] + margin)
        squares = (i >= 0) & (i <= cols) & (j >= 0) & (j <= rows)
        black = squares & ((i + j) % 2 == 0)
        return np.where(inside, np.where(black, 30.0, 225.0), 110.0)

    return _render_boards(camera, Path(out_dir), n_images=n_images, size_m=size, obj=obj,
                          paint=paint, pattern=pattern, spacing_m=square_m, kind="checkerboard",
                          noise_sigma=noise_sigma, seed=seed, prefix=prefix, poses=poses)


CIRCLE_RADIUS = 0.3
"""The rendered circle grids' discs: this fraction of the centre spacing in a row."""


def render_circle_grids(camera: Camera, out_dir: str | Path, *, n_images: int = 12,
                        pattern: tuple[int, int] = (7, 5), spacing_m: float = 0.03,
                        asymmetric: bool = False, noise_sigma: float = 2.0, seed: int = 0,
                        prefix: str = "grid") -> CheckerboardSet:
    """Render circle-grid photos through ``camera``, as :func:`render_checkerboards` does.

    ``pattern`` counts circles (columns, rows) as OpenCV's ``findCirclesGrid`` does; dark discs
    on white, ``spacing_m`` between neighbouring centres in a row. An asymmetric grid's rows
    are ``spacing_m / 2`` apart and every other row is shifted by ``spacing_m / 2`` (OpenCV's
    layout: centre (i, j) at ``((2j + i mod 2) s/2, i s/2)``). Returns the files and the exact
    projected centres."""
    cols, rows = pattern
    r = CIRCLE_RADIUS * spacing_m
    if asymmetric:
        h = spacing_m / 2
        ii, jj = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        centres = np.stack([((2 * jj + ii % 2) * h).ravel(), (ii * h).ravel()], axis=1)
    else:
        gx, gy = np.meshgrid(np.arange(cols), np.arange(rows))
        centres = np.stack([gx.ravel() * spacing_m, gy.ravel() * spacing_m], axis=1)
    centres = centres + 2 * r                                # a white border
    size = tuple(float(v) for v in centres.max(axis=0) + 2 * r)
    obj = np.concatenate([centres, np.zeros((len(centres), 1))], axis=1)

    pitch = spacing_m / 2 if asymmetric else spacing_m       # between rows

    def paint(bx, by):
        # the nearest centre: in the nearest row and the rows beside it, the nearest column
        x, y = bx - 2 * r, by - 2 * r
        row = np.rint(y / pitch)
        d2 = np.full(bx.shape, np.inf)
        for i in (row - 1, row, row + 1):
            i = np.clip(i, 0, rows - 1)
            shift = (i % 2) * pitch if asymmetric else 0.0
            j = np.clip(np.rint((x - shift) / spacing_m), 0, cols - 1)
            d2 = np.minimum(d2, (x - shift - j * spacing_m) ** 2 + (y - i * pitch) ** 2)
        inside = (bx > 0) & (bx < size[0]) & (by > 0) & (by < size[1])
        return np.where(inside, np.where(d2 < r * r, 30.0, 225.0), 110.0)

    return _render_boards(camera, Path(out_dir), n_images=n_images, size_m=size, obj=obj,
                          paint=paint, pattern=pattern, spacing_m=spacing_m,
                          kind="acircles" if asymmetric else "circles",
                          noise_sigma=noise_sigma, seed=seed, prefix=prefix)


def _render_boards(camera: Camera, out_dir: Path, *, n_images: int, size_m, obj, paint,
                   pattern, spacing_m: float, kind: str, noise_sigma: float, seed: int,
                   prefix: str, poses=None) -> CheckerboardSet:
    """Boards of ``size_m`` in random poses: each pixel traced back through the lens onto the
    board plane, painted by ``paint(bx, by)`` (board-frame metres), 4×4 sub-sampled, with
    noise; ``obj``, the board points whose projections are the truth. Written into
    ``out_dir`` when all are done, never over a file the program did not write."""
    rng = np.random.default_rng(seed)
    h, w = camera.height_px, camera.width_px
    ss = 4
    off = (np.arange(ss) + 0.5) / ss - 0.5
    us = (np.arange(w)[:, None] + off).ravel()
    vs = (np.arange(h)[:, None] + off).ravel()
    U, V = np.meshgrid(us, vs)
    ideal = camera.undistort(np.stack([U, V], axis=-1).reshape(-1, 2))
    cx, cy = camera.principal
    rays = np.stack([(ideal[:, 0] - cx) / camera.focal_px, (ideal[:, 1] - cy) / camera.focal_px,
                     np.ones(len(ideal))], axis=1)
    chosen = _board_poses(n_images, rng, camera, size_m) if poses is None else poses
    names = [f"{prefix}_{k:02d}.png" for k in range(len(chosen))] + [f"{prefix}s.truth.json"]
    with staged_files(out_dir, names) as tmp:
        boards = _paint_boards(camera, tmp, chosen, rays, (h, w, ss), obj, paint, pattern,
                               spacing_m, kind, noise_sigma, rng, prefix)
    return replace(boards, paths=[out_dir / p.name for p in boards.paths])


def _paint_boards(camera: Camera, out_dir: Path, chosen, rays, shape, obj, paint, pattern,
                  spacing_m: float, kind: str, noise_sigma: float, rng,
                  prefix: str) -> CheckerboardSet:
    """The boards of :func:`_render_boards` in the poses ``chosen``, written into
    ``out_dir``."""
    h, w, ss = shape
    paths, image_points, rvecs, tvecs = [], [], [], []
    for k, (rvec, tvec) in enumerate(chosen):
        R, _ = cv2.Rodrigues(rvec)
        n = R[:, 2]
        s = (n @ tvec) / (rays @ n)                  # ray parameter hitting the plane
        p = rays * s[:, None] - tvec                 # camera frame → board frame
        bx, by = p @ R[:, 0], p @ R[:, 1]
        val = paint(bx, by)
        img = val.reshape(h, ss, w, ss).mean(axis=(1, 3))
        img += rng.normal(0.0, noise_sigma, size=img.shape)
        img8 = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        path = out_dir / f"{prefix}_{k:02d}.png"
        cv2.imwrite(str(path), img8)
        paths.append(path)
        proj, _ = cv2.projectPoints(obj, rvec, tvec, camera.matrix, camera.distortion)
        image_points.append(proj.reshape(-1, 2))
        rvecs.append(rvec)
        tvecs.append(tvec)
    boards = CheckerboardSet(paths, obj, image_points, pattern, spacing_m, rvecs, tvecs)
    truth = {"pattern": list(pattern), "square_m": spacing_m, "camera": camera.as_dict(),
             "images": [{"path": p.name, "corners_px": ip.tolist(), "rvec": r.tolist(),
                         "tvec": t.tolist()} for p, ip, r, t in zip(paths, image_points, rvecs,
                                                                    tvecs)]}
    if kind != "checkerboard":
        truth = {"kind": kind, **truth}
    (out_dir / f"{prefix}s.truth.json").write_text(json.dumps(truth, indent=1) + "\n")
    return boards


