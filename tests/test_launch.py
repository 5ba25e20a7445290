"""The take-off velocity as a vector (:func:`pipeline.analysis.velocity_vector`) and gravity's
direction from the flight (``--gravity flight``), on robots rendered leaning on a launch guide
(:mod:`pipeline.synthetic.motion`) in looks drawn from the scene matrix."""

import math

import numpy as np
import pytest

from pipeline import G_MPS2
from pipeline.analysis import analyse_video
from pipeline.cli import main
from pipeline.errors import MeasurementError
from pipeline.synthetic.motion import trial_motion
from pipeline.synthetic.scenes import evaluate, leaning, scene_matrix

LOOKS = scene_matrix(2, seed=11)            # backed markers; bare markers on dark links
LEANS = [(LOOKS[0], 5.0), (LOOKS[1], -15.0)]


@pytest.mark.parametrize("lean_deg", [0.0, 5.0, -15.0])
def test_a_leaning_robot_flies_off_along_its_axis_and_falls_at_g(demonstrator, lean_deg):
    """The motion the renderer draws: the take-off velocity along the B–F axis, the flight's
    CoM accelerating at g straight down (a parabola fitted to 50 ms of it), the pose as the
    axial model's under g·cos(lean)."""
    lean = math.radians(lean_deg)
    m = trial_motion(demonstrator, charged_angle_rad=math.radians(25.0), release_time_s=0.01,
                     end_time_s=0.2, lean_rad=lean)
    t_to = m.takeoff_time_s
    c = m.com_world([t_to])
    speed = math.hypot(c["vx"][0], c["vy"][0])
    assert math.atan2(c["vx"][0], c["vy"][0]) == pytest.approx(lean, abs=1e-9)
    assert speed == pytest.approx(m.stance.takeoff.com_vy_mps, rel=1e-9)
    t = np.linspace(t_to + 1e-3, t_to + 0.05, 200)
    flight = m.com_world(t)
    assert 2 * np.polyfit(t, flight["x"], 2)[0] == pytest.approx(0.0, abs=1e-6)
    assert 2 * np.polyfit(t, flight["y"], 2)[0] == pytest.approx(-G_MPS2, rel=1e-6)
    joints = m.joints_world([0.0])[0]
    b_f = joints[0] - joints[3]
    assert math.atan2(b_f[0], b_f[1]) == pytest.approx(lean, abs=1e-12)
    assert m.linkage.g == pytest.approx(G_MPS2 * math.cos(lean))


@pytest.mark.slow
@pytest.mark.parametrize("case, lean_deg", LEANS, ids=[f"{c.kind} {l:+.0f}°" for c, l in LEANS])
def test_leaning_launches_measure_the_launch_angle_with_the_flights_gravity(
        tmp_path_factory, case, lean_deg):
    """``--gravity flight``: the launch angle within 0.5°, the take-off within the matrix's
    targets (time, vertical velocity, efficiency), each within 3 reported sd, no warning."""
    errors = evaluate(leaning(case, lean_deg), tmp_path_factory.mktemp("lean"),
                      gravity="flight")
    assert errors.error is None, errors.error
    to = errors.takeoff
    assert abs(to.launch_angle_deg) <= 0.5
    assert errors.shortfalls("events") == []
    for error, sd in ((to.frame, to.frame_sd), (to.angle_deg, to.angle_sd_deg),
                      (to.velocity_percent, to.velocity_sd_percent),
                      (to.efficiency, to.efficiency_sd),
                      (to.launch_angle_deg, to.launch_angle_sd_deg)):
        assert abs(error) <= 3 * sd
    assert errors.warnings == ()


