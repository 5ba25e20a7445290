"""A seeded matrix of filmed trials with the variety real footage has, for testing the
measurement on more than one look.

Real scenes are not one picture: markers are stickers on the links with no backing disc, or
discs on a contrasting backing; links are darker or brighter than the background and run into
the markers; markers are 8 to 30 px across at 300 to 1700 px/m, exposed for up to a frame
interval, so a fast marker smears by up to more than its own size; the foot's marker sits on a
bright ground line; backgrounds are textured or plain, unevenly lit, and flicker with the mains;
clips are saved with lossy or lossless codecs; in flight the robot leaves the top of the view,
its knees meet (or pass each other, without a knee stop); a weak spring makes a slow hop, or
no take-off at all; the push twists the robot about its axis, out of the camera's plane;
a ruler's end and a cable touch the markers, and marker-like dots lie on the wall; a rolling
shutter reads the rows over most of a frame interval; a paddle swept in front of a knee, the foot
or the body marker hides it for a few frames at the push or at the take-off; 6–8 px markers are saved at H.264 CRF
28–32; a phone films at 240 fps in colour, its rows read over 2–4 ms and its frames captured
off an even clock, the capture times its H.264 timestamps.

:func:`scene_matrix` draws trials from those ranges, seeded. Each :class:`SceneCase` has a
``kind`` (the feature it is made to show; the other features are drawn at random) and renders
itself with exact truth (:func:`pipeline.synthetic.clips.render_trial`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..pinhole import Camera
from ..robot import RobotSpec, load_robot
from .clips import render_trial
from .raster import Scene, Sensor

__all__ = ["SceneCase", "scene_matrix", "leaning", "KINDS", "CaseErrors", "TakeoffErrors",
           "evaluate", "TARGETS", "KIND_TARGETS", "ObliqueTrial", "oblique_trial"]

KINDS = (
    "backed markers",
    "bare markers, dark links",
    "bare markers, bright wide links",
    "small markers",
    "large markers",
    "long smear",
    "no motion blur",
    "foot on the ground line",
    "mains flicker",
    "plain, vignetted background",
    "dark markers",
    "H.264",
    "MPEG-4 part 2",
    "leaves the top of the view",
    "no knee stop",
    "slow hop",
    "no take-off",
    "colour, hue only",
    "quadrant markers",
    "turns out of the plane",
    "clutter touching markers",
    "rolling shutter",
    "occluder across a knee",
    "tiny markers, high CRF",
    "phone, 240 fps",
    "occluder across an end",
)
"""What each case of the matrix is made to show (the cases cycle through these)."""

LINK_M = 0.15
WEAK_HOP = {"stiffness_per_knee_Nm_per_rad": 0.06}        # a ~1 cm hop after ~0.36 s
NO_TAKEOFF = {"stiffness_per_knee_Nm_per_rad": 0.05}      # cannot lift the robot from 28°


@dataclass(frozen=True)
class SceneCase:
    """One filmed trial of the matrix: the robot, its charge, the camera, sensor and scene."""

    name: str
    kind: str
    spec: RobotSpec = field(repr=False)
    charged_angle_deg: float
    camera: Camera
    sensor: Sensor
    scene: Scene
    codec: str                  # "FFV1" (lossless), "x264" or "mp4v"
    crf: int
    hold_frames: int
    release_phase: float
    flight_frames: int
    seed: int
    n_frames: int | None = None        # None: the hold, the stance and ``flight_frames``
    lean_deg: float = 0.0              # the robot's lean from the vertical (+: towards +x)
    yaw_rate_degps: float = 0.0        # its turn out of the camera's plane from the release

    @property
    def suffix(self) -> str:
        return ".mkv" if self.codec == "FFV1" else ".mp4"

    @property
    def takes_off(self) -> bool:
        return self.kind != "no take-off"

    def render(self, folder: str | Path) -> tuple[Path, dict]:
        """Render the trial into ``folder`` (its truth files beside the clip); returns the
        clip's path and the truth summary."""
        path = Path(folder) / f"{self.name}{self.suffix}"
        truth = render_trial(self.spec, path, camera=self.camera, sensor=self.sensor,
                             scene=self.scene, charged_angle_rad=math.radians(
                                 self.charged_angle_deg), hold_frames=self.hold_frames,
                             release_phase=self.release_phase,
                             flight_frames=self.flight_frames, n_frames=self.n_frames,
                             seed=self.seed, codec=self.codec, crf=self.crf,
                             preset="veryfast", lean_deg=self.lean_deg,
                             yaw_rate_degps=self.yaw_rate_degps)
        return path, truth


