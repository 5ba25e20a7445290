"""A whole trial rendered into a file (a video, or a folder of frames) with its exact truth.

Truth per frame (``<stem>.truth.csv``): ``frame, t_s, phase, knee_angle_deg, knee_rate_degps,
yaw_deg`` (the robot's turn out of the camera's plane), ``foot_y_m`` (along the robot's axis),
``com_x_m, com_y_m, com_vx_mps, com_vy_mps`` and for each joint J in B, A, D, F: ``J_x_m,
J_y_m`` (world, in the camera's plane), ``J_x_px, J_y_px`` (recorded image, at mid-exposure),
``J_x_px_exp, J_y_px_exp`` (recorded image, averaged over the exposure as rendered),
``J_x_ideal_px, J_y_ideal_px`` (undistorted image).
Per trial (``<stem>.truth.json``): release, take-off, stored energy, efficiency, the camera, the
sensor and the scene; the robot spec used is written as ``<stem>.robot.toml``. A faulty capture
chain (frames dropped or written twice, honest or even timestamps) is a :class:`Capture`."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
import pandas as pd

from .. import G_MPS2, columns as col
from ..frames.video import available_backends
from ..frames.writer import PyAVWriter
from ..model.linkage import simulate
from ..output import staged_files
from ..pinhole import Camera
from ..robot import RobotSpec

from . import cache
from .motion import TrialMotion, trial_motion
from .raster import FrameRenderer, Scene, Sensor, default_camera

__all__ = ["Capture", "render_trial", "render_outputs", "truth_summary", "FOURCC"]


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


# ------------------------------------------------------------------------------------------
# whole trials on disk
# ------------------------------------------------------------------------------------------
FOURCC = {".mp4": "mp4v", ".avi": "MJPG", ".mkv": "FFV1", ".mov": "mp4v"}


def truth_summary(motion: TrialMotion, *, n_frames: int, camera: Camera, sensor: Sensor,
                  scene: Scene, seed: int, video: str,
                  capture_times_s: np.ndarray | None = None) -> dict:
    """The per-trial truth (JSON-ready). Frames of events are places in the clip: where the
    frames were captured at ``capture_times_s`` (an uneven clock), between the two frames
    captured either side."""
    fps = sensor.fps

    def frame_at(t: float) -> float:
        if capture_times_s is None:
            return t * fps
        return float(np.interp(t, capture_times_s, np.arange(len(capture_times_s))))

    out = {
        "video": video, "fps": fps, "container_fps": sensor.written_fps, "frames": n_frames,
        "width": camera.width_px, "height": camera.height_px, "seed": seed,
        "robot": motion.spec.name,
        "charged_knee_angle_deg": math.degrees(motion.charged_angle_rad),
        "stored_energy_J": motion.stance.stored_energy_J,
        "release_time_s": motion.release_time_s, "release_frame": frame_at(motion.release_time_s),
        "took_off": motion.took_off,
        "camera": camera.as_dict(), "sensor": asdict(sensor), "scene": asdict(scene),
    }
    out["lean_deg"] = math.degrees(motion.lean_rad)
    out["yaw_rate_degps"] = math.degrees(motion.yaw_rate_radps)
    if motion.took_off:
        to = motion.stance.takeoff
        t_to = motion.takeoff_time_s
        com = motion.com_world([t_to])
        vx, vy = float(com["vx"][0]), float(com["vy"][0])
        lift = math.cos(motion.lean_rad) ** 2      # the vertical part of the CoM's energy
        out.update({
            "takeoff": {"time_s": t_to, "frame": frame_at(t_to),
                        "knee_angle_deg": to.knee_angle_deg,
                        "knee_rate_degps": math.degrees(to.knee_rate_radps),
                        "com_vertical_velocity_mps": vy, "com_horizontal_velocity_mps": vx,
                        "com_speed_mps": math.hypot(vx, vy),
                        "launch_angle_deg": math.degrees(math.atan2(vy, vx)),
                        "com_height_m": float(com["y"][0]), "classification": to.classification},
            "acceleration_time_s": to.time_s,
            "efficiency": to.efficiency * lift, "jump_height_m": vy * vy / (2 * G_MPS2),
            "normalised_jump_height": vy * vy / (2 * G_MPS2) / to.characteristic_length_m,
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
                 crf: int = 10, preset: str = "medium", capture: Capture = Capture(),
                 lean_deg: float = 0.0, yaw_rate_degps: float = 0.0,
                 drag_shortfall: float = 0.0) -> dict:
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
    The robot leans ``lean_deg`` from the vertical, + towards +x, on a guide that holds it in
    line until the take-off, and turns about its axis out of the camera's plane at
    ``yaw_rate_degps`` from the release (:mod:`pipeline.synthetic.motion`). ``drag_shortfall``
    > 0: its CoM flies with the quadratic air drag that leaves the apex that fraction short
    of v²/2g (:func:`pipeline.synthetic.flight.with_drag`: the high-speed view of a flight
    camera's jump). Returns the truth summary (as ``<stem>.truth.json`` reads). With
    ``TAKEOFF_RENDER_CACHE`` set, a trial rendered before is copied from that folder
    (:mod:`pipeline.synthetic.cache`).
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
    names = render_outputs(path)
    kept = cache.key(spec, path.name, camera, sensor, scene, charged_angle_rad, hold_frames,
                     release_phase, n_frames, seed, codec, crf, preset, capture,
                     *([lean_deg] if lean_deg else []),
                     *([("yaw", yaw_rate_degps)] if yaw_rate_degps else []),
                     *([("drag", drag_shortfall)] if drag_shortfall else []))
    with staged_files(path.parent, names) as tmp:
        if not cache.fetch(kept, tmp):
            _render(spec, tmp / path.name, camera=camera, sensor=sensor, scene=scene,
                    charged_angle_rad=charged_angle_rad, release_s=release,
                    n_frames=n_frames, seed=seed, codec=codec, crf=crf, preset=preset,
                    capture=capture, lean_rad=math.radians(lean_deg),
                    yaw_rate_radps=math.radians(yaw_rate_degps),
                    drag_shortfall=drag_shortfall)
            cache.store(kept, tmp, names)
        return json.loads((tmp / names[2]).read_text())


def _render(spec: RobotSpec, path: Path, *, camera: Camera, sensor: Sensor, scene: Scene,
            charged_angle_rad: float, release_s: float, n_frames: int, seed: int, codec: str,
            crf: int, preset: str, capture: Capture, lean_rad: float = 0.0,
            yaw_rate_radps: float = 0.0, drag_shortfall: float = 0.0) -> None:
    """:func:`render_trial`'s files, written into ``path``'s folder."""
    suffix = path.suffix.lower()
    motion = trial_motion(spec, charged_angle_rad=charged_angle_rad, release_time_s=release_s,
                          end_time_s=(n_frames + 1) / sensor.fps, lean_rad=lean_rad,
                          yaw_rate_radps=yaw_rate_radps)
    if drag_shortfall:
        from .flight import with_drag

        motion = with_drag(motion, drag_shortfall)
    renderer = FrameRenderer(motion, camera, sensor=sensor, scene=scene, seed=seed)
    stem, tmp = path.stem, path.parent
    rows = [row for _, row in _write_frames(renderer, n_frames, tmp / path.name, suffix,
                                            sensor, camera, codec, crf, preset, capture)]
    col.in_output_units(pd.DataFrame(rows)).to_csv(tmp / f"{stem}.truth.csv", index=False)
    (tmp / f"{stem}.robot.toml").write_text(spec.to_toml())
    summary = truth_summary(motion, n_frames=n_frames, camera=camera, sensor=sensor,
                            scene=scene, seed=seed, video=path.name,
                            capture_times_s=None if sensor.jitter_s <= 0 else
                            np.array([renderer.frame_time(i) for i in range(n_frames)]))
    summary["codec"] = _codec(suffix, codec) if suffix else \
        ("tiff" if sensor.bit_depth > 8 else "png")
    summary["robot_spec"] = f"{stem}.robot.toml"
    if not capture.faithful:
        summary["frames"] = len(rows)
        summary["capture"] = {"camera_frames": n_frames,
                              "sequence": list(capture.frames(n_frames)),
                              "timestamps": capture.timestamps}
    (tmp / f"{stem}.truth.json").write_text(json.dumps(summary, indent=2) + "\n")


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

    stamped = (capture.timestamps == "capture" and not capture.faithful) or sensor.jitter_s > 0
    if not suffix:
        if sensor.jitter_s > 0:
            raise ValueError(f"{target}: a folder of frames has no timestamps: render a capture "
                             "clock's jitter to a video file")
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
        raise ValueError(f"{target}: capture timestamps with gaps or jitter are written "
                         "through PyAV (H.264 in .mp4/.mov, FFV1 in .mkv)")
    size = (sensor.written_fps, camera.width_px, camera.height_px, sensor.colour)
    if sensor.bit_depth > 8:
        writer = PyAVWriter.deep_ffv1(target, sensor.written_fps, camera.width_px,
                                       camera.height_px, sensor.bit_depth)
    elif codec == "x264":
        writer = PyAVWriter.h264(target, *size, crf, preset)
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
