"""Rendered trials of robots of two markers: the prismatic hopper
(:class:`pipeline.robot.PrismaticSpec`: a body block, marker B, and a foot plate, marker F,
joined by a telescopic tube) and the baton (:class:`pipeline.robot.BatonSpec`: a body block at
B on a rod turning about its foot F), from the hold at the charged stroke through the release,
the stance of the kind's model (:mod:`pipeline.model.pair`) and the take-off into the free
flight, as the rhombus's trials are (:mod:`.motion`, :mod:`.clips`).

A hopper may lean on a launch guide as the rhombus does (``lean_rad``): along its axis it moves
under ``g·cos(lean)``; across, the guide holds it until the take-off, after which that part of
gravity acts too, so the flight's CoM falls at g, straight down.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .. import G_MPS2, columns as col
from ..model.pair import PairModel, PairStance
from ..output import staged_files
from ..robot import BatonSpec, PrismaticSpec
from ..twomarker import pair_model
from . import cache
from .clips import FOURCC, Capture, _codec, _write_frames, render_outputs
from .motion import ACCELERATION, FLIGHT, HOLD, LaunchedMotion
from .raster import Camera, FrameRenderer, Scene, Sensor, default_camera

__all__ = ["PairMotion", "pair_motion", "render_hopper", "hopper_matrix", "HopperCase",
           "HOPPER_KINDS"]


@dataclass(frozen=True, eq=False)
class PairMotion(LaunchedMotion):
    """A two-marker robot's trial as joint positions at any instant (the interface of
    :class:`~pipeline.synthetic.motion.TrialMotion` the renderer draws from)."""

    spec: PrismaticSpec | BatonSpec
    model: PairModel
    charged_angle_rad: float          # the stroke's charged value (in its unit)
    release_time_s: float
    end_time_s: float
    stance: PairStance
    lean_rad: float = 0.0
    yaw_rate_radps: float = 0.0
    joints = ("B", "F")

    def _robot(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """In the robot's frame (x across its axis, y along it, the foot standing at 0): the
        stroke and its rate, F's and the CoM's positions and velocities, and the phase."""
        m, q0 = self.model, self.charged_angle_rad
        q, rate = np.full(t.shape, q0), np.zeros(t.shape)
        foot, foot_v = np.zeros(t.shape + (2,)), np.zeros(t.shape + (2,))
        phase = np.full(t.shape, HOLD, dtype=object)
        tau = t - self.release_time_s
        on = (tau >= 0) & (tau <= self.stance.end_s)
        if on.any():
            q[on], rate[on] = self.stance.solution(tau[on])
            phase[on] = ACCELERATION
        after = tau > self.stance.end_s
        if after.any() and self.took_off:
            to = self.stance.takeoff
            up = tau[after] - to.time_s
            q[after], rate[after] = m.flight(to.stroke, to.rate,
                                             self.end_time_s - self.takeoff_time_s + 1e-3)(up)
            fb = m.body_fraction
            c0 = fb * np.array(m.relative(to.stroke), float)
            v0 = np.array([to.com_vx_mps, to.com_vy_mps])
            com = c0[None, :] + v0[None, :] * up[:, None]
            com[:, 1] -= 0.5 * m.g * up**2
            vcom = np.repeat(v0[None, :], len(up), axis=0)
            vcom[:, 1] -= m.g * up
            foot[after] = com - fb * np.stack(m.relative(q[after]), axis=1)
            foot_v[after] = vcom - fb * np.stack(m.relative_rate(q[after], rate[after]), axis=1)
            phase[after] = FLIGHT
        elif after.any():
            q[after] = self.stance.solution(np.full(after.sum(), self.stance.end_s))[0]
            phase[after] = ACCELERATION
        rel = np.stack(m.relative(q), axis=1)
        rel_v = np.stack(m.relative_rate(q, rate), axis=1)
        fb = m.body_fraction
        return {"phase": phase, "stroke": q, "rate": rate, "foot": foot, "foot_v": foot_v,
                "body": foot + rel, "com": foot + fb * rel, "com_v": foot_v + fb * rel_v}

    def _drift(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not self.took_off or self.lean_rad == 0.0:
            return np.zeros_like(t), np.zeros_like(t)
        a = G_MPS2 * math.sin(self.lean_rad)
        tau = np.clip(t - self.takeoff_time_s, 0.0, None)
        return 0.5 * a * tau**2, a * tau

    def _world(self, xy: np.ndarray, across: np.ndarray) -> np.ndarray:
        return (xy + np.stack([across, np.zeros_like(across)], axis=1)) @ self.axes.T

    def state(self, t) -> dict[str, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, float))
        r = self._robot(t)
        st = self.spec.stroke
        return {"phase": r["phase"], st.column: r["stroke"], st.rate_column: r["rate"],
                col.FOOT_Y: r["foot"][:, 1], "foot_vy_mps": r["foot_v"][:, 1]}

    def joints_3d(self, t) -> np.ndarray:
        """World positions (m) of B and F at times ``t``, depth 0: ``(n, 2, 3)``."""
        t = np.atleast_1d(np.asarray(t, float))
        r = self._robot(t)
        across = self._drift(t)[0]
        out = np.stack([self._world(r["body"], across), self._world(r["foot"], across)],
                       axis=1)
        return np.concatenate([out, np.zeros((len(t), 2, 1))], axis=2)

    def com_world(self, t) -> dict[str, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, float))
        r = self._robot(t)
        across, across_v = self._drift(t)
        pos, vel = self._world(r["com"], across), self._world(r["com_v"], across_v)
        return {"x": pos[:, 0], "y": pos[:, 1], "vx": vel[:, 0], "vy": vel[:, 1]}


def pair_motion(spec: PrismaticSpec | BatonSpec, *, charged: float, release_time_s: float,
                end_time_s: float, lean_rad: float = 0.0, side: float = 1.0) -> PairMotion:
    """A two-marker robot's trial: held at the stroke ``charged``, released at
    ``release_time_s`` (a hopper leaning ``lean_rad``; a baton's rod towards ``side``)."""
    model = pair_model(spec.replace(lean_rad=lean_rad) if spec.kind == "prismatic" else spec,
                       side=side)
    stance = model.stance(charged, t_max_s=max(end_time_s - release_time_s, 1e-3))
    return PairMotion(spec, model, charged, release_time_s, end_time_s, stance, lean_rad)


def pair_truth(motion: PairMotion, *, n_frames: int, camera: Camera, sensor: Sensor,
               scene: Scene, seed: int, video: str) -> dict:
    """The per-trial truth of a two-marker robot's clip (JSON-ready; the stroke under its
    kind's name: ``spring_length_m``, ``rod_angle_deg``)."""
    fps = sensor.fps
    st = motion.spec.stroke
    key = f"{st.column[: -len(st.unit) - 1]}_{st.shown_unit}"
    out = {"video": video, "fps": fps, "container_fps": sensor.written_fps, "frames": n_frames,
           "width": camera.width_px, "height": camera.height_px, "seed": seed,
           "robot": motion.spec.name, "kind": motion.spec.kind,
           f"charged_{key}": st.shown(motion.charged_angle_rad),
           "stored_energy_J": motion.model.stored_energy_J(motion.charged_angle_rad),
           "release_time_s": motion.release_time_s,
           "release_frame": motion.release_time_s * fps, "took_off": motion.took_off,
           "lean_deg": math.degrees(motion.lean_rad),
           "camera": camera.as_dict(), "sensor": asdict(sensor), "scene": asdict(scene)}
    if motion.took_off:
        to = motion.stance.takeoff
        t_to = motion.takeoff_time_s
        com = motion.com_world([t_to])
        vx, vy = float(com["vx"][0]), float(com["vy"][0])
        energy = out["stored_energy_J"]
        out.update({
            "takeoff": {"time_s": t_to, "frame": t_to * fps, key: st.shown(to.stroke),
                        "com_vertical_velocity_mps": vy,
                        "com_horizontal_velocity_mps": vx, "com_speed_mps": math.hypot(vx, vy),
                        "launch_angle_deg": math.degrees(math.atan2(vy, vx)),
                        "com_height_m": float(com["y"][0]),
                        "classification": to.classification},
            "acceleration_time_s": to.time_s,
            "efficiency": 0.5 * motion.model.total_kg * vy * vy / energy,
            "jump_height_m": vy * vy / (2 * G_MPS2),
        })
    else:
        out["no_takeoff_reason"] = motion.stance.reason
    return out


def render_hopper(spec: PrismaticSpec | BatonSpec, path: str | Path, *,
                  camera: Camera | None = None, sensor: Sensor = Sensor(),
                  scene: Scene = Scene(), charged: float | None = None, hold_frames: int = 30,
                  release_phase: float = 0.37, flight_frames: int = 50, seed: int = 0,
                  codec: str = "auto", crf: int = 10, preset: str = "medium",
                  lean_deg: float = 0.0, side: float = 1.0) -> dict:
    """Render a two-marker robot's trial with ``<stem>.truth.csv``, ``.truth.json`` and
    ``.robot.toml`` beside (as :func:`~pipeline.synthetic.clips.render_trial` does the
    rhombus's): charged to the stroke ``charged`` (default: the spec's charged length or
    angle), released ``release_phase`` of a frame after frame ``hold_frames``, through
    ``flight_frames`` of flight; a hopper leaning ``lean_deg``, a baton's rod towards
    ``side``. Returns the truth summary."""
    path = Path(path)
    camera = camera or default_camera()
    default = spec.charged_length_m if spec.kind == "prismatic" else spec.charged_angle_rad
    charged = default if charged is None else charged
    if charged is None:
        raise ValueError(f"robot spec {spec.source}: give the charged stroke to render")
    suffix = path.suffix.lower()
    if suffix and suffix not in FOURCC:
        raise ValueError(f"{path}: unsupported video extension (use one of {sorted(FOURCC)})")
    fps = sensor.fps
    release = (hold_frames + release_phase) / fps
    probe = pair_motion(spec, charged=charged, release_time_s=0.0, end_time_s=1.0,
                        lean_rad=math.radians(lean_deg), side=side).stance
    accel = probe.takeoff.time_s if probe.took_off else 0.1
    n_frames = int(math.ceil((release + accel) * fps)) + flight_frames
    names = render_outputs(path)
    kept = cache.key("pair", spec, path.name, camera, sensor, scene, charged, hold_frames,
                     release_phase, n_frames, seed, codec, crf, preset, lean_deg, side)
    with staged_files(path.parent, names) as tmp:
        if not cache.fetch(kept, tmp):
            motion = pair_motion(spec, charged=charged, release_time_s=release,
                                 end_time_s=(n_frames + 1) / fps,
                                 lean_rad=math.radians(lean_deg), side=side)
            renderer = FrameRenderer(motion, camera, sensor=sensor, scene=scene, seed=seed)
            rows = [row for _, row in _write_frames(renderer, n_frames, tmp / path.name,
                                                    suffix, sensor, camera, codec, crf, preset,
                                                    Capture())]
            col.in_output_units(pd.DataFrame(rows)).to_csv(tmp / names[1], index=False)
            (tmp / names[3]).write_text(spec.to_toml())
            truth = pair_truth(motion, n_frames=n_frames, camera=camera, sensor=sensor,
                               scene=scene, seed=seed, video=path.name)
            truth["codec"] = _codec(suffix, codec) if suffix else "png"
            truth["robot_spec"] = names[3]
            (tmp / names[2]).write_text(json.dumps(truth, indent=2) + "\n")
            cache.store(kept, tmp, names)
        return json.loads((tmp / names[2]).read_text())


# ------------------------------------------------------------------------------------------
# a matrix of filmed hops
# ------------------------------------------------------------------------------------------
HOPPER_KINDS = ("plain", "dark markers", "foot-heavy", "damped", "leaning 5°",
                "leaning 15°", "500 fps, lossy", "backed markers, flicker", "baton, stiff",
                "baton, soft, damped")
"""What each hop of the matrix is made to show (the cases cycle through these): prismatic
hoppers, and batons (their rod charged low to one side)."""


@dataclass(frozen=True)
class HopperCase:
    """One filmed hop of the matrix: the hopper, its charge, the camera, sensor and scene."""

    name: str
    kind: str
    spec: PrismaticSpec | BatonSpec = field(repr=False)
    camera: Camera
    sensor: Sensor
    scene: Scene
    crf: int
    release_phase: float
    seed: int
    lean_deg: float = 0.0
    side: float = 1.0                 # a baton's rod charged towards +x (+1) or -x

    def render(self, folder: str | Path) -> tuple[Path, dict]:
        path = Path(folder) / f"{self.name}.mp4"
        truth = render_hopper(self.spec, path, camera=self.camera, sensor=self.sensor,
                              scene=self.scene, release_phase=self.release_phase,
                              seed=self.seed, crf=self.crf, preset="veryfast",
                              lean_deg=self.lean_deg, side=self.side)
        return path, truth


def hopper_matrix(count: int = len(HOPPER_KINDS), *, seed: int = 0) -> list[HopperCase]:
    """``count`` hops cycling through :data:`HOPPER_KINDS`, every other feature drawn from its
    range with ``np.random.default_rng(seed)``: a hopper's spring (300–1500 N/m, natural
    length 0.15–0.25 m, charged to 40–60 % of it), a baton's (rod 0.12–0.2 m, k_r/m_B g d
    3–6, soft 2–2.5, natural angle 80–110°, charged to 5–15° towards either side), the masses
    (body 0.1–0.3 kg, foot a tenth to a third of it; foot-heavy: as heavy as the body), the
    markers (8–16 px, light or dark, on backing discs or not), the lighting, noise and
    exposure, the release's phase."""
    rng = np.random.default_rng(seed)
    return [_hopper_case(k, HOPPER_KINDS[k % len(HOPPER_KINDS)], rng) for k in range(count)]


def _hopper_case(k: int, kind: str, rng: np.random.Generator) -> HopperCase:
    u = rng.uniform
    d = u(0.15, 0.25)
    body = u(0.1, 0.3)
    foot = body * (u(0.8, 1.2) if kind == "foot-heavy" else u(0.1, 0.33))
    stiffness = u(300.0, 1500.0)
    damping = u(0.3, 1.0) if kind == "damped" else 0.0
    side = 1.0
    if kind.startswith("baton"):
        d = u(0.12, 0.2)
        ratio = u(2.0, 2.5) if "soft" in kind else u(3.0, 6.0)
        torsion = ratio * body * G_MPS2 * d
        side = 1.0 if u() < 0.5 else -1.0
        spec = BatonSpec(name=f"baton {k}", rod_length_m=round(d, 4),
                         stiffness_Nm_per_rad=round(torsion, 4),
                         natural_angle_rad=math.radians(round(u(80.0, 110.0), 1)),
                         body_kg=round(body, 4), foot_kg=round(foot, 4),
                         damping_Nms_per_rad=round(u(0.002, 0.005) * torsion, 5)
                         if "damped" in kind else 0.0,
                         charged_angle_rad=math.radians(round(u(5.0, 15.0), 1)))
    else:
        spec = PrismaticSpec(name=f"hopper {k}", natural_length_m=round(d, 4),
                             stiffness_N_per_m=round(stiffness, 1), body_kg=round(body, 4),
                             foot_kg=round(foot, 4), damping_Ns_per_m=round(damping, 3),
                             charged_length_m=round(d * u(0.4, 0.6), 4))
    fps = 500.0 if kind.startswith("500 fps") else 1000.0
    height = 480
    # the robot's natural length a third of the frame: room for the push and early flight
    scale = height / 3.0 / d
    camera = default_camera(640, height, scale_px_per_m=scale)
    sensor = Sensor(fps=fps, exposure_s=u(0.1e-3, 0.5e-3), noise_sigma=u(1.0, 3.0))
    light = kind != "dark markers"
    scene = Scene(marker_diameter_px=u(8.0, 16.0), light_markers=light,
                  backing_ratio=u(1.6, 2.2) if kind.startswith("backed") else
                  (2.0 if u() < 0.5 else 0.0),
                  uneven_lighting=u(0.0, 0.4), texture_seed=int(rng.integers(1000)),
                  flicker_amplitude=0.1 if "flicker" in kind else 0.0)
    lean = {"leaning 5°": 5.0, "leaning 15°": -15.0}.get(kind, 0.0)
    return HopperCase(name=f"h{k:02d}", kind=kind, spec=spec, camera=camera, sensor=sensor,
                      scene=scene, crf=int(u(18, 24)) if "lossy" in kind else 10,
                      release_phase=float(u(0.0, 1.0)), seed=1000 + k, lean_deg=lean,
                      side=side)
