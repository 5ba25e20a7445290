"""The flight camera: a fisheye lens calibrated from rendered boards, and the flight measured
from clips rendered through it with exact truth (the CoM flying with quadratic air drag)."""

import html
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


# ------------------------------------------------------------------------------------------
# the flight
# ------------------------------------------------------------------------------------------
FLIGHTS = {
    # fps, exposure (s), marker diameter (px), charged knee angle (°), drag shortfall, tumble
    "f120": dict(fps=120.0, exposure_s=1 / 480, marker_px=9.0, charged_deg=50.0,
                 shortfall=0.02, tumble_degps=0.0, seed=0),
    "f240": dict(fps=240.0, exposure_s=1 / 240, marker_px=6.0, charged_deg=45.0,
                 shortfall=0.01, tumble_degps=0.0, seed=1),
    "tumbling": dict(fps=120.0, exposure_s=1 / 240, marker_px=12.0, charged_deg=55.0,
                     shortfall=0.03, tumble_degps=200.0, seed=2),
}
"""Flight clips through the flight camera's fisheye (1280×720, the robot 130 px tall): 120 and
240 fps, exposures of 1/480–1/240 s, markers of 6–12 px, the CoM's apex 1–3 % short of v²/2g
by air drag, one robot tumbling at 200°/s."""


def render(folder: Path, name: str) -> dict:
    from pipeline.robot import load_robot
    from pipeline.synthetic.flight import render_flight
    from pipeline.synthetic.raster import Scene, Sensor

    look = FLIGHTS[name]
    return render_flight(load_robot(None), folder / f"{name}.mp4",
                         sensor=Sensor(fps=look["fps"], exposure_s=look["exposure_s"]),
                         scene=Scene(marker_diameter_px=look["marker_px"], backing_ratio=1.8),
                         charged_angle_rad=math.radians(look["charged_deg"]),
                         shortfall=look["shortfall"], tumble_degps=look["tumble_degps"],
                         seed=look["seed"])


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    folder = tmp_path_factory.mktemp("flights")
    return folder, {name: render(folder, name) for name in FLIGHTS}


@pytest.fixture(scope="module")
def flight_camera_file(lens, tmp_path_factory) -> Path:
    """The flight camera's file, calibrated from the rendered boards and plane photo."""
    _, boards, plane = lens
    out = tmp_path_factory.mktemp("camera") / "flight_camera.toml"
    assert main(["calibrate", *map(str, boards.paths), "--pattern", "9x6", "--square-mm", "30",
                 "--lens", "fisheye", "--plane", str(plane.paths[0]), "--plane-square-mm",
                 "60", "-o", str(out)]) == 0
    return out


def test_the_rendered_flight_is_the_drag_law():
    """The renderer's CoM flies as ``r̈ = −g − k|v|v``: straight up, its apex is the closed
    form ``ln(1 + k v²/g) / 2k`` (within 1e-7 relative), the shortfall asked for."""
    from pipeline.robot import load_robot
    from pipeline.synthetic.flight import FlightMotion, drag_for_shortfall, flight_truth
    from pipeline.synthetic.motion import trial_motion

    base = trial_motion(load_robot(None), charged_angle_rad=math.radians(50.0),
                        release_time_s=0.01, end_time_s=0.8)
    v = float(base.com_world([base.takeoff_time_s])["vy"][0])
    for shortfall in (0.01, 0.03):
        k = drag_for_shortfall(v, shortfall)
        motion = FlightMotion(**{f: getattr(base, f) for f in base.__dataclass_fields__},
                              drag_per_m=k)
        truth = flight_truth(motion)
        closed = math.log1p(k * v * v / G_MPS2) / (2 * k)
        assert truth["com_apex_gain_m"] == pytest.approx(closed, rel=1e-7)
        assert truth["apex_gain_shortfall_m"] / truth["predicted_com_apex_gain_m"] == \
            pytest.approx(shortfall, rel=1e-6)


