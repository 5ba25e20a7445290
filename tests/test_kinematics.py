import json
import math

import numpy as np
import pytest
from pipeline.synthetic.footage import measure_source, measure_trial

from pipeline import G_MPS2, columns as col
from pipeline.calibrate import load_camera
from pipeline.errors import MeasurementError
from pipeline.frames.video import open_video
from pipeline.geometry import centre_of_mass, knee_angles
from pipeline.kinematics import compare_velocity_estimates
from pipeline.model.linkage import Linkage
from pipeline.synthetic.motion import trial_motion
from pipeline.synthetic.raster import FrameRenderer, RenderedClip, default_camera
from pipeline.synthetic.samples import payload_robot

REPO_CAMERA = "calibration/distorted_camera.toml"


def check_against_truth(kin, takeoff, release_time_s, charged_deg):
    fps = kin.fps
    assert abs(kin.takeoff_frame - takeoff["time_s"] * fps) <= 1.0
    assert abs(kin.release_frame - release_time_s * fps) <= 1.0
    assert abs(math.degrees(kin.takeoff_angle.value) - takeoff["knee_angle_deg"]) <= 1.0
    v = takeoff["com_vertical_velocity_mps"]
    assert abs(kin.takeoff_com_vy.value / v - 1) <= 0.01
    assert abs(kin.smoother_com_vy.value / v - 1) <= 0.01
    assert abs(math.degrees(kin.charged_angle.value) - charged_deg) <= 0.3
    assert kin.classification == takeoff["classification"] == "premature"
    # cross-checks: free fall at g after take-off, the stance side reaching −g at take-off
    assert kin.flight_com_ay.value == pytest.approx(-G_MPS2, rel=0.01)
    assert abs(kin.takeoff_com_ay.value + G_MPS2) <= 3 * kin.takeoff_com_ay.sd


@pytest.mark.slow
@pytest.mark.parametrize("name", ["demonstrator", "payload", "distorted"])
def test_sample_videos(samples, name, demonstrator):
    truth = json.loads((samples / f"{name}.truth.json").read_text())
    spec = payload_robot() if name == "payload" else demonstrator
    camera = load_camera(samples.parent / REPO_CAMERA) if name == "distorted" else None
    with open_video(samples / f"{name}.mp4", fps=1000.0) as v:
        _, _, kin = measure_source(v, spec, camera=camera)
    check_against_truth(kin, truth["takeoff"], truth["release_time_s"],
                        truth["charged_knee_angle_deg"])


@pytest.mark.slow
def test_rendered_footage_with_noise_and_blur(blurred_trial, demonstrator):
    motion, clips = blurred_trial
    _, _, kin = measure_source(clips.source(seed=11), demonstrator)
    to = motion.stance.takeoff
    check_against_truth(kin, {"time_s": motion.takeoff_time_s, "knee_angle_deg":
                              to.knee_angle_deg, "com_vertical_velocity_mps": to.com_vy_mps,
                              "classification": to.classification},
                        motion.release_time_s, 25.0)
    ts = kin.timeseries
    for name in (col.KNEE_ANGLE, col.COM_VY, col.FOOT_Y, col.STROKE):
        assert name in ts and name + "_sd" in ts
    # the acceleration phase starts when the CoM passes 0.5 m/s
    t = motion.release_time_s + np.linspace(0, motion.stance.takeoff.time_s, 2000)
    _, vy = motion.com(t)
    t_half = t[np.argmax(vy > 0.5)]
    assert kin.acceleration_start_time_s == pytest.approx(t_half, abs=2e-4)
    assert kin.knee_difference_deg < 0.1


@pytest.mark.slow
def test_reported_sds_are_honest(blurred_trial, demonstrator):
    """Over 20 noise realisations the truth lies within ±2 sd in at least 85 % of them."""
    motion, clips = blurred_trial
    to = motion.stance.takeoff
    inside_angle = inside_v = 0
    for seed in range(20):
        _, _, kin = measure_source(clips.source(seed=100 + seed), demonstrator)
        inside_angle += abs(kin.takeoff_angle.value - to.knee_angle_rad) \
            <= 2 * kin.takeoff_angle.sd
        inside_v += abs(kin.takeoff_com_vy.value - to.com_vy_mps) <= 2 * kin.takeoff_com_vy.sd
    assert inside_angle >= 17 and inside_v >= 17


@pytest.mark.slow
def test_the_chosen_estimator_has_the_lowest_velocity_error(blurred_trial, demonstrator):
    """RMS take-off velocity error over ten noise realisations of the same footage."""
    motion, clips = blurred_trial
    v_true = motion.stance.takeoff.com_vy_mps
    errors: dict[str, list] = {}
    for seed in range(10):
        _, _, kin = measure_source(clips.source(seed=200 + seed), demonstrator)
        for k, v in compare_velocity_estimates(kin).items():
            errors.setdefault(k, []).append(v / v_true - 1)
    rms = {k: float(np.sqrt(np.mean(np.square(e)))) for k, e in errors.items()}
    chosen = rms.pop("ballistic fit, known g (used)")
    assert set(rms) == {"central difference", "Butterworth, zero-lag", "RTS smoother, no events",
                        "RTS smoother, events and free fall (cross-check)"}
    assert chosen < min(rms.values())


def test_geometry_of_knee_angle_and_centre_of_mass(samples, demonstrator):
    import pandas as pd

    t = pd.read_csv(samples / "demonstrator.truth.csv")
    world = np.stack([t[[f"{j}_x_m", f"{j}_y_m"]].to_numpy() for j in "BADF"], axis=1)
    a, d = knee_angles(world)
    theta = np.radians(t["knee_angle_deg"].to_numpy())
    np.testing.assert_allclose(a, theta, atol=1e-9)
    np.testing.assert_allclose(d, theta, atol=1e-9)
    com = centre_of_mass(world, demonstrator)
    np.testing.assert_allclose(com[:, 1], t[col.COM_Y], atol=1e-12)
    np.testing.assert_allclose(com[:, 0], 0.0, atol=1e-12)
    lk = Linkage.from_spec(demonstrator)
    np.testing.assert_allclose(com[:30, 1], lk.com_height(theta[:30]), atol=1e-12)


