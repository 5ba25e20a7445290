"""Small rendered trials and patches held in memory, shared by the tests and the benchmarks.

* :class:`NoisyFrames`, :func:`blurred_footage`, :func:`stiff_damped_footage` — trials
  rendered once without noise and streamed with seeded noise (:meth:`NoisyFrames.source`);
  :func:`measure_trial`, :func:`measure_source` — measured as ``analyse`` does;
* :func:`marker_patch` — one marker's patch with its links, a ground line, a backing disc, a
  body part beside it, smeared;
* :func:`centroid_errors` — the renderer's marker truth against a plain intensity centroid;
* :func:`write_mraw` — frames written in Photron's MRAW layout (8, 12 packed or 16 bits);
* :func:`charged_trials`, :func:`budget_of`, :func:`true_parts` — trials for the loss budget
  and the joint fit, and the split the true parameters give.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from .. import columns as col
from ..budget import ModelState, loss_budget, model_parts, nominal_state
from ..fit import KneeData, fit, knee_floor_rad
from ..markers.centre import MARKER_FLOOR_PX
from .raster import FrameRenderer, _disc_coverage

__all__ = ["NoisyFrames", "blurred_footage", "stiff_damped_footage", "measure_trial",
           "measure_source", "marker_patch", "half_plane", "PATCH_SIZE", "LINK_DEGREES",
           "centroid_errors", "marker_centroid", "write_mraw", "CIHX", "charged_trials",
           "CHARGES_DEG", "budget_of", "true_parts", "measured_values", "floor_of"]


def measure_trial(source, spec, *, camera=None):
    """track → calibrate → measure → fit → the take-off again, as the analysis does:
    ``(tracks, pipeline.analysis.Measured)``."""
    from ..analysis import measure_tracks
    from ..tracking import track

    tracks = track(source, knees_pass=not spec.knee_stop)
    return tracks, measure_tracks(tracks, source.path, spec, camera=camera)


def measure_source(source, spec, *, camera=None):
    """:func:`measure_trial`'s ``(tracks, plane, kinematics)`` (for the stage tests)."""
    tracks, m = measure_trial(source, spec, camera=camera)
    return tracks, m.plane, m.kinematics


class NoisyFrames:
    """Noise-free rendered frames, and seeded noisy copies of them streamed as a video."""

    def __init__(self, renderer, n_frames):
        rows = [renderer.render(i) for i in range(n_frames)]
        self.frames = [f for f, _ in rows]
        import pandas as pd

        self.truth = pd.DataFrame([r for _, r in rows])
        self.camera = renderer.camera
        self.fps = renderer.sensor.fps

    def source(self, seed, sigma=2.0):
        from ..frames.video import VideoSource

        frames, cam, fps = self.frames, self.camera, self.fps

        class Source(VideoSource):
            backend = "noisy"

            def __init__(self):
                super().__init__(Path(f"<rendered, noise seed {seed}>"), None)
                self.width, self.height = cam.width_px, cam.height_px
                self.container_fps, self.claimed_frames = fps, len(frames)

            def _decode(self):
                rng = np.random.default_rng(seed)
                for f in frames:
                    yield np.clip(f + np.rint(rng.normal(0, sigma, f.shape)), 0,
                                   255).astype(np.uint8)

        return Source()


def blurred_footage(spec, *, release_time_s=20.37e-3, exposure_s=1e-3, charged_deg=25.0):
    """A trial at 1000 fps, 400x480 at 450 px/m, 120 frames rendered once without noise:
    ``(motion, NoisyFrames)`` (also the footage of the smoothing and accuracy benchmarks)."""
    from .motion import trial_motion
    from .raster import Sensor, default_camera

    motion = trial_motion(spec, charged_angle_rad=math.radians(charged_deg),
                          release_time_s=release_time_s, end_time_s=0.14)
    cam = default_camera(400, 480, scale_px_per_m=450.0, focal_px=800.0)
    renderer = FrameRenderer(motion, cam, sensor=Sensor(exposure_s=exposure_s, noise_sigma=0.0))
    return motion, NoisyFrames(renderer, 120)


def stiff_damped_footage(spec, *, stiffness_factor=1.1, damping=0.002, charged_deg=25.0):
    """A robot ``stiffness_factor`` times as stiff as ``spec`` (by default 10 % stiffer: 0.77
    N m/rad for the demonstrator's 0.7) with ``damping`` N m s/rad in its knees, charged to
    ``charged_deg``, filmed at 900 px/m with 24 px markers (1 ms exposure), 95 frames rendered
    once without noise: ``(true spec, motion, NoisyFrames)``."""
    from .motion import trial_motion
    from .raster import Scene, Sensor, default_camera

    true = spec.replace(stiffness_per_knee_Nm_per_rad=stiffness_factor
                        * spec.stiffness_per_knee_Nm_per_rad,
                        damping_per_knee_Nms_per_rad=damping)
    motion = trial_motion(true, charged_angle_rad=math.radians(charged_deg),
                          release_time_s=20.37e-3, end_time_s=0.1)
    cam = default_camera(800, 960, scale_px_per_m=900.0, focal_px=1600.0)
    renderer = FrameRenderer(motion, cam, sensor=Sensor(exposure_s=1e-3, noise_sigma=0.0),
                             scene=Scene(marker_diameter_px=24))
    return true, motion, NoisyFrames(renderer, 95)


