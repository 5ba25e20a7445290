"""Quadrant markers (:mod:`pipeline.markers.quadrant`): discs of black and white quarters,
found by their saddles and measured at the saddle point; rendered with exact truth (the
quarters of the knees turning with their upper links)."""

import math

import numpy as np
import pytest

from pipeline.markers.detect import QUADRANT, RobotNotFound, find_quadrant_robot, find_robot
from pipeline.markers.quadrant import quadrant_centre, quadrant_radius
from pipeline.synthetic.footage import NoisyFrames
from pipeline.synthetic.motion import trial_motion
from pipeline.synthetic.raster import FrameRenderer, Scene, Sensor, default_camera
from pipeline.tracking import track

SCENE = Scene(quadrant_markers=True, marker_diameter_px=20.0, backing_ratio=0.0,
              light_markers=False, link_level=0.4, ground="line")


@pytest.fixture(scope="module")
def footage(demonstrator):
    """A trial at 1000 fps, 1 ms exposure, 600 px/m, 130 frames rendered once noise-free."""
    motion = trial_motion(demonstrator, charged_angle_rad=math.radians(25.0),
                          release_time_s=30.37e-3, end_time_s=0.14)
    cam = default_camera(480, 560, scale_px_per_m=600.0, focal_px=1000.0)
    renderer = FrameRenderer(motion, cam, sensor=Sensor(exposure_s=1e-3, noise_sigma=0.0),
                             scene=SCENE)
    return motion, NoisyFrames(renderer, 130)


def test_a_still_quadrant_marker_is_measured_at_its_saddle_within_005_px(footage):
    """The first frame with noise σ 2, ten seeds: every marker's centre within 0.05 px RMS of
    where it was drawn, its radius within 0.5 px of 10."""
    motion, clip = footage
    truth = clip.truth
    errors, radii = [], []
    for seed in range(10):
        frame = next(clip.source(seed)._decode())
        for j in "BADF":
            x, y = truth[f"{j}_x_px"][0], truth[f"{j}_y_px"][0]
            r = quadrant_radius(frame, x + 1.2, y - 0.8, most_px=25)
            c = quadrant_centre(frame, x + 1.2, y - 0.8, radius=r)
            errors.append(math.hypot(c.x - x, c.y - y))
            radii.append(r)
    assert math.sqrt(np.mean(np.square(errors))) < 0.05
    assert np.max(np.abs(np.asarray(radii) - 10.0)) < 0.5


@pytest.mark.parametrize("radius", [4.0, 7.0, 11.0])
@pytest.mark.parametrize("turn", [0.0, 0.7])
@pytest.mark.parametrize("blur", [0.0, 1.0])
def test_the_saddle_holds_at_every_phase_of_the_pixel_grid(monkeypatch, radius, turn, blur):
    """One marker drawn on a plain grey at 36 places within a pixel, sharp (its quarters'
    edges square to the grid, or turned 40°) or blurred by 1 px: its centre within 0.02 px RMS
    of where it was drawn. The premise: the gradients' corner alone (the checker's fit left
    out) is more than 0.03 px RMS off on a sharp marker square to the grid."""
    import cv2

    from pipeline.markers import quadrant
    from pipeline.synthetic.raster import QUADRANT_LEVELS, _quadrant_coverage

    def rms_error():
        errors = []
        for fx in np.arange(6) / 6:
            for fy in np.arange(6) / 6:
                cx, cy = 40.0 + fx, 40.0 + fy
                white, black = _quadrant_coverage(cx, cy, radius, turn, 0, 0, 80, 80)
                img = np.full((80, 80), 120.0)
                img += (QUADRANT_LEVELS[0] - img) * white
                img += (QUADRANT_LEVELS[1] - img) * black
                if blur:
                    img = cv2.GaussianBlur(img, (0, 0), blur)
                c = quadrant_centre(np.round(img).astype(np.uint8), cx + 0.3, cy - 0.2,
                                    radius=radius)
                errors.append(math.hypot(c.x - cx, c.y - cy))
        return math.sqrt(np.mean(np.square(errors)))

    assert rms_error() < 0.02
    if blur == 0.0 and turn == 0.0:
        monkeypatch.setattr(quadrant, "_fit_checker", lambda frame, x, y, radius, turn: (x, y))
        assert rms_error() > 0.03


