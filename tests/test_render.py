import json
import math
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from pipeline import columns as col
from pipeline.model.linkage import simulate
from pipeline.output import OWNER_FILE
from pipeline.pinhole import Camera
from pipeline.robot import Masses
from pipeline.synthetic import cache, clips
from pipeline.synthetic.boards import render_checkerboards
from pipeline.synthetic.clips import render_trial
from pipeline.synthetic.footage import centroid_errors
from pipeline.synthetic.motion import trial_motion
from pipeline.synthetic.raster import FrameRenderer, Scene, Sensor, default_camera

RELEASE = 30.37e-3


@pytest.fixture(scope="module")
def motion(demonstrator):
    return trial_motion(demonstrator, charged_angle_rad=math.radians(25), release_time_s=RELEASE,
                        end_time_s=0.2)


@pytest.mark.slow
def test_truth_takeoff_equals_the_linkage_model(tmp_path, demonstrator):
    truth = render_trial(demonstrator, tmp_path / "t.mp4", flight_frames=10, seed=0)
    model = simulate(demonstrator, charged_angle_rad=math.radians(25)).takeoff
    to = truth["takeoff"]
    assert truth["release_time_s"] == pytest.approx(RELEASE, abs=1e-15)
    assert to["time_s"] == pytest.approx(RELEASE + model.time_s, abs=1e-12)
    assert to["frame"] == pytest.approx(to["time_s"] * 1000.0)
    assert to["knee_angle_deg"] == pytest.approx(model.knee_angle_deg, abs=1e-9)
    assert to["com_vertical_velocity_mps"] == pytest.approx(model.com_vy_mps, rel=1e-12)
    assert truth["efficiency"] == pytest.approx(model.efficiency, rel=1e-12)
    saved = json.loads((tmp_path / "t.truth.json").read_text())
    assert saved["takeoff"] == to
    rows = pd.read_csv(tmp_path / "t.truth.csv")
    assert len(rows) == truth["frames"]
    # the per-frame truth is continuous through take-off
    k = int(math.floor(to["frame"]))
    assert rows["knee_angle_deg"].iloc[k] < to["knee_angle_deg"] < \
        rows["knee_angle_deg"].iloc[k + 1]
    assert (rows.loc[rows["phase"] != "flight", col.FOOT_Y] == 0).all()
    assert (tmp_path / "t.robot.toml").read_text() == demonstrator.to_toml()


def test_flight_conserves_energy(motion):
    f = motion.flight
    assert f is not None and len(f.stops_s) >= 1 and not f.landed
    t = np.linspace(f.t0, f.t_end, 4001)
    energy = f.energy(t, motion.charged_angle_rad)
    stored = motion.stance.stored_energy_J
    assert np.max(np.abs(energy / stored - 1.0)) < 1e-6
    # the elastic stop keeps the knees from passing each other
    assert motion.state(RELEASE + t)[col.KNEE_ANGLE].max() <= math.pi + 1e-9


def test_flight_centre_of_mass_is_ballistic(motion):
    t_to = motion.takeoff_time_s
    t = t_to + np.linspace(0.0, 0.1, 50)
    y, vy = motion.com(t)
    v0 = motion.stance.takeoff.com_vy_mps
    np.testing.assert_allclose(vy, v0 - 9.81 * (t - t_to), atol=1e-7)
    np.testing.assert_allclose(y, motion.stance.takeoff.com_height_m + v0 * (t - t_to)
                               - 0.5 * 9.81 * (t - t_to) ** 2, atol=1e-9)


@pytest.mark.parametrize("camera", [default_camera(),
                                    default_camera(k1=-0.15, roll_deg=3.0)],
                         ids=["pinhole", "distorted"])
def test_marker_centroids_match_truth_without_blur(motion, camera):
    r = FrameRenderer(motion, camera, sensor=Sensor(noise_sigma=0.0), scene=Scene())
    err = centroid_errors(r, range(0, 170, 3), "")
    assert len(err) > 200
    assert err.max() < 0.05