PATCH_SIZE = 96


LINK_DEGREES = (200.0, 340.0)   # a knee-like pair of links, below the horizontal


def marker_patch(cx, cy, *, r, rng, bg=100.0, marker=233.0, link=None, link_width=0.0,
          backing=0.0, line=None, body=None, smear=(0.0, 0.0), noise=1.0, parts=True):
    """The patch and the unit vectors along its links. ``line`` is ``(level, width)`` of a
    bright ground line through the marker's centre; ``body`` is ``(level, normal_deg,
    distance, moves)``: the part of a body beyond a straight edge that far from the marker's
    centre (normal pointing away from it), which moves with the marker or stays where the
    marker is at mid-exposure. Without ``parts``, only the background and a body that does
    not move (the scene without the robot)."""
    acc = np.zeros((PATCH_SIZE, PATCH_SIZE))
    steps = np.linspace(-0.5, 0.5, 41) if any(smear) else [0.0]
    dirs = [(math.cos(math.radians(d)), math.sin(math.radians(d))) for d in LINK_DEGREES]
    for s in steps:
        x, y = cx + s * smear[0], cy + s * smear[1]
        img = np.full((PATCH_SIZE, PATCH_SIZE), bg, np.float32)
        if line is not None:
            level, width = line
            top, bottom = y - 0.5 * width, y + 0.5 * width
            cv2.rectangle(img, (0, int(round(top * 16))),
                          (PATCH_SIZE * 16, int(round(bottom * 16))), level, -1, cv2.LINE_AA, 4)
        if body is not None and (parts or not body[3]):
            level, normal, distance, moves = body
            ox, oy = (x, y) if moves else (cx, cy)
            img += (level - img) * half_plane(ox, oy, math.radians(normal), distance)
        if parts and link is not None:
            for u in dirs:
                n = np.array([-u[1], u[0]]) * link_width / 2
                p, q = np.array([x, y]), np.array([x, y]) + 80 * np.asarray(u)
                poly = np.round(np.array([p + n, q + n, q - n, p - n]) * 16).astype(np.int32)
                cv2.fillConvexPoly(img, poly, link, cv2.LINE_AA, 4)
        img = img.astype(np.float64)
        if parts and backing:
            (cov,) = _disc_coverage(x, y, (backing,), 0, 0, PATCH_SIZE, PATCH_SIZE)
            img += (30.0 - img) * cov
        if parts:
            (cov,) = _disc_coverage(x, y, (r,), 0, 0, PATCH_SIZE, PATCH_SIZE)
            img += (marker - img) * cov
        acc += img
    acc /= len(steps)
    acc += rng.normal(0.0, noise, acc.shape)
    return np.clip(np.rint(acc), 0, 255).astype(np.uint8), dirs


def marker_centroid(img: np.ndarray, x: float, y: float, radius: float, level: float):
    """Plain intensity centroid of ``img - level`` inside a circle around (x, y)."""
    r = int(math.ceil(radius)) + 1
    x0, y0 = int(round(x)) - r, int(round(y)) - r
    patch = img[y0:y0 + 2 * r + 1, x0:x0 + 2 * r + 1].astype(float) - level
    yy, xx = np.mgrid[y0:y0 + 2 * r + 1, x0:x0 + 2 * r + 1]
    w = np.where(np.hypot(xx - x, yy - y) <= radius, patch, 0.0)
    return (w * xx).sum() / w.sum(), (w * yy).sum() / w.sum()


def centroid_errors(renderer: FrameRenderer, frames, suffix: str):
    errors = []
    radius = renderer.marker_r + 3.0
    for i in frames:
        img, row = renderer.render(i)
        apart = math.hypot(row["A_x_px"] - row["D_x_px"], row["A_y_px"] - row["D_y_px"])
        for j in col.JOINTS:
            if j in "AD" and apart < 2 * renderer.backing_r + 2:  # knees overlapping in flight
                continue
            x, y = row[f"{j}_x_px{suffix}"], row[f"{j}_y_px{suffix}"]
            level = renderer.backing_level[0] * renderer._light_at((x, y))
            cx, cy = marker_centroid(img, x, y, radius, level)
            errors.append(math.hypot(cx - x, cy - y))
    return np.array(errors)


