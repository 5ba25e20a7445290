"""The flight camera: a fisheye lens calibrated from rendered boards, and the flight measured
from clips rendered through it with exact truth (the CoM flying with quadratic air drag)."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from pipeline import G_MPS2
from pipeline.calibrate import CameraCalibration, calibrate_camera, load_camera, solve_lens
from pipeline.cli import main
from pipeline.errors import CalibrationError
from pipeline.pinhole import fisheye_factor
from pipeline.synthetic.boards import render_checkerboards
from pipeline.synthetic.flight import flight_camera

FLIGHT_PLANE_BOARD = dict(pattern=(9, 6), square_m=0.06)
"""The board photographed lying in the robot's plane: 60 mm squares (a 0.6 m board)."""


@pytest.fixture(scope="module")
def lens(tmp_path_factory):
    """The flight camera's fisheye photographed: 20 boards in random poses (reaching into the
    image's corners), and one lying in the robot's plane."""
    cam = flight_camera()
    folder = tmp_path_factory.mktemp("fisheye")
    boards = render_checkerboards(cam, folder / "boards", n_images=20, pattern=(9, 6),
                                  square_m=0.03, seed=1)
    plane = render_checkerboards(cam, folder / "plane", prefix="plane",
                                 poses=[cam.plane_pose((-0.3, 0.75))], **FLIGHT_PLANE_BOARD)
    return cam, boards, plane


def _reprojection_px(truth, calibrated: CameraCalibration, uv: np.ndarray) -> np.ndarray:
    """How far (px) the calibrated lens puts the rays the true lens records at ``uv``."""
    rays = (truth.undistort(uv) - np.asarray(truth.principal)) / truth.focal_px
    K, D = calibrated.matrix, calibrated.distortion
    f = fisheye_factor(np.hypot(rays[:, 0], rays[:, 1]), D)[:, None]
    back = np.stack([K[0, 0] * rays[:, 0], K[1, 1] * rays[:, 1]], axis=1) * f + K[:2, 2]
    return np.hypot(*(back - uv).T)


def test_fisheye_calibration_recovers_the_lens(lens):
    """cv2.fisheye on 20 rendered boards: focal length within 0.1 %, principal point within
    0.5 px, and every ray out to 80 % of the way to the image's corners (where the boards
    reach) recorded within 0.5 px of where the true lens records it."""
    truth, boards, _ = lens
    cam, results = calibrate_camera(boards.paths, pattern=(9, 6), square_m=0.03,
                                    lens="fisheye")
    assert cam.lens == "fisheye" and all(r.found for r in results)
    assert cam.rms_reprojection_px < 0.1 and cam.boards_used == 20
    assert abs(cam.matrix[0, 0] / truth.focal_px - 1) < 1e-3
    assert abs(cam.matrix[1, 1] / truth.focal_px - 1) < 1e-3
    assert np.hypot(*(cam.matrix[:2, 2] - np.asarray(truth.principal))) < 0.5
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [truth.width_px, truth.height_px], (4000, 2))
    reach = np.hypot(*(uv - np.asarray(truth.principal)).T) / np.hypot(
        truth.width_px / 2, truth.height_px / 2)
    assert _reprojection_px(truth, cam, uv[reach < 0.8]).max() < 0.5
    # the pinhole model cannot describe it
    pinhole, _ = calibrate_camera(boards.paths, pattern=(9, 6), square_m=0.03)
    assert pinhole.rms_reprojection_px > 5 * cam.rms_reprojection_px