MATRIX_SIZE = len(KINDS)
"""The matrix's trials: one of each kind."""


def scene_matrix(count: int = MATRIX_SIZE, *, seed: int = 0) -> list[SceneCase]:
    """``count`` trials cycling through :data:`KINDS`, every other feature drawn from its
    range with ``np.random.default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    return [_case(k, KINDS[k % len(KINDS)], rng) for k in range(count)]


def _case(k: int, kind: str, rng: np.random.Generator) -> SceneCase:
    u = rng.uniform
    scale = u(300.0, 1700.0)
    diameter = u(8.0, 30.0)
    exposure = u(0.2e-3, 1e-3) if u() < 0.8 else 0.0
    backing = u(1.6, 2.2) if u() < 0.25 else 0.0
    link_level, link_width = u(-0.6, 0.5), u(0.3, 0.7)
    ground = "line" if u() < 0.5 else "plate"
    textured, vignette = u() < 0.7, u(0.0, 0.6)
    flicker = u(0.05, 0.15) if u() < 0.25 else 0.0
    flicker_hz = 100.0 if u() < 0.5 else 120.0
    light = u() < 0.65
    codec = ("FFV1", "x264", "mp4v")[int(rng.choice(3, p=(0.5, 0.3, 0.2)))]
    noise = u(1.0, 4.0)
    charged = u(22.0, 30.0)
    spec = load_robot()
    knee_stop = u() >= 0.2
    leave = False
    flight = 45
    n_frames = None
    colour, colours, quadrants, yaw, clutter = False, None, False, 0.0, False
    readout, order, occluder, high_crf, occluded = 0.0, "top-down", False, None, ""
    fps, jitter, rise = 1000.0, 0.0, 0.45
    if kind == "backed markers":
        backing = u(1.6, 2.2)
    elif kind == "bare markers, dark links":
        backing, link_level = 0.0, u(-0.6, -0.2)
    elif kind == "bare markers, bright wide links":
        backing, link_level, link_width = 0.0, u(0.35, 0.5), u(0.55, 0.7)
    elif kind == "small markers":
        diameter = u(8.0, 10.0)
    elif kind == "large markers":
        scale, diameter = u(1200.0, 1700.0), u(24.0, 30.0)
    elif kind == "long smear":     # a 1 ms exposure at close range: more than a diameter
        scale, diameter, exposure = u(1400.0, 1700.0), u(8.0, 10.0), 1e-3
    elif kind == "no motion blur":
        exposure = 0.0
    elif kind == "foot on the ground line":
        ground = "line"
    elif kind == "mains flicker":
        flicker = u(0.1, 0.15)
    elif kind == "plain, vignetted background":
        textured, vignette = False, u(0.5, 0.8)
    elif kind == "dark markers":
        light = False
    elif kind == "H.264":
        codec = "x264"
    elif kind == "MPEG-4 part 2":
        codec = "mp4v"
    elif kind == "leaves the top of the view":
        leave = True
    elif kind == "no knee stop":
        knee_stop = False
    elif kind == "slow hop":
        spec, charged, flight = spec.replace(**WEAK_HOP), 25.0, 30
    elif kind == "no take-off":
        spec, charged, flight = spec.replace(**NO_TAKEOFF), 28.0, 0
        n_frames = 350           # a third of its slow extension (it would take 0.85 s)
    elif kind == "colour, hue only":
        colour, backing, diameter = True, 0.0, max(diameter, 12.0)
        colours = _hue_only(rng)
    elif kind == "quadrant markers":
        quadrants, backing, light = True, 0.0, False
        diameter, link_level = max(diameter, 14.0), u(0.2, 0.45)
    elif kind == "turns out of the plane":     # up to 200°/s either way (10° at take-off)
        yaw = u(100.0, 200.0) * (1.0 if u() < 0.5 else -1.0)
    elif kind == "clutter touching markers":
        clutter, backing = True, 0.0
    elif kind == "rolling shutter":            # 0.5-0.9 ms of the 1 ms frame interval
        readout, order = u(0.5e-3, 0.9e-3), ("top-down" if u() < 0.5 else "bottom-up")
    elif kind == "occluder across a knee":
        occluder = True
    elif kind == "occluder across an end":     # the foot or the body marker
        occluder, occluded = True, "F" if u() < 0.5 else "B"
    elif kind == "tiny markers, high CRF":
        scale, diameter, codec = u(500.0, 800.0), u(6.0, 8.0), "x264"
        high_crf = int(rng.integers(28, 33))
    elif kind == "phone, 240 fps":             # a metre of flight in view: 40 frames
        fps, jitter, readout = 240.0, u(0.15e-3, 0.25e-3), u(2e-3, 4e-3)
        order, exposure = ("top-down" if u() < 0.5 else "bottom-up"), u(0.5e-3, 2e-3)
        colour, codec, flight, rise = True, "x264", 40, 1.0
        scale, diameter = u(400.0, 600.0), u(8.0, 12.0)
    # a marker no wider than a quarter of a link
    diameter = float(min(diameter, 0.25 * LINK_M * scale))
    spec = spec.replace(knee_stop=knee_stop, name=f"{spec.name} ({kind})")
    camera = _framing(scale, charged, diameter, leave, rng, rise_m=rise)
    crf = int(rng.integers(8, 19))
    crf = crf if high_crf is None else high_crf
    return SceneCase(
        name=f"s{k:02d}", kind=kind, spec=spec, charged_angle_deg=float(charged),
        camera=camera,
        sensor=Sensor(fps=fps, exposure_s=float(exposure), noise_sigma=float(noise),
                      colour=colour, readout_s=float(readout), readout=order,
                      jitter_s=float(jitter)),
        scene=Scene(marker_diameter_px=diameter, backing_ratio=float(backing),
                    light_markers=light, link_level=float(link_level),
                    link_width_ratio=float(link_width), body_parts=u() < 0.5, ground=ground,
                    textured_background=textured, uneven_lighting=float(vignette),
                    flicker_amplitude=float(flicker), flicker_hz=flicker_hz,
                    texture_seed=int(rng.integers(1 << 16)), colours_bgr=colours,
                    quadrant_markers=quadrants, clutter=clutter, occluder=occluder,
                    occluded_joint=occluded),
        codec=codec, crf=crf, hold_frames=int(rng.integers(20, 41)),
        release_phase=float(u(0.0, 1.0)), flight_frames=flight, seed=int(rng.integers(1 << 16)),
        n_frames=None if n_frames is None else n_frames + 40, yaw_rate_degps=float(yaw))


def leaning(case: SceneCase, lean_deg: float) -> SceneCase:
    """``case`` with its robot leaning ``lean_deg`` from the vertical (+: towards +x) on a
    launch guide, the view widened by the room the lean takes: the 0.45 m of rise in view
    drawn out along the lean, to each side (the foot stays where it was in the view)."""
    cam = case.camera
    extra = int(math.ceil(0.45 * abs(math.sin(math.radians(lean_deg))) * cam.scale_px_per_m
                          / 16)) * 16
    wide = dataclasses.replace(cam, width_px=cam.width_px + 2 * extra,
                               origin_px=(cam.origin_px[0] + extra, cam.origin_px[1]))
    return dataclasses.replace(case, name=f"{case.name}_lean{lean_deg:+g}", camera=wide,
                               lean_deg=float(lean_deg))


STICKERS_BGR = ((60.0, 180.0, 95.0), (70.0, 60.0, 200.0), (200.0, 120.0, 40.0),
                (40.0, 150.0, 230.0))
"""Sticker colours (green, red, blue, orange) the hue-only scenes draw from."""


def _hue_only(rng: np.random.Generator) -> tuple[tuple[float, float, float], ...]:
    """Markers of a sticker colour on grey-blue links before a warm wall whose grey levels
    (luma) lie within a few levels of the markers' (links 0–6 below, wall 5–20 above): they
    differ in hue only."""
    marker = np.array(STICKERS_BGR[int(rng.integers(len(STICKERS_BGR)))])
    luma = np.array([0.114, 0.587, 0.299])

    def at(colour, level):            # the colour shifted to the luma ``level``
        c = np.asarray(colour, float)
        return tuple(float(v) for v in np.clip(c + (level - c @ luma), 0, 255))

    m = float(marker @ luma)
    links = at((150.0, 140.0, 125.0), m - rng.uniform(0.0, 6.0))
    wall = at((105.0, 150.0, 180.0), m + rng.uniform(5.0, 20.0))
    return (tuple(map(float, marker)), links, wall)


def _framing(scale: float, charged_deg: float, diameter: float, leave: bool,
             rng: np.random.Generator, rise_m: float = 0.45) -> Camera:
    """A camera square to the robot, the foot near the bottom centre, rolled by up to 2°;
    tall enough for the early flight, or (``leave``) for the take-off and a few centimetres
    more (the body then leaves the top of the view early in the flight)."""
    half_width = LINK_M * math.cos(math.radians(charged_deg) / 2) * scale + 2 * diameter + 24
    width = int(math.ceil(2 * half_width / 16)) * 16
    rise = 2 * LINK_M + 0.05 if leave else rise_m    # metres above the foot's rest in view
    height = int(math.ceil((rise * scale + 3 * diameter + 30) / 16)) * 16
    origin = (width / 2 - 0.5 + rng.uniform(-4, 4), height - 1.5 * diameter - 12)
    return Camera(width, height, scale, origin, focal_px=2.0 * max(width, height),
                  roll_deg=float(rng.uniform(-2.0, 2.0)))


# ------------------------------------------------------------------------------------------
# measured against the truth
# ------------------------------------------------------------------------------------------
FLIGHT_FRAMES_JUDGED = 30
"""Marker errors in motion: the acceleration phase and this many frames of flight."""

TARGETS = {"still_px": 0.05, "moving_px": 0.15, "release_frames": 0.15,
           "takeoff_frames": 0.15, "angle_deg": 0.6, "velocity_percent": 0.5,
           "efficiency": 0.005, "launch_angle_deg": 0.5}
"""The accuracy every scene of the matrix is held to (largest |measured − true|): marker
centres RMS on still frames and in motion, release and take-off time, take-off knee angle,
CoM take-off velocity, efficiency and launch angle ..."""
KIND_TARGETS = {"phone, 240 fps": {"angle_deg": 1.5, "velocity_percent": 1.0,
                                   "efficiency": 0.01}}
"""... but at 240 fps the take-off's own (a frame interval is 4.2 ms, in which the knees open
by some 18°)."""


@dataclass(frozen=True)
class TakeoffErrors:
    """Measured minus true take-off values, each with the standard deviation reported."""

    frame: float
    frame_sd: float
    angle_deg: float
    angle_sd_deg: float
    velocity_percent: float
    velocity_sd_percent: float
    efficiency: float
    efficiency_sd: float
    launch_angle_deg: float = math.nan
    launch_angle_sd_deg: float = math.nan

    def within_two_sd(self) -> dict[str, bool]:
        """For each take-off value (``frame``, ``angle``, ``velocity``, ``efficiency``,
        ``launch``): does the truth lie within ±2 reported sd of the measurement?"""
        pairs = {"frame": (self.frame, self.frame_sd),
                 "angle": (self.angle_deg, self.angle_sd_deg),
                 "velocity": (self.velocity_percent, self.velocity_sd_percent),
                 "efficiency": (self.efficiency, self.efficiency_sd),
                 "launch": (self.launch_angle_deg, self.launch_angle_sd_deg)}
        return {name: bool(abs(error) <= 2 * sd) for name, (error, sd) in pairs.items()}


@dataclass(frozen=True)
class CaseErrors:
    """How one trial of the matrix was measured, against its truth (see :func:`evaluate`).

    Marker errors (px) are against the exposure-averaged truth, over the still frames and over
    the moving ones (:data:`FLIGHT_FRAMES_JUDGED`); ``swapped`` counts frames in which a marker
    was found more than two radii from its own truth (another joint's marker). ``error`` is the
    analysis's error message, if it refused the trial; ``scale_change`` the links' largest
    length change from the standing robot (``calibration.scale_change`` of its summary);
    ``warnings`` what the analysis warned of (a rendered scene, true to its spec, should draw
    none).
    """

    case: SceneCase
    still_rms_px: float
    moving_rms_px: float
    moving_max_px: float
    swapped: int
    release_frames: float
    release_sd_frames: float
    takeoff: TakeoffErrors | None
    said_no_takeoff: bool
    error: str | None = None
    scale_change: float = math.nan
    warnings: tuple[str, ...] = ()     # what the analysis warned of (summary.json's)
    out_of_plane: dict | None = None   # summary.json's quality.out_of_plane

    def shortfalls(self, part: str) -> list[str]:
        """What falls short of :data:`TARGETS` in ``part``, ``"markers"`` (centres and
        identity) or ``"events"`` (release, take-off and its values, or "no take-off" said
        where the robot never leaves the ground), each as a phrase; empty when all hold."""
        if self.error is not None:
            return [f"refused: {self.error}"]
        out: list[str] = []
        if part == "markers":
            checks = [("still_px", self.still_rms_px, " px RMS still"),
                      ("moving_px", self.moving_rms_px, " px RMS moving")]
            if self.swapped:
                out.append(f"{self.swapped} frames swapped")
        elif part == "events":
            checks = [("release_frames", self.release_frames, " frame release")]
            to = self.takeoff
            if not self.case.takes_off:
                if not self.said_no_takeoff or to is not None:
                    out.append("no take-off not said")
            elif to is None:
                out.append("no take-off measured")
            else:
                checks += [("takeoff_frames", to.frame, " frame take-off"),
                           ("angle_deg", to.angle_deg, "° knee angle"),
                           ("velocity_percent", to.velocity_percent, " % velocity"),
                           ("efficiency", to.efficiency, " efficiency"),
                           ("launch_angle_deg", to.launch_angle_deg, "° launch angle")]
        else:
            raise ValueError(f"part: {part!r} is neither 'markers' nor 'events'")
        targets = {**TARGETS, **KIND_TARGETS.get(self.case.kind, {})}
        for key, value, unit in checks:
            if not abs(value) <= targets[key]:           # NaN falls short too
                sign = "" if key.endswith("_px") else "+"
                out.append(f"{value:{sign}.3g}{unit} (target {targets[key]:g})")
        return out


def evaluate(case: SceneCase, folder: str | Path, *, gravity: str = "standing"
             ) -> CaseErrors:
    """Render ``case`` into ``folder`` (unless its clip is there already), analyse it as
    ``analyse`` does (one core; ``gravity`` as ``--gravity``; a rolling shutter given, as
    ``--rolling-shutter-ms`` gives the camera's) and compare the markers, the events and the
    take-off with the truth."""
    import json
    import warnings

    import pandas as pd

    from ..analysis import analyse_video
    from ..errors import PipelineError

    folder = Path(folder)
    path = folder / f"{case.name}{case.suffix}"
    if path.exists():
        truth = json.loads((folder / f"{case.name}.truth.json").read_text())
    else:
        path, truth = case.render(folder)
    rows = pd.read_csv(folder / f"{case.name}.truth.csv")
    nan = math.nan
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = analyse_video(path, spec=case.spec, fps=case.sensor.fps,
                                   decode_threads=1, gravity=gravity,
                                   rolling_shutter=case.sensor.rolling_shutter)
    except PipelineError as exc:
        return CaseErrors(case, nan, nan, nan, 0, nan, nan, None, False, str(exc))
    pos = result.tracks.positions()
    n = min(len(pos), len(rows))
    phase = rows["phase"].to_numpy()[:n]
    moving = phase == "acceleration"
    moving[np.flatnonzero(phase == "flight")[:FLIGHT_FRAMES_JUDGED]] = True
    err = np.stack([np.hypot(pos[:n, k, 0] - rows[f"{j}_x_px_exp"].to_numpy()[:n],
                             pos[:n, k, 1] - rows[f"{j}_y_px_exp"].to_numpy()[:n])
                    for k, j in enumerate("BADF")], axis=1)

    def rms(sel):
        e = err[sel].ravel()
        e = e[np.isfinite(e)]
        return float(np.sqrt(np.mean(e * e))) if len(e) else nan

    seen = err[moving]
    swapped = int(np.sum(np.isfinite(seen) & (seen > case.scene.marker_diameter_px)))
    s = result.summary.to_dict()
    fps = case.sensor.fps
    to_truth, to = truth.get("takeoff"), s["takeoff"]
    takeoff = None
    if to_truth is not None and to is not None:
        v_true = to_truth["com_vertical_velocity_mps"]
        takeoff = TakeoffErrors(
            to["frame"] - to_truth["frame"], to["time_sd_s"] * fps,
            to["knee_angle_deg"] - to_truth["knee_angle_deg"], to["knee_angle_sd_deg"],
            100 * (to["com_vertical_velocity_mps"] / v_true - 1),
            100 * to["com_vertical_velocity_sd_mps"] / v_true,
            s["efficiency"] - truth["efficiency"], s["efficiency_sd"],
            to["launch_angle_deg"] - to_truth["launch_angle_deg"], to["launch_angle_sd_deg"])
    return CaseErrors(case, rms(phase == "hold"), rms(moving),
                      float(np.nanmax(seen)) if np.isfinite(seen).any() else nan, swapped,
                      s["release_frame"] - truth["release_frame"], s["release_sd_s"] * fps,
                      takeoff, s["takeoff"] is None,
                      scale_change=s["calibration"]["scale_change"]["change"],
                      warnings=tuple(s["warnings"]),
                      out_of_plane=s["quality"]["out_of_plane"])


@dataclass(frozen=True)
class ObliqueTrial:
    """A trial filmed by a camera not square to the robot's plane: the clip and its truth,
    checkerboard photos for the lens, and one photo of a board lying in the robot's plane."""

    video: Path
    truth: dict
    boards: list[Path]
    plane_photo: Path


def oblique_trial(spec: RobotSpec, folder: str | Path, *, pitch_deg: float, yaw_deg: float
                  ) -> ObliqueTrial:
    """Render :class:`ObliqueTrial` into ``folder``: 640×480 at 600 px/m, focal length 800 px,
    lens k1 −0.1, the camera turned by ``pitch_deg`` (down) and ``yaw_deg`` (exact
    perspective), 1 ms exposure; 10 boards (9×6, 25 mm); the plane photo's board over the
    robot's standing region."""
    from .boards import render_checkerboards
    from .raster import default_camera

    folder = Path(folder)
    lens = default_camera(640, 480, scale_px_per_m=600.0, focal_px=800.0, k1=-0.1,
                          pitch_deg=pitch_deg, yaw_deg=yaw_deg)
    truth = render_trial(spec, folder / "trial.mkv", camera=lens,
                         sensor=Sensor(exposure_s=1e-3), seed=7)
    boards = render_checkerboards(lens, folder / "boards", n_images=10, seed=8)
    plane = render_checkerboards(lens, folder / "plane", n_images=1, seed=9, prefix="plane",
                                 poses=[lens.plane_pose((-0.14, 0.23))])
    return ObliqueTrial(folder / "trial.mkv", truth, boards.paths, plane.paths[0])
