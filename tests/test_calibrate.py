import html
import json
import math
import shutil
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from pipeline.calibrate import (CameraCalibration, calibrate_camera, calibrate_plane, load_camera,
                                recipe_without_moved_corners, static_frame_count)
from pipeline.cli import main
from pipeline.errors import CalibrationError
from pipeline.frames.video import open_video
from pipeline.synthetic.motion import trial_motion
from pipeline.synthetic.raster import FrameRenderer, RenderedClip, Sensor, default_camera
from pipeline.tracking import track


@pytest.fixture(scope="module")
def boards(samples):
    return sorted((samples / "distorted_checkerboards").glob("*.png"))


@pytest.fixture(scope="module")
def camera(boards):
    cam, results = calibrate_camera(boards, pattern=(9, 6), square_m=0.025)
    assert all(r.found for r in results)
    return cam


def truth_points(samples, name, kind):
    t = pd.read_csv(samples / f"{name}.truth.csv")
    return np.stack([t[[f"{j}_x_{kind}", f"{j}_y_{kind}"]].to_numpy() for j in "BADF"], axis=1)


def test_checkerboard_calibration_recovers_the_lens(samples, camera):
    assert camera.rms_reprojection_px < 0.1 and camera.boards_used == 12
    truth = json.loads((samples / "distorted.truth.json").read_text())["camera"]
    assert camera.distortion[0] == pytest.approx(truth["k1"], abs=0.01)
    assert camera.matrix[0, 0] == pytest.approx(truth["focal_px"], rel=0.005)
    # undistorted marker positions against the distortion-free truth
    ideal = camera.undistort(truth_points(samples, "distorted", "px"))
    err = np.linalg.norm(ideal - truth_points(samples, "distorted", "ideal_px"), axis=-1)
    assert np.sqrt(np.mean(err**2)) < 0.2


def test_scale_from_link_length_and_gravity_axis_from_the_body_foot_axis(samples, camera,
                                                                        demonstrator):
    for name, cam in (("demonstrator", None), ("distorted", camera)):
        truth = json.loads((samples / f"{name}.truth.json").read_text())
        with open_video(samples / f"{name}.mp4") as v:
            tracks = track(v)
        plane = calibrate_plane(tracks.positions(), demonstrator, camera=cam,
                                image_size=(truth["width"], truth["height"]))
        true_scale = 1.0 / truth["camera"]["scale_px_per_m"]
        assert plane.scale_source == "link length" and plane.roll_source == "B-F axis"
        assert plane.scale_m_per_px == pytest.approx(true_scale, rel=0.003)
        assert math.degrees(plane.roll_rad) == pytest.approx(truth["camera"]["roll_deg"],
                                                             abs=0.2)
        assert plane.link_spread < 0.003
        assert truth["release_frame"] - 6 <= plane.static_frames <= truth["release_frame"] + 6
        # the foot rests at the origin, B straight above it
        world = plane.to_world(tracks.positions())
        np.testing.assert_allclose(world[: plane.static_frames - 5, 3], 0.0, atol=2e-4)
        t = pd.read_csv(samples / f"{name}.truth.csv")
        np.testing.assert_allclose(world[:, 0, 1], t["B_y_m"], atol=1e-3)


def test_without_the_camera_file_distortion_biases_the_scale(samples, demonstrator):
    with open_video(samples / "distorted.mp4") as v:
        plane = calibrate_plane(track(v).positions(), demonstrator)
    assert abs(plane.scale_m_per_px * 450.0 - 1.0) > 0.005


def test_camera_file_scale_and_roll_are_used(demonstrator, camera, tmp_path):
    import dataclasses

    cam = dataclasses.replace(camera, scale_m_per_px=0.002, roll_deg=-1.5)
    path = tmp_path / "cam.toml"
    path.write_text(cam.to_toml())
    back = load_camera(path)
    np.testing.assert_allclose(back.matrix, camera.matrix)
    np.testing.assert_allclose(back.distortion, camera.distortion)
    pos = np.tile(np.array([[200.0, 400.0], [130.0, 420.0], [270.0, 420.0], [200.0, 440.0]]),
                  (10, 1, 1))
    plane = calibrate_plane(pos, demonstrator, camera=back, image_size=(400, 480))
    assert (plane.scale_source, plane.roll_source) == ("camera file", "camera file")
    assert plane.scale_m_per_px == 0.002 and math.degrees(plane.roll_rad) == pytest.approx(-1.5)
    with pytest.raises(CalibrationError, match=r"made for 400x480 images, not 1280x800"):
        calibrate_plane(pos, demonstrator, camera=back, image_size=(1280, 800))