@pytest.mark.parametrize("name", list(FLIGHTS))
def test_the_flight_measured_through_a_calibrated_fisheye(flights, flight_camera_file, name,
                                                          tmp_path, capsys):
    """``analyse flight CLIP --camera`` on each rendered flight, the camera file calibrated from
    rendered boards: the apex of B's ground clearance within 0.5 % and 3 sd, its time within
    5 ms, the CoM's rise within 0.5 % and 3 sd, the flight's gravity within 1 %, a tumble's
    rate within 1 %; the outputs written, the summary as its schema says."""
    import jsonschema
    import pandas as pd

    from pipeline.schema import FLIGHT_SCHEMA_FILE, shipped_schema

    folder, truths = flights
    truth = truths[name]["flight"]
    assert 0.01 <= truth["apex_gain_shortfall_m"] / truth["predicted_com_apex_gain_m"] <= 0.03
    out = tmp_path / "results"
    assert main(["flight", str(folder / f"{name}.mp4"), "--camera", str(flight_camera_file),
                 "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "flight apex     B" in captured.out and "warning" not in captured.err
    data = json.loads((out / name / "summary.json").read_text())
    jsonschema.validate(data, shipped_schema(FLIGHT_SCHEMA_FILE))
    f = data["flight"]
    err = f["top_apex_clearance_m"] - truth["top_apex_clearance_m"]
    assert abs(err) < 0.005 * truth["top_apex_clearance_m"]
    assert abs(err) < 3 * f["top_apex_clearance_sd_m"]
    assert abs(f["top_apex_time_s"] - truth["top_apex_time_s"]) < 5e-3
    gain = f["com_apex_gain_m"] - truth["com_apex_gain_m"]
    assert abs(gain) < 0.005 * truth["com_apex_gain_m"] and abs(gain) < 3 * f["com_apex_gain_sd_m"]
    assert abs(f["gravity_mps2"] / G_MPS2 - 1) < 0.01
    if truth["rotation_rate_degps"]:
        assert f["rotation_rate_degps"] == pytest.approx(truth["rotation_rate_degps"], rel=0.01)
    else:
        assert abs(f["rotation_rate_degps"]) < 1.0
    table = pd.read_csv(out / name / "flight.csv")
    assert {"t_s", "time_after_takeoff_s", "B_y_m", "com_y_m", "com_y_fit_m"} <= set(table)
    assert (out / name / "flight.png").stat().st_size > 10_000
    assert "apex of B's ground clearance" in html.unescape((out / name / "report.html")
                                                           .read_text())


def test_a_fisheye_clip_without_its_lens_fails_the_gravity_check(flights, tmp_path, capsys):
    """Without the camera file the fisheye's image is taken as undistorted and scaled by the
    standing robot: the flight's gravity comes out percents off 9.81 m/s², and the run says to
    check the scale (the lens) and the frame rate."""
    folder, _ = flights
    assert main(["flight", str(folder / "f120.mp4"), "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().err
    g = json.loads((tmp_path / "f120" / "summary.json").read_text())["flight"]["gravity_mps2"]
    assert abs(g / G_MPS2 - 1) > 0.01
    assert "check the scale (the camera file, with a fisheye's lens" in printed


@pytest.mark.parametrize("extra, message", [
    (["--robot", "calibration/demonstrator_markers.toml"], "not a markers robot"),
    (["--robot", "calibration/prismatic_hopper.toml"], "not a prismatic robot"),
    (["--points", "B=1,2 F=3,4"], "give each of the robot's markers (B, A, D, F) once"),
    (["--markers", "quadrant"], "a flight clip's markers are light or dark discs"),
])
def test_flight_inputs_it_cannot_measure(flights, tmp_path, capsys, extra, message):
    folder, _ = flights
    code = main(["flight", str(folder / "f120.mp4"), "--out", str(tmp_path), *extra])
    assert code in (1, 2)
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "f120").exists()


def test_a_flight_result_never_replaces_its_clip(flights, capsys):
    folder, _ = flights
    clip = folder / "f120.mp4"
    before = clip.stat().st_size
    assert main(["flight", str(clip), "--out", str(folder), "--name", "f120.mp4"]) == 1
    assert "f120.mp4" in capsys.readouterr().err and clip.stat().st_size == before


# ------------------------------------------------------------------------------------------
# one jump from both cameras
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def both_cameras(tmp_path_factory):
    """One jump (charged to 50°, its CoM's apex 2 % short of v²/2g by drag) filmed by the
    high-speed camera (1000 fps, 400×480) and by the flight camera (120 fps, the fisheye),
    each clip on its own clock."""
    from pipeline.robot import load_robot
    from pipeline.synthetic.clips import render_trial
    from pipeline.synthetic.flight import render_flight
    from pipeline.synthetic.raster import Sensor, default_camera

    folder = tmp_path_factory.mktemp("both")
    spec = load_robot(None)

    def jump(name: str, charged_deg: float, seed: int) -> tuple[dict, dict]:
        charged = math.radians(charged_deg)
        high = render_trial(spec, folder / f"{name}.mp4", charged_angle_rad=charged,
                            camera=default_camera(400, 480, scale_px_per_m=450.0,
                                                  focal_px=800.0),
                            sensor=Sensor(fps=1000.0, exposure_s=2e-4), drag_shortfall=0.02,
                            flight_frames=60, seed=seed)
        flight = render_flight(spec, folder / f"{name}_flight.mp4", charged_angle_rad=charged,
                               shortfall=0.02, seed=seed + 1)
        return high, flight

    high, flight = jump("jump", 50.0, 4)
    jump("jump2", 55.0, 6)                     # a second jump, for a batch of two
    return folder, high, flight


def test_one_jump_from_both_cameras(both_cameras, flight_camera_file, tmp_path, capsys):
    """``analyse JUMP --flight FLIGHT --flight-camera C``: the flight camera's drag put into
    the high-speed clip's early flight gives its take-off velocity within 2 sd of the truth
    (without it, the free fall is 3-4 % off and it warns); the measured rise's shortfall from
    the predicted v²/2g (2 % of it, by drag) within its sd of the truth; the clips' clocks
    aligned by the take-off within 1 ms; the flight in the summary (as the schema says), the
    terminal, the report, flight.csv and flight.png."""
    import jsonschema

    from pipeline.schema import shipped_schema

    folder, high, flight = both_cameras
    out = tmp_path / "results"
    assert main([str(folder / "jump.mp4"), "--flight", str(folder / "jump_flight.mp4"),
                 "--flight-camera", str(flight_camera_file), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "short by" in captured.out and "off free fall" not in captured.err
    data = json.loads((out / "jump" / "summary.json").read_text())
    jsonschema.validate(data, shipped_schema())
    v = data["takeoff"]["com_vertical_velocity_mps"]
    truth_v = high["takeoff"]["com_vertical_velocity_mps"]
    assert abs(v - truth_v) < 2 * data["takeoff"]["com_vertical_velocity_sd_mps"]
    f, t = data["flight"], flight["flight"]
    short_truth = high["jump_height_m"] - t["com_apex_gain_m"]
    assert abs(f["apex_gain_shortfall_m"] - short_truth) < f["apex_gain_shortfall_sd_m"]
    assert f["predicted_com_apex_gain_m"] == pytest.approx(data["jump_height_m"])
    offset = t["takeoff_time_s"] - high["takeoff"]["time_s"]
    assert abs(f["clock_offset_s"] - offset) < 1e-3
    assert (out / "jump" / "flight.csv").is_file() and (out / "jump" / "flight.png").is_file()
    report = html.unescape((out / "jump" / "report.html").read_text())
    assert "The flight (the flight camera)" in report and "shortfall of the measured rise" in report
    # the same clip alone: its early flight, slowed by the drag, is no free fall
    assert main([str(folder / "jump.mp4"), "--out", str(tmp_path / "alone")]) == 0
    assert "off free fall" in capsys.readouterr().err


def test_a_batch_of_jumps_with_their_flights(both_cameras, flight_camera_file, tmp_path,
                                             capsys):
    """A manifest's trials with ``flight`` and ``flight_camera``: each trial's flight in
    batch_summary.csv, the group's mean ± sd of the apex in batch_groups.csv, the terminal
    and the batch report."""
    import pandas as pd

    folder, _, _ = both_cameras
    manifest = tmp_path / "trials.toml"
    manifest.write_text(
        f'[defaults]\nflight_camera = "{flight_camera_file}"\nlabel = "drag"\n'
        + "".join(f'[[trial]]\nvideo = "{folder / f"{n}.mp4"}"\n'
                  f'flight = "{folder / f"{n}_flight.mp4"}"\n' for n in ("jump", "jump2")))
    out = tmp_path / "batch"
    assert main(["--manifest", str(manifest), "--out", str(out), "--jobs", "1"]) == 0
    assert "flight apex of B" in capsys.readouterr().out
    table = pd.read_csv(out / "batch_summary.csv")
    groups = pd.read_csv(out / "batch_groups.csv")
    assert table["flight.top_apex_clearance_m"].notna().all()
    assert groups["flight.top_apex_clearance_m.mean"].iloc[0] == pytest.approx(
        table["flight.top_apex_clearance_m"].mean())
    assert "flight apex of B (ground clearance)" in html.unescape(
        (out / "batch_report.html").read_text())


@pytest.mark.parametrize("argv, message", [
    (["{jump}", "{jump}", "--flight", "{flight}"], "--flight is one jump's flight clip"),
    (["{jump}", "--flight-camera", "{camera}"], "give --flight too"),
])
def test_flight_options_that_do_not_go_together(both_cameras, flight_camera_file, tmp_path,
                                                capsys, argv, message):
    folder, _, _ = both_cameras
    names = {"jump": str(folder / "jump.mp4"), "flight": str(folder / "jump_flight.mp4"),
             "camera": str(flight_camera_file)}
    assert main([a.format(**names) for a in argv] + ["--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_a_manifest_flight_camera_needs_its_flight(tmp_path):
    """A trial's flight camera file needs its flight clip; a default one goes to the trials
    that have a flight clip; a flight clip is one jump's, never a default."""
    from pipeline.manifest import ManifestError, load_manifest

    manifest = tmp_path / "m.toml"
    manifest.write_text('[[trial]]\nvideo = "a.mp4"\nflight_camera = "c.toml"\n')
    with pytest.raises(ManifestError, match="'flight_camera' is the file of the 'flight'"):
        load_manifest(manifest)
    manifest.write_text('[defaults]\nflight_camera = "c.toml"\n[[trial]]\nvideo = "a.mp4"\n'
                        'flight = "f.mp4"\n[[trial]]\nvideo = "b.mp4"\n')
    with_flight, without = load_manifest(manifest)
    assert with_flight.flight == (tmp_path / "f.mp4").absolute()
    assert with_flight.flight_camera == (tmp_path / "c.toml").absolute()
    assert without.flight is None and without.flight_camera is None
    manifest.write_text('[defaults]\nflight = "f.mp4"\n[[trial]]\nvideo = "a.mp4"\n')
    with pytest.raises(ManifestError, match="unknown key 'flight'"):
        load_manifest(manifest)


def test_a_flight_that_misreads_gravity_leaves_the_take_off_alone(both_cameras, tmp_path,
                                                                  capsys):
    """The flight clip through its fisheye without the camera file falls percents off 9.81
    m/s²: its drag is not put into the high-speed clip's take-off velocity, and the run says
    so (the take-off is then the high-speed clip's alone)."""
    folder, _, _ = both_cameras
    assert main([str(folder / "jump.mp4"), "--flight", str(folder / "jump_flight.mp4"),
                 "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "is not put into the high-speed clip's take-off velocity" in err
    assert main([str(folder / "jump.mp4"), "--out", str(tmp_path / "b")]) == 0
    a, b = (json.loads((tmp_path / x / "jump" / "summary.json").read_text())["takeoff"]
            for x in "ab")
    assert a["com_vertical_velocity_mps"] == b["com_vertical_velocity_mps"]


def test_a_flight_clip_that_is_no_file_is_refused_before_reading(both_cameras, tmp_path,
                                                                 capsys):
    import os

    folder, _, _ = both_cameras
    fifo = tmp_path / "flight.mp4"
    os.mkfifo(fifo)
    assert main([str(folder / "jump.mp4"), "--flight", str(fifo), "--out",
                 str(tmp_path / "out")]) == 1
    assert "flight.mp4" in capsys.readouterr().err


def test_a_flight_clip_that_ends_before_the_apex_is_refused(flights, tmp_path, capsys):
    """A clip that shows the take-off but not the apex (the high-speed sample, 45 ms of
    flight) is an error naming it, not an apex extrapolated; nothing is written."""
    clip = Path(__file__).resolve().parents[1] / "sample_videos" / "demonstrator.mp4"
    assert main(["flight", str(clip), "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "before the apex" in err and "demonstrator.mp4" in err
    assert not (tmp_path / "demonstrator").exists()


def test_points_give_the_standing_robot(flights, tmp_path, capsys):
    """``--points`` with the robot's four markers in the first frame (as the truth has them)
    measures the same flight as the automatic search."""
    import pandas as pd

    folder, truths = flights
    first = pd.read_csv(folder / "f120.truth.csv").iloc[0]
    given = " ".join(f"{j}={first[f'{j}_x_px']:.2f},{first[f'{j}_y_px']:.2f}" for j in "BADF")
    assert main(["flight", str(folder / "f120.mp4"), "--points", given, "--out",
                 str(tmp_path / "a")]) == 0
    assert main(["flight", str(folder / "f120.mp4"), "--out", str(tmp_path / "b")]) == 0
    a, b = (json.loads((tmp_path / x / "f120" / "summary.json").read_text())["flight"]
            for x in "ab")
    assert a["top_apex_clearance_m"] == pytest.approx(b["top_apex_clearance_m"], abs=2e-4)
