"""The shipped sample videos: how each is rendered (seeded, deterministic).

    python -m pipeline.synthetic.samples [OUT_DIR]       (default: sample_videos/)

writes ``demonstrator.mp4``, ``payload.mp4``, ``distorted.mp4``, ``hopper.mp4`` (a
prismatic hopper, :func:`hopper_robot`) and ``baton.mp4`` (:func:`baton_robot`) (H.264 at CRF
10, tuned for grain, through PyAV; 400×480; the hopper's and the baton's at CRF 16, 288×400 and
400×360) with their truth files, and
the distorted-lens clip's checkerboards in ``distorted_checkerboards/``; and one jump filmed by
both cameras (:func:`make_jump`): ``jump.mp4`` (1000 fps, 320×400, CRF 16) and
``jump_flight.mp4`` (the flight camera's: 120 fps, 1280×720 through a fisheye, CRF 20), the
CoM's apex 2 % short of v²/2g by air drag, with ``flight_camera.toml``, the flight camera
calibrated by :func:`pipeline.calibrate.calibrate_camera` from 20 rendered checkerboards
and a photo of one lying in the robot's plane (rendered, used, and not kept).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

from ..output import staged_files
from ..robot import BatonSpec, Payload, PrismaticSpec, RobotSpec, load_robot
from .boards import render_checkerboards
from .clips import render_trial
from .raster import Scene, Sensor, default_camera

__all__ = ["SAMPLES", "Sample", "make_sample", "make_jump", "payload_robot", "hopper_robot",
           "baton_robot"]


def payload_robot() -> RobotSpec:
    """The demonstrator carrying 200 g: 150 g on the body, 50 g on the foot."""
    return load_robot().replace(name="demonstrator with 200 g payload (150 g body, 50 g foot)",
                                payload_kg=Payload(body=0.150, foot=0.050), source="<payload>")


def hopper_robot() -> PrismaticSpec:
    """A prismatic hopper: a 200 g body on a 600 N/m spring of natural length 0.2 m over a
    50 g foot, latched at 0.1 m (``calibration/prismatic_hopper.toml``)."""
    return PrismaticSpec(name="prismatic hopper", natural_length_m=0.2, stiffness_N_per_m=600.0,
                         body_kg=0.2, foot_kg=0.05, charged_length_m=0.1, source="<hopper>")


def baton_robot() -> BatonSpec:
    """A baton: a 200 g body on a 0.15 m rod over a 30 g foot, a 1.2 N m/rad torsion spring of
    natural angle 95° from the ground, latched at 8° (``calibration/baton.toml``)."""
    return BatonSpec(name="baton", rod_length_m=0.15, stiffness_Nm_per_rad=1.2,
                     natural_angle_rad=math.radians(95.0), body_kg=0.2, foot_kg=0.03,
                     charged_angle_rad=math.radians(8.0), source="<baton>")


@dataclass(frozen=True)
class Sample:
    name: str
    robot: str                      # "demonstrator" or "payload"
    camera: dict = field(default_factory=dict)
    sensor: Sensor = Sensor(exposure_s=1e-3)
    scene: Scene = Scene()
    checkerboards: int = 0
    seed: int = 0
    charged_angle_deg: float = 25.0
    release_phase: float = 0.37
    hold_frames: int = 20
    flight_frames: int = 45

    def spec(self) -> RobotSpec | PrismaticSpec:
        return {"payload": payload_robot, "hopper": hopper_robot,
                "baton": baton_robot}.get(self.robot, load_robot)()


SAMPLES = {
    s.name: s for s in (
        Sample("demonstrator", "demonstrator", seed=1),
        Sample("payload", "payload", seed=2, release_phase=0.81,
               sensor=Sensor(exposure_s=1e-3, container_fps=30.0, colour=True),
               scene=Scene(light_markers=False, reflection_spot=True, timestamp=True)),
        Sample("distorted", "demonstrator", seed=3, release_phase=0.05,
               camera={"k1": -0.15, "roll_deg": 3.0}, checkerboards=12),
        Sample("hopper", "hopper", seed=4, release_phase=0.62, flight_frames=25,
               sensor=Sensor(exposure_s=0.3e-3)),
        Sample("baton", "baton", seed=5, release_phase=0.29, flight_frames=20,
               sensor=Sensor(exposure_s=0.3e-3), camera={"side": -1.0}),
    )
}


def make_sample(sample: Sample, out_dir: str | Path) -> dict:
    """Render one sample into ``out_dir``; returns its truth summary."""
    out_dir = Path(out_dir)
    if sample.robot in ("hopper", "baton"):
        from .hopper import render_hopper

        # smaller frames and CRF 16 (the shipped clips stay within 20 MB together)
        side = sample.camera.get("side", 1.0)      # a baton's rod charged to the left
        size = (288, 400) if sample.robot == "hopper" else (400, 360)
        camera = default_camera(*size, scale_px_per_m=600.0 if sample.robot == "hopper"
                                else 800.0, focal_px=800.0)
        return render_hopper(sample.spec(), out_dir / f"{sample.name}.mp4", camera=camera,
                             sensor=sample.sensor, scene=sample.scene,
                             hold_frames=sample.hold_frames, flight_frames=sample.flight_frames,
                             release_phase=sample.release_phase, seed=sample.seed,
                             codec="x264", crf=16, preset="slow", side=side)
    camera = default_camera(400, 480, scale_px_per_m=450.0, focal_px=800.0, **sample.camera)
    truth = render_trial(sample.spec(), out_dir / f"{sample.name}.mp4", camera=camera,
                         sensor=sample.sensor, scene=sample.scene,
                         charged_angle_rad=math.radians(sample.charged_angle_deg),
                         hold_frames=sample.hold_frames, flight_frames=sample.flight_frames,
                         release_phase=sample.release_phase, seed=sample.seed,
                         codec="x264", crf=10, preset="slow")
    if sample.checkerboards:
        render_checkerboards(camera, out_dir / f"{sample.name}_checkerboards",
                             n_images=sample.checkerboards, seed=sample.seed, noise_sigma=1.0)
    return truth


JUMP_CHARGED_DEG = 50.0
JUMP_SHORTFALL = 0.02


def make_jump(out_dir: str | Path) -> tuple[dict, dict]:
    """The jump filmed by both cameras (module notes) into ``out_dir``; returns the two
    truth summaries (the high-speed clip's, the flight clip's)."""
    import tempfile

    from ..calibrate import calibrate_camera, plane_pose
    from .flight import flight_camera, render_flight

    out_dir = Path(out_dir)
    spec, charged = load_robot(), math.radians(JUMP_CHARGED_DEG)
    high = render_trial(spec, out_dir / "jump.mp4", charged_angle_rad=charged,
                        camera=default_camera(320, 400, scale_px_per_m=360.0, focal_px=640.0),
                        sensor=Sensor(fps=1000.0, exposure_s=3e-4), hold_frames=20,
                        flight_frames=40, release_phase=0.44, drag_shortfall=JUMP_SHORTFALL,
                        seed=6, codec="x264", crf=16, preset="slow")
    flight = render_flight(spec, out_dir / "jump_flight.mp4", charged_angle_rad=charged,
                           shortfall=JUMP_SHORTFALL, seed=7, codec="x264", crf=20,
                           preset="slow")
    lens = flight_camera()
    with tempfile.TemporaryDirectory() as tmp:
        boards = render_checkerboards(lens, Path(tmp) / "boards", n_images=20, square_m=0.03,
                                      seed=1)
        plane = render_checkerboards(lens, Path(tmp) / "plane", prefix="plane", square_m=0.06,
                                     poses=[lens.plane_pose((-0.3, 0.75))])
        camera, _ = calibrate_camera(boards.paths, pattern=(9, 6), square_m=0.03,
                                     lens="fisheye")
        camera = plane_pose(camera, plane.paths[0], kind="checkerboard", pattern=(9, 6),
                            square_m=0.06)
    with staged_files(out_dir, ["flight_camera.toml"]) as tmp:
        (tmp / "flight_camera.toml").write_text(camera.to_toml())
    return high, flight


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path("sample_videos")
    for sample in SAMPLES.values():
        truth = make_sample(sample, out)
        print(f"{sample.name}: {truth['frames']} frames, take-off at frame "
              f"{truth['takeoff']['frame']:.2f}")
    high, flight = make_jump(out)
    print(f"jump: {high['frames']} frames, take-off at frame {high['takeoff']['frame']:.2f}; "
          f"its flight: {flight['frames']} frames, B's apex "
          f"{flight['flight']['top_apex_clearance_m']:.4f} m")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
