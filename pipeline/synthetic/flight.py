"""The flight seen by a second, wide camera: the trial's motion with air drag, through a fisheye.

The robot's motion relative to its CoM is the model's (:mod:`pipeline.model.flight`: in free fall
the linkage's own motion does not depend on gravity); its CoM flies from the take-off under
gravity and quadratic air drag, ``r̈ = g − k|ṙ|ṙ``, the drag taken as a force in proportion to
each part's mass (it turns nothing). ``k`` (1/m) is chosen so that the CoM's apex falls a given
fraction short of ``v²/2g`` (:func:`drag_for_shortfall`). The robot may also tumble: turn about
its CoM at a steady rate from the take-off (kinematic: the turn's energy is left out).

A flight camera (:func:`flight_camera`) is an action camera's: 1280×720, a fisheye lens of about
130° across, square to the robot's plane, its axis about half-way up the flight, the robot
100–160 px tall. :func:`render_flight` writes the clip with ``<stem>.truth.csv`` (per frame, as
:mod:`pipeline.synthetic.clips`) and ``<stem>.truth.json`` (the flight's truth: take-off, the
apex of B's ground clearance and of the CoM, the drag)."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .. import G_MPS2, columns as col
from ..output import staged_files
from ..pinhole import Camera
from ..robot import RobotSpec
from .clips import FOURCC, _codec, _write_frames
from .motion import TrialMotion, trial_motion
from .raster import FrameRenderer, Scene, Sensor

__all__ = ["FlightMotion", "flight_camera", "drag_for_shortfall", "with_drag", "render_flight",
           "flight_matrix", "FlightCase", "FLIGHT_LENS"]

FLIGHT_LENS = (0.03, -0.01, 0.004, -0.001)
"""The flight camera's fisheye k1–k4 (``cv2.fisheye``): an action camera's wide lens."""


def drag_for_shortfall(speed_mps: float, shortfall: float) -> float:
    """The drag ``k`` (1/m) by which a CoM launched straight up at ``speed_mps`` rises
    ``shortfall`` (a fraction) less than ``v²/2g``: its apex is ``ln(1 + k v²/g) / 2k``."""
    if shortfall <= 0:
        return 0.0
    if not 0 < shortfall < 0.5:
        raise ValueError(f"a drag shortfall of {shortfall} is not rendered (0 to 0.5)")
    x = brentq(lambda x: math.log1p(x) / x - (1.0 - shortfall), 1e-9, 1e3)
    return x * G_MPS2 / speed_mps ** 2


@dataclass(frozen=True, eq=False)
class FlightMotion(TrialMotion):
    """A :class:`TrialMotion` whose CoM flies with quadratic drag ``drag_per_m`` and which
    tumbles at ``tumble_radps`` (+: anticlockwise as seen) from the take-off."""

    drag_per_m: float = 0.0
    tumble_radps: float = 0.0

    def __post_init__(self) -> None:
        if not self.took_off:
            raise ValueError("a flight needs a robot that takes off")
        object.__setattr__(self, "_dragged", None)       # (the drag-free motion, first)
        t0 = self.takeoff_time_s
        c = self.com_world([t0])
        r0 = np.array([c["x"][0], c["y"][0], c["vx"][0], c["vy"][0]])
        k = self.drag_per_m

        def rhs(_t, s):
            v = math.hypot(s[2], s[3])
            return [s[2], s[3], -k * v * s[2], -G_MPS2 - k * v * s[3]]

        sol = solve_ivp(rhs, (t0, max(self.end_time_s, t0 + 1e-3)), r0, method="DOP853",
                        rtol=1e-11, atol=1e-12, dense_output=True)
        object.__setattr__(self, "_launch", r0)
        object.__setattr__(self, "_dragged", sol.sol)

    def _offset(self, t: np.ndarray) -> np.ndarray:
        """The dragged CoM less the drag-free one, ``(n, 4)``: x, y, vx, vy."""
        if self._dragged is None:
            return np.zeros((len(t), 4))
        t0 = self.takeoff_time_s
        tau = np.clip(t - t0, 0.0, None)
        x0, y0, vx, vy = self._launch
        free = np.stack([x0 + vx * tau, y0 + vy * tau - 0.5 * G_MPS2 * tau ** 2,
                         np.full_like(tau, vx), vy - G_MPS2 * tau], axis=1)
        dragged = self._dragged(np.maximum(t, t0)).T
        return np.where((t > t0)[:, None], dragged - free, 0.0)

    def tumble(self, t) -> np.ndarray:
        """The robot's turn about its CoM (rad) at times ``t``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return self.tumble_radps * np.clip(t - self.takeoff_time_s, 0.0, None)

    def state(self, t) -> dict[str, np.ndarray]:
        """As :meth:`TrialMotion.state`, the foot's height and rate with the drag's part."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        st = super().state(t)
        d = self._offset(t)
        st[col.FOOT_Y] = st[col.FOOT_Y] + d[:, 1]
        st["foot_vy_mps"] = st["foot_vy_mps"] + d[:, 3]
        return st

    def joints_3d(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = super().joints_3d(t)            # (the drag's rise and fall through the state)
        c = super().com_world(t)
        centre = np.stack([c["x"], c["y"]], axis=1)[:, None, :]
        a = self.tumble(t)
        cos, sin = np.cos(a)[:, None], np.sin(a)[:, None]
        rel = out[..., :2] - centre
        turned = np.stack([cos * rel[..., 0] - sin * rel[..., 1],
                           sin * rel[..., 0] + cos * rel[..., 1]], axis=-1)
        out[..., :2] = centre + turned
        out[..., 0] += self._offset(t)[:, None, 0]
        return out

    def com_world(self, t) -> dict[str, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        c = super().com_world(t)
        d = self._offset(t)
        return {**c, "x": c["x"] + d[:, 0], "vx": c["vx"] + d[:, 2]}


def with_drag(motion: TrialMotion, shortfall: float, *, tumble_degps: float = 0.0
              ) -> FlightMotion:
    """``motion`` (which takes off) with its CoM flying under the drag that leaves its apex
    ``shortfall`` (a fraction) short of ``v²/2g`` for its take-off velocity straight up, and
    tumbling at ``tumble_degps``."""
    vy = float(motion.com_world([motion.takeoff_time_s])["vy"][0])
    return FlightMotion(**{f: getattr(motion, f) for f in motion.__dataclass_fields__},
                        drag_per_m=drag_for_shortfall(vy, shortfall),
                        tumble_radps=math.radians(tumble_degps))


def flight_camera(width_px: int = 1280, height_px: int = 720, *, robot_px: float = 130.0,
                  robot_m: float = 0.3, axis_height_m: float = 0.5,
                  lens: tuple[float, float, float, float] = FLIGHT_LENS) -> Camera:
    """A wide flight camera (:data:`FLIGHT_LENS`, focal length 0.44 of the width: about 130°
    across) square to the robot's plane, its axis ``axis_height_m`` above the ground over the
    foot; the robot's ``robot_m`` (B to F) spans ``robot_px`` at the image's centre."""
    focal = 0.4375 * width_px
    scale = robot_px / robot_m
    cx, cy = (width_px - 1) / 2.0, (height_px - 1) / 2.0
    return Camera(width_px, height_px, scale, (cx, cy + scale * axis_height_m),
                  focal_px=focal, fisheye=tuple(lens))


def flight_truth(motion: FlightMotion, *, step_s: float = 1e-5) -> dict:
    """The flight's exact figures: take-off, the apex of B's height above the ground and of
    the CoM (each the greatest on a ``step_s`` grid, refined by a parabola), the drag."""
    t0 = motion.takeoff_time_s
    t = np.arange(t0, motion.end_time_s, step_s)
    b = motion.joints_3d(t)[:, 0, 1]
    com = motion.com_world(t)

    def apex(y):
        i = int(np.clip(np.argmax(y), 1, len(y) - 2))
        a, m, c = y[i - 1], y[i], y[i + 1]
        shift = 0.5 * (a - c) / (a - 2 * m + c)
        return float(t[i] + shift * step_s), float(m - 0.25 * (a - c) * shift)

    tb, hb = apex(b)
    tc, hc = apex(com["y"])
    if tb >= motion.end_time_s - 2 * step_s or tc >= motion.end_time_s - 2 * step_s:
        raise ValueError("the clip ends before the apex: render more frames")
    launch = motion.com_world([t0])
    vy = float(launch["vy"][0])
    predicted = vy * vy / (2 * G_MPS2)
    gain = hc - float(launch["y"][0])
    return {"takeoff_time_s": t0, "top_apex_clearance_m": hb, "top_apex_time_s": tb - t0,
            "com_apex_height_m": hc, "com_apex_time_s": tc - t0, "com_apex_gain_m": gain,
            "com_takeoff_height_m": float(launch["y"][0]),
            "com_takeoff_vertical_velocity_mps": vy, "predicted_com_apex_gain_m": predicted,
            "apex_gain_shortfall_m": predicted - gain, "gravity_mps2": G_MPS2,
            "drag_per_m": motion.drag_per_m,
            "rotation_rate_degps": math.degrees(motion.tumble_radps)}


def render_flight(spec: RobotSpec, path: str | Path, *, camera: Camera | None = None,
                  sensor: Sensor = Sensor(fps=120.0, exposure_s=1 / 480),
                  scene: Scene = Scene(marker_diameter_px=9.0, backing_ratio=1.8),
                  charged_angle_rad: float = math.radians(50.0), shortfall: float = 0.02,
                  tumble_degps: float = 0.0, hold_frames: int = 12, release_phase: float = 0.4,
                  after_apex_s: float = 0.15, seed: int = 0, codec: str = "auto",
                  crf: int = 14, preset: str = "medium") -> dict:
    """Render a flight clip: the standing robot, its release ``release_phase`` of a frame after
    frame ``hold_frames``, the stance and the flight with drag to ``after_apex_s`` past the
    apex, seen by ``camera`` (:func:`flight_camera`). Writes ``path`` (a video file) with
    ``<stem>.truth.csv``, ``<stem>.truth.json`` and ``<stem>.robot.toml`` beside; returns the
    truth summary."""
    path = Path(path)
    camera = camera or flight_camera()
    suffix = path.suffix.lower()
    if suffix not in FOURCC:
        raise ValueError(f"{path}: a flight clip is a video file ({', '.join(sorted(FOURCC))})")
    release = (hold_frames + release_phase) / sensor.fps
    probe = trial_motion(spec, charged_angle_rad=charged_angle_rad, release_time_s=release,
                         end_time_s=release + 0.5)
    if not probe.took_off:
        raise ValueError(f"robot spec {spec.source}: the robot does not take off when charged "
                         f"to {math.degrees(charged_angle_rad):.1f}°")
    vy = float(probe.com_world([probe.takeoff_time_s])["vy"][0])
    end = probe.takeoff_time_s + vy / G_MPS2 + after_apex_s
    n_frames = int(math.ceil(end * sensor.fps))
    motion = with_drag(trial_motion(spec, charged_angle_rad=charged_angle_rad,
                                    release_time_s=release,
                                    end_time_s=(n_frames + 1) / sensor.fps),
                       shortfall, tumble_degps=tumble_degps)
    names = [path.name, f"{path.stem}.truth.csv", f"{path.stem}.truth.json",
             f"{path.stem}.robot.toml"]
    with staged_files(path.parent, names) as tmp:
        renderer = FrameRenderer(motion, camera, sensor=sensor, scene=scene, seed=seed)
        rows = [row for _, row in _write_frames(renderer, n_frames, tmp / path.name, suffix,
                                                sensor, camera, codec, crf, preset)]
        col.in_output_units(pd.DataFrame(rows)).to_csv(tmp / names[1], index=False)
        (tmp / names[3]).write_text(spec.to_toml())
        truth = {"video": path.name, "fps": sensor.fps, "frames": n_frames,
                 "width": camera.width_px, "height": camera.height_px, "seed": seed,
                 "robot": spec.name, "robot_spec": names[3],
                 "charged_knee_angle_deg": math.degrees(charged_angle_rad),
                 "release_time_s": release, "codec": _codec(suffix, codec),
                 "flight": flight_truth(motion), "camera": camera.as_dict(),
                 "sensor": asdict(sensor), "scene": asdict(scene)}
        (tmp / names[2]).write_text(json.dumps(truth, indent=2) + "\n")
    return truth


@dataclass(frozen=True)
class FlightCase:
    """One rendered flight of :func:`flight_matrix`: its look, and how it is rendered."""

    name: str
    charged_deg: float
    shortfall: float
    tumble_degps: float
    sensor: Sensor
    scene: Scene
    camera: Camera
    seed: int

    def render(self, folder: str | Path) -> tuple[Path, dict]:
        from ..robot import load_robot

        path = Path(folder) / f"{self.name}.mp4"
        truth = render_flight(load_robot(), path, camera=self.camera, sensor=self.sensor,
                              scene=self.scene, charged_angle_rad=math.radians(self.charged_deg),
                              shortfall=self.shortfall, tumble_degps=self.tumble_degps,
                              seed=self.seed)
        return path, truth


def flight_matrix(count: int = 8, *, seed: int = 0) -> list[FlightCase]:
    """``count`` flights of the demonstrator through the flight camera's fisheye, each look
    drawn with ``np.random.default_rng(seed)``: 120 or 240 fps (alternately), exposure
    1/480–1/240 s, markers 6–12 px light on dark backings or dark on light, the robot
    100–160 px tall, the camera's axis 0.4–0.6 m up, charged to 40–65°, the CoM's apex 1–3 %
    short of v²/2g, every third robot tumbling at 50–250°/s either way, the wall's texture,
    its lighting and the sensor's noise."""
    rng = np.random.default_rng(seed)
    u = rng.uniform
    cases = []
    for k in range(count):
        fps = 120.0 if k % 2 == 0 else 240.0
        light = bool(u() < 0.7)
        scene = Scene(marker_diameter_px=round(u(6.0, 12.0), 1),
                      backing_ratio=round(u(1.6, 2.0), 2) if light else 0.0,
                      light_markers=light, link_level=-0.385 if light else 0.35,
                      uneven_lighting=round(u(0.1, 0.4), 2), texture_seed=int(rng.integers(100)))
        sensor = Sensor(fps=fps, exposure_s=round(1.0 / u(240.0, 480.0), 6),
                        noise_sigma=round(u(1.0, 3.0), 2))
        camera = flight_camera(robot_px=round(u(100.0, 160.0)), axis_height_m=round(u(0.4, 0.6),
                                                                                   2))
        tumble = round(u(50.0, 250.0) * (1 if u() < 0.5 else -1)) if k % 3 == 2 else 0.0
        cases.append(FlightCase(f"flight{seed}_{k}", round(u(40.0, 65.0), 1),
                                round(u(0.01, 0.03), 4), tumble, sensor, scene, camera,
                                seed=1000 * seed + k))
    return cases
