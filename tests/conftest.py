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


def measure_source(source, spec, *, camera=None, static_frames=None):
    """track → calibrate → measure, as the analysis does (for the stage tests)."""
    from pipeline.calibrate import calibrate_plane
    from pipeline.kinematics import measure
    from pipeline.tracking import track

    tracks = track(source)
    pos = tracks.positions()
    plane = calibrate_plane(pos, spec, camera=camera, static_frames=static_frames,
                            path=str(source.path))
    exposure = tracks.exposure_frames / tracks.fps if _math.isfinite(tracks.exposure_frames) \
        else None
    kin = measure(plane.to_world(pos), fps=tracks.fps, spec=spec,
                  static_frames=plane.static_frames, scale_sd_rel=plane.scale_sd_rel,
                  exposure_s=exposure, path=str(source.path))
    return tracks, plane, kin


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

        from pipeline.video import VideoSource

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


@pytest.fixture(scope="session")
def blurred_trial(demonstrator):
    """The demonstrator at 1000 fps, 1 ms exposure, 400x480, rendered once without noise."""
    from pipeline.render import FrameRenderer, Sensor, default_camera, trial_motion

    motion = trial_motion(demonstrator, charged_angle_rad=_math.radians(25),
                          release_time_s=20.37e-3, end_time_s=0.14)
    cam = default_camera(400, 480, scale_px_per_m=450.0, focal_px=800.0)
    renderer = FrameRenderer(motion, cam, sensor=Sensor(exposure_s=1e-3, noise_sigma=0.0),
                             seed=0)
    return motion, NoisyFrames(renderer, 120)