def test_image_vertical_when_asked(demonstrator):
    cam = default_camera(roll_deg=2.0)
    motion = trial_motion(demonstrator, charged_angle_rad=math.radians(25),
                          release_time_s=0.02, end_time_s=0.03)
    clip = RenderedClip(FrameRenderer(motion, cam, sensor=Sensor(noise_sigma=0)), 15)
    plane = calibrate_plane(track(clip).positions(), demonstrator, use_axis=False)
    assert plane.roll_rad == 0.0 and plane.roll_source == "image vertical"
    assert plane.axis_check_deg == pytest.approx(0.0, abs=0.05)


def test_static_frames_end_at_the_release():
    pos = np.zeros((50, 4, 2))
    pos[30:, 0, 1] = -0.5 * 0.1 * np.arange(20) ** 2   # B accelerates from frame 30
    assert static_frame_count(pos) in range(30, 34)
    assert static_frame_count(np.zeros((8, 4, 2))) == 8


def test_too_few_boards_lists_them(boards, tmp_path):
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 400), 128, np.uint8))
    with pytest.raises(CalibrationError, match=r"only 3 of 4 images.*need 5.*blank.png"):
        calibrate_camera(boards[:3] + [blank], pattern=(9, 6), square_m=0.025)
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.full((100, 100), 128, np.uint8))
    with pytest.raises(CalibrationError, match="small.png: size 100x100 differs"):
        calibrate_camera(boards[:5] + [small], pattern=(9, 6), square_m=0.025)


GOOD = ("image_width_px = 640\nimage_height_px = 480\n"
        "camera_matrix = [[800.0, 0, 320.0], [0, 800.0, 240.0], [0, 0, 1]]\n")


@pytest.mark.parametrize("text, key", [
    ("image_width_px = 640\n", "image_height_px is missing"),
    ("image_width_px = 640\nimage_height_px = 480\ncamera_matrix = [[1, 0], [0, 1]]\n",
     "camera_matrix must be a 3x3"),
    ("zoom = 'wide'\n", "zoom is not a known key"),
    (GOOD + "lens = 'wide'\n", "lens must be pinhole or fisheye, not 'wide'"),
    (GOOD + "lens = 'fisheye'\ndistortion = [0, 0, 0, 0, 0]\n",
     "a fisheye's distortion is four finite coefficients"),
    (GOOD + "lens = 'fisheye'\ndistortion = [0, -5, 0, 0]\n",
     "the fisheye distortion 0, -5, 0, 0 folds"),
    (GOOD + "distortion = [1e9, 0, 0, 0, 0]\n", "the distortion 1e.09, 0, 0, 0, 0 folds"),
    (GOOD + "distortion = [-5, 0, 0, 0, 0]\n", "the distortion -5, 0, 0, 0, 0 folds"),
    (GOOD.replace("800.0", "1e9") + "distortion = [0, 0, 0, 0, 0]\n", "focal lengths"),
    (GOOD.replace("320.0", "-900.0") + "distortion = [0, 0, 0, 0, 0]\n", "principal point"),
])
def test_bad_camera_files(tmp_path, text, key):
    """Missing, unknown and malformed keys, and values no real camera has (a distortion that
    folds the image or stretches it far beyond any lens, a focal length of 10⁹ px, a
    principal point off the image): errors naming the file."""
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(CalibrationError, match=rf"camera file {path}: {key}"):
        load_camera(path)
    path.write_text(GOOD + "distortion = [-0.3, 0.1, 0, 0, 0]\n")     # a wide-angle lens
    assert load_camera(path).distortion[0] == -0.3