def test_fisheye_camera_file_maps_the_plane_in_metres(lens, tmp_path, capsys):
    """``analyse calibrate --lens fisheye --plane`` (a larger board lying in the plane:
    ``--plane-square-mm``): the camera file's lens and plane put points
    of the robot's plane over the flight's 0.8 × 1.3 m at each other's true distances within
    0.3 % (and 0.5 mm: one photo's pose tilts the plane by up to 0.15°, the lens's residual
    error at the board); the file reads back as the same fisheye."""
    truth, boards, plane = lens
    out = tmp_path / "flight_camera.toml"
    assert main(["calibrate", *map(str, boards.paths), "--pattern", "9x6", "--square-mm", "30",
                 "--lens", "fisheye", "--plane", str(plane.paths[0]), "--plane-square-mm",
                 "60", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "fisheye k1-k4" in printed and "marker plane from plane_00.png" in printed
    cam = load_camera(out)
    assert cam.lens == "fisheye" and cam.distortion.shape == (4,) and cam.has_plane
    gx, gy = np.meshgrid(np.linspace(-0.4, 0.4, 9), np.linspace(0.0, 1.3, 14))
    world = np.stack([gx.ravel(), gy.ravel()], axis=1)
    measured = cam.to_plane(truth.world_to_image(world))
    true_d = np.linalg.norm(world[:, None] - world[None], axis=2)
    got_d = np.linalg.norm(measured[:, None] - measured[None], axis=2)
    assert (np.abs(got_d - true_d) <= 3e-3 * true_d + 5e-4).all()


def test_fisheye_options_that_do_not_go_together(lens, tmp_path, capsys):
    """--full-distortion is a pinhole lens's: with --lens fisheye it is a usage error; an
    unknown lens is one too."""
    _, boards, _ = lens
    files = [str(p) for p in boards.paths[:6]]
    out = str(tmp_path / "c.toml")
    assert main(["calibrate", *files, "--pattern", "9x6", "--square-mm", "30", "--lens",
                 "fisheye", "--full-distortion", "-o", out]) == 2
    assert "a fisheye lens always has its four coefficients" in capsys.readouterr().err
    assert main(["calibrate", *files, "--pattern", "9x6", "--square-mm", "30", "--lens",
                 "wide", "-o", out]) == 2
    with pytest.raises(CalibrationError, match="unknown lens 'wide'"):
        calibrate_camera(boards.paths, pattern=(9, 6), square_m=0.03, lens="wide")


def test_fisheye_model_round_trip():
    """The renderer's fisheye (Camera.distort) is OpenCV's: its inverse, cv2.fisheye's
    undistortPoints, gives every pixel back within 1e-9 px, and a camera file of it reads back
    alike."""
    cam = flight_camera()
    rng = np.random.default_rng(1)
    uv = rng.uniform([0, 0], [cam.width_px, cam.height_px], (3000, 2))
    assert np.abs(cam.distort(cam.undistort(uv)) - uv).max() < 1e-9
    filed = CameraCalibration(cam.width_px, cam.height_px, cam.matrix, cam.distortion,
                              lens="fisheye")
    assert 'lens = "fisheye"' in filed.to_toml()
    assert np.abs(filed.undistort(uv) - cam.undistort(uv)).max() < 1e-9


REAL_FISHEYE = Path(__file__).parent / "data" / "opencv_fisheye"   # OpenCV's fisheye corners


def _views(path: Path) -> list[np.ndarray]:
    """The ``<image_K>`` blocks of an OpenCV FileStorage file, in order."""
    blocks = re.findall(r"<image_(\d+)>(.*?)</image_\1>", path.read_text(), re.S)
    return [np.array(text.split(), float) for _, text in sorted(blocks, key=lambda b: int(b[0]))]


def test_real_fisheye_corners_give_the_published_calibration():
    """The corners of a real fisheye's 34 checkerboard photos (OpenCV's test data): the
    program's fisheye solve gives OpenCV's published calibration of them: focal lengths and
    principal point within 1e-5 px (OpenCV 4's and 5's published values differ by 1.3e-5 px:
    where each stops iterating), k1–k4 within 1e-7, the RMS reprojection error within 1e-9
    px."""
    corners = [c.reshape(-1, 2) for c in _views(REAL_FISHEYE / "left.xml")]
    board = _views(REAL_FISHEYE / "object.xml")[0].reshape(-1, 3)
    assert len(corners) == 34 and all(c.shape == (48, 2) for c in corners)
    rms, K, D, *_ = solve_lens(board, corners, (1280, 800), lens="fisheye")
    assert abs(rms - 0.263782587133546) < 1e-9
    assert np.abs(K[[0, 1, 0, 1], [0, 1, 2, 2]] - [558.4780870585967, 560.5067667343917,
                                                   620.4585053962692, 381.9394122875291]
                  ).max() < 1e-5
    assert np.abs(D.ravel() - [-0.00146136, -0.00329847, 0.00605742, -0.00374201]).max() < 1e-7
