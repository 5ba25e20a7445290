import math

import pytest

from pipeline.robot import load_robot


@pytest.fixture(scope="session")
def demonstrator():
    return load_robot()


@pytest.fixture(scope="session")
def charged_angle():
    return math.radians(25.0)


from pathlib import Path  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[1] / "sample_videos"


@pytest.fixture(scope="session")
def samples():
    return SAMPLES


import math as _math  # noqa: E402

import numpy as _np  # noqa: E402


def measure_trial(source, spec, *, camera=None):
    """track → calibrate → measure → fit → the take-off again, as the analysis does:
    ``(tracks, pipeline.analysis.Measured)``."""
    from pipeline.analysis import measure_tracks
    from pipeline.tracking import track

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
        from pathlib import Path

        from pipeline.frames.video import VideoSource

        frames, cam, fps = self.frames, self.camera, self.fps

        class Source(VideoSource):
            backend = "noisy"

            def __init__(self):
                super().__init__(Path(f"<rendered, noise seed {seed}>"), None)
                self.width, self.height = cam.width_px, cam.height_px
                self.container_fps, self.claimed_frames = fps, len(frames)

            def _decode(self):
                rng = _np.random.default_rng(seed)
                for f in frames:
                    yield _np.clip(f + _np.rint(rng.normal(0, sigma, f.shape)), 0,
                                   255).astype(_np.uint8)

        return Source()


def blurred_footage(spec, *, release_time_s=20.37e-3, exposure_s=1e-3, charged_deg=25.0):
    """A trial at 1000 fps, 400x480 at 450 px/m, 120 frames rendered once without noise:
    ``(motion, NoisyFrames)`` (also the footage of the smoothing and accuracy benchmarks)."""
    from pipeline.synthetic.render import FrameRenderer, Sensor, default_camera, trial_motion

    motion = trial_motion(spec, charged_angle_rad=_math.radians(charged_deg),
                          release_time_s=release_time_s, end_time_s=0.14)
    cam = default_camera(400, 480, scale_px_per_m=450.0, focal_px=800.0)
    renderer = FrameRenderer(motion, cam, sensor=Sensor(exposure_s=exposure_s, noise_sigma=0.0))
    return motion, NoisyFrames(renderer, 120)


def stiff_damped_footage(spec, *, stiffness_factor=1.1, damping=0.002, charged_deg=25.0):
    """A robot ``stiffness_factor`` times as stiff as ``spec`` (by default 10 % stiffer: 0.77
    N m/rad for the demonstrator's 0.7) with ``damping`` N m s/rad in its knees, charged to
    ``charged_deg``, filmed at 900 px/m with 24 px markers (1 ms exposure), 95 frames rendered
    once without noise: ``(true spec, motion, NoisyFrames)``."""
    from pipeline.synthetic.render import (FrameRenderer, Scene, Sensor, default_camera,
                                           trial_motion)

    true = spec.replace(stiffness_per_knee_Nm_per_rad=stiffness_factor
                        * spec.stiffness_per_knee_Nm_per_rad,
                        damping_per_knee_Nms_per_rad=damping)
    motion = trial_motion(true, charged_angle_rad=_math.radians(charged_deg),
                          release_time_s=20.37e-3, end_time_s=0.1)
    cam = default_camera(800, 960, scale_px_per_m=900.0, focal_px=1600.0)
    renderer = FrameRenderer(motion, cam, sensor=Sensor(exposure_s=1e-3, noise_sigma=0.0),
                             scene=Scene(marker_diameter_px=24))
    return true, motion, NoisyFrames(renderer, 95)


@pytest.fixture(scope="session")
def blurred_trial(demonstrator):
    """The demonstrator at 1000 fps, 1 ms exposure, 400x480, rendered once without noise."""
    return blurred_footage(demonstrator)
