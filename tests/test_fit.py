import math

import numpy as np
import pytest
from conftest import NoisyFrames, measure_source

from pipeline.errors import FitError
from pipeline.fit import fit, nominal
from pipeline.render import FrameRenderer, Scene, Sensor, default_camera, trial_motion


@pytest.fixture(scope="module")
def damped_stiff_trial(demonstrator):
    """A robot 10 % stiffer than its spec, with viscous damping in its knees, filmed at
    900 px/m with 24 px markers (1 ms exposure, noise σ = 2)."""
    true = demonstrator.replace(stiffness_per_knee_Nm_per_rad=0.77,
                                damping_per_knee_Nms_per_rad=0.002)
    motion = trial_motion(true, charged_angle_rad=math.radians(25), release_time_s=20.37e-3,
                          end_time_s=0.1)
    cam = default_camera(800, 960, scale_px_per_m=900.0, focal_px=1600.0)
    renderer = FrameRenderer(motion, cam, sensor=Sensor(exposure_s=1e-3, noise_sigma=0.0),
                             scene=Scene(marker_diameter_px=24))
    return true, motion, NoisyFrames(renderer, 95)


def test_fit_recovers_stiffness_and_natural_angle(damped_stiff_trial, demonstrator):
    true, motion, clips = damped_stiff_trial
    _, _, kin = measure_source(clips.source(seed=1), demonstrator)
    result = fit(kin, demonstrator)
    assert result.success
    assert result.stiffness_per_knee_Nm_per_rad == pytest.approx(0.77, rel=0.03)
    assert abs(math.degrees(result.natural_angle_rad) - 178.0) <= 2.0
    assert result.damping_per_knee_Nms_per_rad == pytest.approx(0.002, rel=0.3)
    assert abs(result.release_time_s - motion.release_time_s) < 1e-4
    assert math.degrees(result.rms_residual_rad) < 0.01
    # the fitted model predicts the take-off the footage shows
    to = motion.stance.takeoff
    assert result.model.takeoff.knee_angle_deg == pytest.approx(to.knee_angle_deg, abs=0.5)
    assert result.model.takeoff.com_vy_mps == pytest.approx(to.com_vy_mps, rel=0.005)
    # while the nominal (spec) model, softer and undamped, does not
    nom = nominal(demonstrator, kin.charged_angle_rad).takeoff
    assert abs(nom.com_vy_mps / to.com_vy_mps - 1) > 0.01


def test_fit_needs_the_acceleration_phase(damped_stiff_trial, demonstrator):
    import dataclasses

    _, _, clips = damped_stiff_trial
    _, _, kin = measure_source(clips.source(seed=2), demonstrator)
    ts = kin.timeseries.copy()
    ts.loc[int(kin.release_frame):, "knee_angle_raw_rad"] = np.nan
    with pytest.raises(FitError, match="too few frames"):
        fit(dataclasses.replace(kin, timeseries=ts), demonstrator, path="x.mp4")