def test_blurred_centroids_match_exposure_averaged_truth(motion):
    r = FrameRenderer(motion, default_camera(), sensor=Sensor(noise_sigma=0.0, exposure_s=1e-3))
    err = centroid_errors(r, range(25, 170, 2), "_exp")
    assert len(err) > 200
    assert err.max() < 0.05
    # and the blur is real
    sharp = FrameRenderer(motion, default_camera(), sensor=Sensor(noise_sigma=0.0))
    img_sharp = sharp.render(75)[0]
    img_blur = r.render(75)[0]
    assert np.abs(img_sharp.astype(int) - img_blur.astype(int)).max() > 50


def test_rendering_is_seeded_and_deterministic(motion):
    a = FrameRenderer(motion, default_camera(), seed=5).render(60)[0]
    b = FrameRenderer(motion, default_camera(), seed=5).render(60)[0]
    c = FrameRenderer(motion, default_camera(), seed=6).render(60)[0]
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    noise = a.astype(float) - FrameRenderer(motion, default_camera(),
                                            sensor=Sensor(noise_sigma=0)).render(60)[0]
    assert noise.std() == pytest.approx(2.0, rel=0.1)


def test_a_trial_rendered_before_is_copied_from_the_cache(tmp_path, demonstrator, monkeypatch):
    """With the cache folder set, a second trial of the same parameters is the first's files,
    copied without rendering; another seed or name is a new entry; the key follows the
    renderer's own modules."""
    monkeypatch.setenv(cache.ENV, str(tmp_path / "cache"))
    first = render_trial(demonstrator, tmp_path / "a" / "t.mp4", n_frames=6, seed=1)
    assert len(list((tmp_path / "cache").iterdir())) == 1

    def not_rendered(*args, **kwargs):
        raise AssertionError("rendered again")

    with monkeypatch.context() as m:
        m.setattr(clips, "_render", not_rendered)
        again = render_trial(demonstrator, tmp_path / "b" / "t.mp4", n_frames=6, seed=1)
    assert again == first
    for name in clips.render_outputs(tmp_path / "a" / "t.mp4"):
        assert (tmp_path / "b" / name).read_bytes() == (tmp_path / "a" / name).read_bytes()
    render_trial(demonstrator, tmp_path / "a" / "t.mp4", n_frames=6, seed=2)   # replaces its own
    render_trial(demonstrator, tmp_path / "a" / "u.mp4", n_frames=6, seed=1)
    assert len(list((tmp_path / "cache").iterdir())) == 3
    package = Path(cache.__file__).parents[1]
    made_of = {p.relative_to(package).as_posix() for p in cache.source_files()}
    assert {"synthetic/raster.py", "synthetic/motion.py", "model/linkage.py", "robot.py",
            "pinhole.py", "synthetic/clips.py"} <= made_of
    assert "tracking.py" not in made_of and "synthetic/cache.py" in made_of


def test_container_rate_colour_and_image_folders(tmp_path, demonstrator):
    truth = render_trial(demonstrator, tmp_path / "c.avi", n_frames=12,
                         sensor=Sensor(container_fps=30.0, colour=True), seed=0)
    cap = cv2.VideoCapture(str(tmp_path / "c.avi"))
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(30.0)
    ok, frame = cap.read()
    assert ok and frame.shape == (480, 640, 3)
    assert truth["fps"] == 1000.0 and truth["container_fps"] == 30.0
    render_trial(demonstrator, tmp_path / "frames", n_frames=5, seed=0)
    names = sorted(p.name for p in (tmp_path / "frames").iterdir())
    assert names == [OWNER_FILE] + [f"frame_{i:06d}.png" for i in range(5)]   # the program's
    # no staging left behind; the ownership file lists what was written
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == [OWNER_FILE]


def test_distractors_are_drawn(motion):
    plain = FrameRenderer(motion, default_camera(), sensor=Sensor(noise_sigma=0)).render(10)[0]
    busy = FrameRenderer(motion, default_camera(), sensor=Sensor(noise_sigma=0),
                         scene=Scene(reflection_spot=True, timestamp=True))
    img = busy.render(10)[0]
    u, v = np.round(busy.reflection_px).astype(int)
    assert img[v, u] > 240 > plain[v, u]
    assert (img[4:20, 4:100] != plain[4:20, 4:100]).mean() > 0.5  # timestamp box