def test_calibrate_command(boards, tmp_path, capsys):
    out = tmp_path / "cal" / "camera.toml"
    images = [str(b) for b in boards[:8]]
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 400), 128, np.uint8))
    assert main(["calibrate", *images, str(blank), "--pattern", "9x6", "--square-mm", "25",
                 "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "RMS reprojection error" in text and "no board found in: blank.png" in text
    cam = load_camera(out)
    assert isinstance(cam, CameraCalibration) and cam.boards_used == 8
    shutil.rmtree(out.parent)
    assert main(["calibrate", *images[:3], "--pattern", "9x6", "--square-mm", "25",
                 "-o", str(out)]) == 1
    assert "need 5" in capsys.readouterr().err and not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("kind, pattern", [("circles", (7, 5)), ("acircles", (4, 11))])
def test_circle_grids_recover_the_lens(tmp_path, kind, pattern, capsys):
    """Symmetric and asymmetric circle grids rendered through a known lens (k1 −0.15, focal
    800 px): `analyse calibrate --pattern circles:7x5 --spacing-mm 30` recovers k1 within 0.01
    and the focal length within 0.5 %, as checkerboards do."""
    from pipeline.synthetic.boards import render_circle_grids

    lens = default_camera(640, 480, k1=-0.15, focal_px=800.0)
    grids = render_circle_grids(lens, tmp_path / "grids", n_images=8, pattern=pattern,
                                spacing_m=0.03, asymmetric=kind == "acircles", seed=2)
    out = tmp_path / "camera.toml"
    assert main(["calibrate", *map(str, grids.paths), "--pattern",
                 f"{kind}:{pattern[0]}x{pattern[1]}", "--spacing-mm", "30", "-o",
                 str(out)]) == 0
    cam = load_camera(out)
    assert cam.distortion[0] == pytest.approx(-0.15, abs=0.01)
    assert cam.matrix[0, 0] == pytest.approx(800.0, rel=0.005)
    assert cam.matrix[1, 1] == pytest.approx(800.0, rel=0.005)
    capsys.readouterr()
    wrong = f"{pattern[0] + 2}x{pattern[1] + 2}"                # more circles than drawn
    assert main(["calibrate", *map(str, grids.paths), "--pattern", f"{kind}:{wrong}",
                 "--spacing-mm", "30", "-o", str(tmp_path / "no.toml")]) == 1
    err = capsys.readouterr().err
    assert f"only 0 of 8 images show a {wrong}" in err and "circle grid" in err
    assert not (tmp_path / "no.toml").exists()
    assert main(["calibrate", *map(str, grids.paths), "--pattern", f"{kind}:7x5",
                 "--square-mm", "30", "-o", str(out)]) == 2
    assert "a circle grid needs --spacing-mm" in capsys.readouterr().err
    assert main(["calibrate", str(grids.paths[0]), "--pattern", "hexagons:3x3",
                 "--spacing-mm", "30", "-o", str(out)]) == 2
    assert "acircles:COLSxROWS" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("pitch, yaw", [(6.0, 3.0), (8.0, -4.0)])
def test_a_camera_not_square_to_the_robots_plane(demonstrator, tmp_path, capsys, pitch, yaw):
    """A camera looking down at the robot by 6–8° and turned 3–4° (rendered with exact
    perspective, lens k1 −0.1): with the plane's pose from one photo of a board lying in the
    robot's plane (`calibrate --plane`), the take-off velocity is within 0.3 % of the truth;
    with the lens calibration alone it is not, and the analysis warns that the links measure
    longer in flight, naming the plane photo."""
    from pipeline.synthetic.scenes import oblique_trial

    trial = oblique_trial(demonstrator, tmp_path, pitch_deg=pitch, yaw_deg=yaw)
    truth = trial.truth
    common = ["calibrate", *map(str, trial.boards), "--pattern", "9x6", "--square-mm", "25"]
    assert main([*common, "-o", str(tmp_path / "lens.toml")]) == 0
    assert main([*common, "--plane", str(trial.plane_photo), "-o",
                 str(tmp_path / "plane.toml")]) == 0
    assert "marker plane from plane_00.png" in capsys.readouterr().out
    assert load_camera(tmp_path / "plane.toml").has_plane
    v_true = truth["takeoff"]["com_vertical_velocity_mps"]
    velocity = {}
    for name in ("lens", "plane"):
        out = tmp_path / f"out-{name}"
        assert main([str(tmp_path / "trial.mkv"), "--camera", str(tmp_path / f"{name}.toml"),
                     "--out", str(out)]) == 0
        s = json.loads((out / "trial" / "summary.json").read_text())
        velocity[name] = s["takeoff"]["com_vertical_velocity_mps"] / v_true - 1
        err = capsys.readouterr().err
        assert ("--plane" in err) == (name == "lens"), err
        assert (s["calibration"]["scale_source"] == "plane photo") == (name == "plane")
        report = html.unescape((out / "trial" / "report.html").read_text())
        assert ("not square to the robot's plane" in report) == (name == "lens")
    assert abs(velocity["plane"]) <= 0.003
    assert abs(velocity["lens"]) > 0.003         # the premise: one scale is not enough


REAL_LEFT = Path(__file__).parent / "data" / "opencv_left"     # OpenCV's own sample photos
PUBLISHED = {"fx": 535.92, "fy": 535.92, "cx": 342.28, "cy": 235.57}     # left_intrinsics.yml


@pytest.fixture(scope="module")
def real_left():
    return sorted(REAL_LEFT.glob("left*.jpg"))


def test_real_checkerboard_photos(real_left, tmp_path, capsys):
    """OpenCV's own photos (13 boards, 9x6, 25 mm): every board found, RMS ≤ 0.45 px, the
    worst view named with its error."""
    assert main(["calibrate", *map(str, real_left), "--pattern", "9x6", "--square-mm", "25",
                 "-o", str(tmp_path / "left.toml")]) == 0
    out = capsys.readouterr().out
    assert "from 13 of 13 images" in out and "worst view left" in out
    cam = load_camera(tmp_path / "left.toml")
    assert cam.boards_used == 13 and cam.rms_reprojection_px <= 0.45


@pytest.mark.xfail(strict=True, reason="per-corner windows (a quarter of the nearest corner's "
                   "distance) give fx 533.0, fy 533.2 (-0.5 %) and cy 233.5 (2.1 px off) "
                   "against OpenCV's published 535.92 / 235.57, which its own recipe (fixed "
                   "11-px half windows) reaches only with 15 corners its window moves 0.7-6.2 "
                   "px off the corner (see the next test)")
def test_real_checkerboard_photos_match_the_published_calibration(real_left):
    cam, _ = calibrate_camera(real_left, pattern=(9, 6), square_m=0.025)
    K = cam.matrix
    assert K[0, 0] == pytest.approx(PUBLISHED["fx"], rel=0.005)
    assert K[1, 1] == pytest.approx(PUBLISHED["fy"], rel=0.005)
    assert abs(K[0, 2] - PUBLISHED["cx"]) <= 2.0 and abs(K[1, 2] - PUBLISHED["cy"]) <= 2.0


def test_the_published_recipe_without_the_corners_its_window_moves_agrees(real_left):
    """The published calibration's 23 px windows are wider than these boards' closest corner
    spacing (21.8 px): they move a few corners off the corner, to where no narrower window
    nor the sector-based finder puts them. Without the corners it moves by more than 0.5 px
    from where a 15 px window puts them, OpenCV's own recipe agrees with this project's
    calibration: fx, fy within 0.2 %, the principal point within 1 px."""
    images = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in real_left]
    moved, _, _, recipe = recipe_without_moved_corners(images)
    n_moved = sum(int(m.sum()) for m in moved)
    assert 0 < n_moved <= 0.05 * 54 * len(images)     # a few corners, not the board
    ours = calibrate_camera(real_left, pattern=(9, 6), square_m=0.025)[0].matrix
    assert ours[0, 0] == pytest.approx(recipe[0, 0], rel=0.002)
    assert ours[1, 1] == pytest.approx(recipe[1, 1], rel=0.002)
    assert np.abs(ours[:2, 2] - recipe[:2, 2]).max() <= 1.0


def test_corner_windows_do_not_depend_on_the_corner_array_shape(real_left, monkeypatch):
    """OpenCV returns the corners as (N, 1, 2) or, in newer versions, (N, 2): the windows come
    from the board's own square size either way, so the corners are the same."""
    from pipeline import calibrate

    first, _ = calibrate.find_board(real_left[0], (9, 6))
    found = cv2.findChessboardCorners

    def flat(*args, **kw):
        ok, corners = found(*args, **kw)
        return ok, None if corners is None else corners.reshape(-1, 2)

    monkeypatch.setattr(calibrate.cv2, "findChessboardCorners", flat)
    second, _ = calibrate.find_board(real_left[0], (9, 6))
    np.testing.assert_array_equal(first.corners, second.corners)


@pytest.mark.slow
def test_a_view_far_off_the_rest_is_named_and_can_be_left_out(tmp_path, capsys):
    """Ten boards through one lens and one through another: that view's error is far above
    the rest, named with --drop-worst as the remedy, and --drop-worst 1 recovers the lens."""
    from pipeline.synthetic.boards import render_checkerboards

    lens = default_camera(640, 480, k1=-0.15, focal_px=800.0)
    good = render_checkerboards(lens, tmp_path / "b", n_images=10, seed=4).paths
    odd = render_checkerboards(default_camera(640, 480, k1=0.2, focal_px=760.0), tmp_path / "o",
                               n_images=1, seed=5, prefix="odd").paths
    args = ["calibrate", *map(str, good + odd), "--pattern", "9x6", "--square-mm", "25", "-o",
            str(tmp_path / "c.toml")]
    assert main(args) == 0
    assert "far above the rest: odd_00.png" in capsys.readouterr().out
    assert main(args + ["--drop-worst", "1"]) == 0
    assert "left out: odd_00.png" in capsys.readouterr().out
    cam = load_camera(tmp_path / "c.toml")
    assert cam.boards_used == 10 and cam.distortion[0] == pytest.approx(-0.15, abs=0.01)
    assert main(args + ["--drop-worst", "7"]) == 1
    assert "would leave 4 of 11 targets" in capsys.readouterr().err