def test_the_robot_of_quadrant_markers_is_found_where_discs_are_not(footage):
    motion, clip = footage
    frame = next(clip.source(1)._decode())
    with pytest.raises(RobotNotFound):
        find_robot(frame, noise=2.0)
    det = find_quadrant_robot(frame, noise=2.0)
    truth = np.array([[clip.truth[f"{j}_{c}_px"][0] for c in "xy"] for j in "BADF"])
    assert det.polarity == QUADRANT and np.max(np.abs(det.positions - truth)) < 0.1


def test_moving_quadrant_markers_are_tracked_within_015_px(footage, demonstrator):
    """Tracked through the push and the early flight (found automatically, noise σ 2): each
    marker within 0.15 px RMS of its exposure-averaged position, no gaps before the knees
    straighten."""
    motion, clip = footage
    tracks = track(clip.source(2))
    assert tracks.polarity == QUADRANT
    pos, truth = tracks.positions(), clip.truth
    moving = np.flatnonzero(truth["phase"].isin(["acceleration", "flight"]).to_numpy())[:60]
    err = np.stack([np.hypot(pos[moving, k, 0] - truth[f"{j}_x_px_exp"].to_numpy()[moving],
                             pos[moving, k, 1] - truth[f"{j}_y_px_exp"].to_numpy()[moving])
                    for k, j in enumerate("BADF")])
    seen = np.isfinite(err)
    assert seen[:, :20].all()
    assert math.sqrt(np.mean(err[seen] ** 2)) < 0.15


@pytest.mark.parametrize("named", [False, True])
def test_a_clip_of_quadrant_markers_is_analysed(tmp_path, demonstrator, named):
    """Encoded (H.264), found automatically or named (``--markers quadrant``): the take-off
    within 0.6°, 0.5 %, 0.005 and 0.15 frame, ``tracking.markers`` says ``quadrant``."""
    import json

    from pipeline.cli import main
    from pipeline.synthetic.clips import render_trial

    truth = render_trial(demonstrator, tmp_path / "q.mp4", scene=SCENE,
                         sensor=Sensor(noise_sigma=2.0), seed=3)
    out = tmp_path / "out"
    argv = [str(tmp_path / "q.mp4"), "--robot", str(tmp_path / "q.robot.toml"), "--fps",
            "1000", "--out", str(out)] + (["--markers", "quadrant"] if named else [])
    assert main(argv) == 0
    s = json.loads((out / "q" / "summary.json").read_text())
    to, tt = s["takeoff"], truth["takeoff"]
    assert s["tracking"]["markers"] == "quadrant"
    assert abs(to["knee_angle_deg"] - tt["knee_angle_deg"]) <= 0.6
    assert abs(to["com_vertical_velocity_mps"] / tt["com_vertical_velocity_mps"] - 1) <= 0.005
    assert abs(s["efficiency"] - truth["efficiency"]) <= 0.005
    assert abs(to["frame"] - tt["frame"]) <= 0.15


def test_points_seed_quadrant_markers(footage):
    """``--points`` a few pixels off each quadrant marker: measured at its saddle, the
    markers named and known as quadrant markers (found without the kind named, too)."""
    from pipeline.markers.detect import robot_from_points

    motion, clip = footage
    frame = next(clip.source(1)._decode())
    truth = np.array([[clip.truth[f"{j}_{c}_px"][0] for c in "xy"] for j in "BADF"])
    points = {j: (x + 2.0, y - 1.5) for j, (x, y) in zip("BADF", truth)}
    for polarity in (QUADRANT, None):
        det = robot_from_points(frame, points, noise=2.0, polarity=polarity)
        assert det.polarity == QUADRANT and np.max(np.abs(det.positions - truth)) < 0.1