def test_dark_markers_on_light_backings(motion):
    r = FrameRenderer(motion, default_camera(), sensor=Sensor(noise_sigma=0),
                      scene=Scene(light_markers=False))
    img, row = r.render(0)
    u, v = round(row["B_x_px"]), round(row["B_y_px"])
    assert img[v, u] < 40 and img[v, u + int(r.marker_r) + 3] > 200


@pytest.mark.slow
def test_a_robot_that_never_takes_off(tmp_path, demonstrator):
    weak = demonstrator.replace(stiffness_per_knee_Nm_per_rad=0.05)
    truth = render_trial(weak, tmp_path / "w.mp4", n_frames=100, seed=0)
    assert not truth["took_off"] and "no take-off" in truth["no_takeoff_reason"]
    rows = pd.read_csv(tmp_path / "w.truth.csv")
    assert (rows[col.FOOT_Y] == 0).all() and rows["knee_angle_deg"].max() > 26
    foot_only = demonstrator.replace(masses_kg=Masses(0, 0, 0, 0, 0.2))
    with pytest.raises(ValueError, match="all of the mass is at the foot"):
        render_trial(foot_only, tmp_path / "f.mp4", n_frames=10)


def test_camera_mapping_round_trips():
    cam = Camera(640, 480, 500.0, (320.0, 440.0), focal_px=800.0, k1=-0.15, k2=0.02,
                 roll_deg=3.0)
    rng = np.random.default_rng(0)
    px = rng.uniform([0, 0], [640, 480], size=(500, 2))
    np.testing.assert_allclose(cam.distort(cam.undistort(px)), px, atol=1e-6)
    world = rng.uniform([-0.3, 0.0], [0.3, 0.8], size=(100, 2))
    np.testing.assert_allclose(cam.ideal_to_world(cam.world_to_ideal(world)), world, atol=1e-12)
    up = cam.world_to_ideal(np.array([[0.0, 0.1]]))[0] - np.array(cam.origin_px)
    assert math.degrees(math.atan2(-up[0], -up[1])) == pytest.approx(3.0)


@pytest.mark.slow
def test_checkerboards_have_exact_corners(tmp_path):
    cam = default_camera(k1=-0.15)
    boards = render_checkerboards(cam, tmp_path, n_images=3, seed=1, noise_sigma=1.0)
    assert len(boards.paths) == 3 and (tmp_path / "boards.truth.json").exists()
    for path, truth in zip(boards.paths, boards.image_points):
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        found, corners = cv2.findChessboardCorners(img, boards.pattern)
        assert found
        corners = cv2.cornerSubPix(img, corners, (7, 7), (-1, -1),
                                   (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4))
        c = corners.reshape(-1, 2)
        d = min(np.linalg.norm(c - truth, axis=1).mean(),
                np.linalg.norm(c[::-1] - truth, axis=1).mean())
        assert d < 0.1


@pytest.mark.slow
def test_shipped_samples_are_what_the_renderer_makes(tmp_path):
    from pathlib import Path

    from pipeline.synthetic.samples import SAMPLES, make_sample

    shipped = Path(__file__).resolve().parents[1] / "sample_videos"
    truth = make_sample(SAMPLES["demonstrator"], tmp_path)
    saved = json.loads((shipped / "demonstrator.truth.json").read_text())
    assert saved["takeoff"] == pytest.approx(truth["takeoff"])
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "demonstrator.truth.csv"),
                                  pd.read_csv(shipped / "demonstrator.truth.csv"))
    for name in SAMPLES:
        assert (shipped / f"{name}.mp4").stat().st_size > 100_000
        assert json.loads((shipped / f"{name}.truth.json").read_text())["took_off"]
    assert sum(p.stat().st_size for p in shipped.rglob("*") if p.is_file()) < 20e6