def pack12(frames: np.ndarray) -> bytes:
    """12-bit samples, two pixels in three bytes (Photron's packed MRAW)."""
    p = frames.astype(np.uint16).reshape(-1, 2)
    a, b = p[:, 0], p[:, 1]
    out = np.stack([a >> 4, ((a & 0xF) << 4) | (b >> 8), b & 0xFF], axis=1)
    return out.astype(np.uint8).tobytes()


def write_mraw(frames: np.ndarray, path: Path, bits: int) -> None:
    if bits == 12:
        path.write_bytes(pack12(frames))
    elif bits == 16:
        path.write_bytes(frames.astype("<u2").tobytes())
    else:
        path.write_bytes(frames.astype(np.uint8).tobytes())


CIHX = """<?xml version="1.0" encoding="utf-8"?>
<cih>
    <fileInfo><date>2026/12/19</date></fileInfo>
    <imageFileInfo><fileFormat>Mraw</fileFormat></imageFileInfo>
    <imageDataInfo>
        <resolution><width>{w}</width><height>{h}</height></resolution>
        <colorInfo><type>Mono</type><bit>12</bit></colorInfo>
        <effectiveBit><depth>12</depth><side>Lower</side></effectiveBit>
    </imageDataInfo>
    <frameInfo><recordedFrame>{n}</recordedFrame><totalFrame>{n}</totalFrame>
        <startFrame>-{n}</startFrame></frameInfo>
    <recordInfo><recordRate>{fps}</recordRate><shutterSpeed>{reciprocal}</shutterSpeed>
        <shutterSpeedNsec>{ns}</shutterSpeedNsec></recordInfo>
    <deviceInfo><deviceName>rendered</deviceName></deviceInfo>
    <basicInfo><comment></comment></basicInfo>
</cih>
"""


def measured_values(kin, spec):
    v, v_sd = kin.takeoff_com_vy.value, kin.takeoff_com_vy.sd
    eff = 0.5 * spec.total_mass_kg * v * v / spec.elastic_energy_J(kin.charged_angle.value)
    return {"efficiency": (eff, 2 * eff * v_sd / v), "com_vertical_velocity_mps": (v, v_sd),
            "takeoff_knee_angle_deg": (math.degrees(kin.takeoff_angle.value),
                                       math.degrees(kin.takeoff_angle.sd))}


def floor_of(plane, spec):
    return knee_floor_rad(MARKER_FLOOR_PX * plane.metres_per_px, spec.segment_length_m)


def budget_of(clips, spec, seed):
    """As ``analyse`` does: the fit with the markers' systematic floor, then the budget."""
    _, plane, kin = measure_source(clips.source(seed=seed), spec)
    fitted = fit(kin, spec, floor_rad=floor_of(plane, spec))
    return kin, loss_budget(spec, fitted, measured_values(kin, spec),
                            measured_charge_rad=kin.charged_angle.value,
                            measured_charge_sd_rad=kin.charged_angle.sd)


def true_parts(spec, true, motion, kin):
    """The same split of the model run with the parameters the footage was rendered with."""
    return model_parts(spec, nominal_state(spec, kin.charged_angle.value),
                       ModelState(true.stiffness_per_knee_Nm_per_rad, true.natural_angle_rad,
                                  true.damping_per_knee_Nms_per_rad, motion.charged_angle_rad))


CHARGES_DEG = (20.0, 22.5, 25.0, 27.5, 30.0)


def charged_trials(spec):
    """Five trials of ``spec`` charged to 20–30° (:data:`CHARGES_DEG`), each measured and
    fitted alone as ``analyse`` does (with the markers' systematic floor): ``(motion, knee
    angle data, fit)`` each (also the trials of ``benchmarks/budget.py``)."""
    out = []
    for i, charged in enumerate(CHARGES_DEG):
        motion, clips = blurred_footage(spec, charged_deg=charged)
        _, plane, kin = measure_source(clips.source(seed=10 + i), spec)
        floor = floor_of(plane, spec)
        out.append((motion, KneeData.of(kin, floor_rad=floor), fit(kin, spec, floor_rad=floor)))
    return out


def half_plane(x, y, normal, distance):
    """Exact coverage of each pixel of the patch by the half-plane beyond the straight edge
    ``distance`` from ``(x, y)`` along the unit normal at angle ``normal`` (radians): the
    square pixel's area there, integrated in 64 strips across the normal."""
    m = np.array([math.cos(normal), math.sin(normal)])
    yy, xx = np.mgrid[0:PATCH_SIZE, 0:PATCH_SIZE].astype(float)
    beyond = (xx - x) * m[0] + (yy - y) * m[1] - distance   # the pixel centre's distance
    a, b = sorted(np.abs(m))[::-1]                          # the larger component first
    v = (np.arange(64) + 0.5) / 64 - 0.5
    strips = np.clip((beyond[..., None] + b * v) / a + 0.5, 0.0, 1.0)
    return strips.mean(axis=-1).astype(np.float32)