def test_a_robot_that_never_takes_off(demonstrator):
    """A spring too weak to lift the robot: a result, not an error — the release (from the
    model fitted to the knee angle, as reported), and the largest knee angle the clip shows
    (the truth within 2 sd and 0.05°)."""
    weak = demonstrator.replace(stiffness_per_knee_Nm_per_rad=0.05)
    motion = trial_motion(weak, charged_angle_rad=math.radians(25), release_time_s=0.02,
                          end_time_s=0.3)
    clip = RenderedClip(FrameRenderer(motion, default_camera(), seed=1), 250, name="weak.mp4")
    _, m = measure_trial(clip, weak)
    kin = m.kinematics
    assert not kin.took_off and kin.classification == "no take-off"
    assert "the foot never leaves the ground" in kin.no_takeoff_reason
    assert math.isnan(kin.takeoff_time.value) and math.isnan(kin.takeoff_com_vy.value)
    assert abs(m.fit.release_time.value * 1000.0 - 20.0) <= 0.15
    shown = motion.state(np.arange(250) / 1000.0)[col.KNEE_ANGLE].max()
    err = kin.max_knee_angle.value - shown
    assert abs(err) <= min(2 * kin.max_knee_angle.sd, math.radians(0.05))


def test_a_robot_that_never_moves(demonstrator):
    motion = trial_motion(demonstrator, charged_angle_rad=math.radians(25),
                          release_time_s=1.0, end_time_s=0.1)
    clip = RenderedClip(FrameRenderer(motion, default_camera(), seed=1), 60, name="still.mp4")
    with pytest.raises(MeasurementError, match=r"still.mp4: the robot never moves"):
        measure_source(clip, demonstrator)


def test_markers_at_the_edge_or_leaving_the_view(demonstrator):
    from pipeline.errors import TrackingError
    from pipeline.pinhole import Camera

    motion = trial_motion(demonstrator, charged_angle_rad=math.radians(25),
                          release_time_s=0.02, end_time_s=0.2)
    # the foot marker's edge a pixel from the bottom of the image (its surround beyond it):
    # not measured (never the centre of a cut disc)
    cam = Camera(640, 480, 450.0, (319.5, 473.0), focal_px=800.0)
    clip = RenderedClip(FrameRenderer(motion, cam, seed=2), 120, name="edge.mp4")
    with pytest.raises(TrackingError, match=r"edge.mp4: no four markers forming the robot's "
                                            r"linkage .*cut by the image's edge"):
        measure_source(clip, demonstrator)
    # the top of the view is 0.2 m above the ground: the body leaves it before take-off
    cam = Camera(640, 140, 450.0, (319.5, 120.0), focal_px=800.0)
    clip = RenderedClip(FrameRenderer(motion, cam, seed=2), 120, name="tight.mp4")
    with pytest.raises(MeasurementError, match=r"tight.mp4: marker B leaves the view \(last "
                                               r"seen in frame \d+\) before the take-off"):
        measure_source(clip, demonstrator)


@pytest.mark.slow
@pytest.mark.parametrize("release_ms", [20.0, 20.37, 20.8])
def test_release_and_charged_angle_are_unbiased(demonstrator, release_ms):
    """On noise-free footage the release lands within 0.05 frame of the truth and the charged
    angle within 0.01° (what a still pose's markers are off by where the centres fall between
    pixels, ≤ 0.006 px each: ``test_markers.test_edges_have_no_pixel_locking``, over the 67 px
    links), although the calibration's count of still frames runs a few frames past the
    release (their motion is tiny but not zero)."""
    from pipeline.synthetic.footage import blurred_footage

    _, clips = blurred_footage(demonstrator, release_time_s=release_ms * 1e-3, exposure_s=0.0)
    _, plane, kin = measure_source(clips.source(seed=1, sigma=0.0), demonstrator)
    assert plane.static_frames > release_ms + 1          # the calibration's count overshoots
    assert abs(kin.release_frame - release_ms) < 0.05
    last_still = kin.static_frames - 1                     # exposed before the release
    assert release_ms - 1 <= last_still <= release_ms
    assert abs(math.degrees(kin.charged_angle.value) - 25.0) < 0.01


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.8])
def test_fit_sds_count_frame_to_frame_correlated_errors(rho):
    """A line fitted through 40 frames whose errors are AR(1) with correlation ρ (as a lossy
    codec or a smear's changing bias makes them): over 2000 realisations the reported slope sd
    matches the slope's actual scatter within 25 % (counting every frame as independent would
    report it 1.7× too short at ρ = 0.5 and 3× at ρ = 0.8)."""
    from pipeline.kinematics import _local_fit

    rng = np.random.default_rng(7)
    tau = np.arange(40) * 1e-3
    slopes, sds = [], []
    for _ in range(2000):
        e = np.empty(len(tau))
        e[0] = rng.normal()
        for i in range(1, len(tau)):
            e[i] = rho * e[i - 1] + math.sqrt(1 - rho * rho) * rng.normal()
        coef, cov = _local_fit(tau, 0.5 + 2.0 * tau + 1e-3 * e, 1, r=0.0)
        slopes.append(coef[1])
        sds.append(math.sqrt(cov[1, 1]))
    assert np.median(sds) == pytest.approx(np.std(slopes), rel=0.25)