@pytest.mark.slow
def test_a_leaning_launch_measured_against_the_standing_axis_warns_naming_both(
        tmp_path_factory):
    """Gravity from the B–F axis of a robot leaning 15°: the flight falls 15° off it, which
    the warning says with the axis it came from and the option that mends it."""
    case = leaning(LOOKS[1], -15.0)
    folder = tmp_path_factory.mktemp("standing")
    path, _ = case.render(folder)
    with pytest.warns(Warning) as caught:
        result = analyse_video(path, spec=case.spec, fps=case.sensor.fps, decode_threads=1)
    tilt = [str(w.message) for w in caught if "vertical used" in str(w.message)]
    assert len(tilt) == 1
    assert "15." in tilt[0] and "left" in tilt[0]
    assert "B-F axis" in tilt[0] and "--gravity flight" in tilt[0]
    assert result.summary.calibration.roll_source == "B-F axis"


def test_gravity_from_the_flight_needs_a_flight(tmp_path, demonstrator, capsys):
    """A clip that ends at the take-off has no flight to take gravity from: an error naming
    the option (and the default analysis of the same clip is unaffected)."""
    from pipeline.synthetic.clips import render_trial

    render_trial(demonstrator, tmp_path / "short.mkv", flight_frames=8, seed=3)
    with pytest.raises(MeasurementError, match="--gravity flight .* too little of it"):
        analyse_video(tmp_path / "short.mkv", spec=demonstrator, gravity="flight",
                      decode_threads=1)
    standing = analyse_video(tmp_path / "short.mkv", spec=demonstrator, decode_threads=1)
    assert standing.summary.takeoff.launch_angle.value == pytest.approx(90.0, abs=0.5)
    # on the command line: one line naming the option, exit code 1, nothing written
    assert main([str(tmp_path / "short.mkv"), "--gravity", "flight", "--out",
                 str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--gravity flight" in err[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("lean_deg", [-20.0, 20.0])
def test_a_leaning_charged_robot_is_found_with_a_knee_above_its_body(demonstrator, lean_deg):
    """Charged to 25° and leaning 20°, one knee stands higher in the image than B: the robot
    is still found with B, A, D, F in their places (its B–F diagonal is the one nearer the
    vertical, not its highest and lowest markers)."""
    from pipeline.markers.detect import find_robot
    from pipeline.synthetic.raster import FrameRenderer, default_camera

    motion = trial_motion(demonstrator, charged_angle_rad=math.radians(25.0),
                          release_time_s=0.05, end_time_s=0.06, lean_rad=math.radians(lean_deg))
    camera = default_camera(800, 480)
    frame, truth = FrameRenderer(motion, camera, seed=2).render(0)
    true = np.array([[truth[f"{j}_x_px"], truth[f"{j}_y_px"]] for j in "BADF"])
    assert min(true[1, 1], true[2, 1]) < true[0, 1]        # a knee above B
    found = find_robot(frame, noise=2.0)
    np.testing.assert_allclose(found.positions, true, atol=0.2)


def test_a_marker_whose_blob_peaks_on_its_dim_side_is_still_a_candidate():
    """Dark markers on a vignetted wall (a look the scene matrix draws): the right knee's
    blob peaks off its centre at too small a scale; measured again a scale up, it is found,
    and with it the robot."""
    assert_found_in_its_first_frame(LOOKS[1])


def test_three_specks_in_a_row_are_no_robot():
    """Small dark markers on a bright ground line (a look of the scene matrix, seed 1): the
    line's specks, measured at half their blob's scale, are no markers (a radius below 2 px),
    and three in a row close no rhombus; the four markers are found."""
    assert_found_in_its_first_frame(scene_matrix(seed=1)[3])


def assert_found_in_its_first_frame(case):
    """The robot of a scene-matrix ``case`` found in its first frame, within 0.2 px."""
    from pipeline.markers.detect import find_robot
    from pipeline.synthetic.raster import FrameRenderer

    motion = trial_motion(case.spec, charged_angle_rad=math.radians(case.charged_angle_deg),
                          release_time_s=0.05, end_time_s=0.06)
    frame, truth = FrameRenderer(motion, case.camera, sensor=case.sensor, scene=case.scene,
                                 seed=case.seed).render(0)
    true = np.array([[truth[f"{j}_x_px"], truth[f"{j}_y_px"]] for j in "BADF"])
    found = find_robot(frame, noise=case.sensor.noise_sigma)
    np.testing.assert_allclose(found.positions, true, atol=0.2)
