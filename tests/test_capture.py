"""When each marker was imaged (:mod:`pipeline.capture`): a rolling shutter's rows and an
uneven capture clock, against closed-form motion sampled at the instants a camera images it."""

import numpy as np
import pytest

from pipeline.calibrate import CameraCalibration, load_camera
from pipeline.capture import RollingShutter, frames_at, marker_offsets, retimed
from pipeline.errors import CalibrationError
from pipeline.smoothing import smooth
from pipeline.synthetic.scenes import evaluate, scene_matrix

FPS = 1000.0
H = 768


def path_px(t):
    """A marker's height (px) that starts still, accelerates hard and flies (a smooth
    stand-in for a take-off: 0 → 6000 px/s over 50 ms, then −g at 1300 px/m)."""
    t = np.asarray(t, float)
    push = np.clip(t - 0.02, 0.0, 0.05)
    y = 600.0 - 6000.0 * push ** 3 / (3 * 0.05 ** 2)
    fly = np.clip(t - 0.07, 0.0, None)
    return y - 6000.0 * fly + 0.5 * 9.81 * 1300.0 * fly ** 2


def test_a_rolling_shutters_rows_are_timed_about_the_centre_row():
    top_down = RollingShutter(0.6e-3, "top-down")
    rows = np.array([0.0, H / 2 - 0.5, H - 1.0])
    np.testing.assert_allclose(top_down.row_offsets_s(rows, H),
                               [-(H / 2 - 0.5) / H * 0.6e-3, 0.0, (H / 2 - 0.5) / H * 0.6e-3])
    bottom_up = RollingShutter(0.6e-3, "bottom-up")
    np.testing.assert_allclose(bottom_up.row_offsets_s(rows, H),
                               -top_down.row_offsets_s(rows, H))
    with pytest.raises(ValueError, match="top-down or bottom-up"):
        RollingShutter(1e-3, "sideways")


def test_measurements_at_their_own_times_smooth_to_the_frames_times():
    """Measurements up to ±0.3 frame off their frames (noise 0.05 px): the smoother given
    their times finds the path at the frames' times within its sd; taken as at the frames,
    it is off by the motion over the offsets (up to 1.8 px here)."""
    rng = np.random.default_rng(1)
    n = 140
    k = np.arange(n)
    d = rng.uniform(-0.3, 0.3, n) / FPS
    z = path_px(k / FPS + d) + rng.normal(0, 0.05, n)
    truth = path_px(k / FPS)
    s = smooth(z, dt=1 / FPS, r=0.05 ** 2, offsets_s=d)
    miss = s.x[:, 0] - truth
    assert np.sqrt(np.mean(miss ** 2)) < 0.06      # the noise's level (the push's end is
    #                                                a jump of the acceleration)
    assert np.mean(np.abs(miss) < 3 * s.sd[:, 0]) > 0.97
    plain = smooth(z, dt=1 / FPS, r=0.05 ** 2)
    assert np.max(np.abs(plain.x[:, 0] - truth)) > 1.0
    with pytest.raises(ValueError, match="offsets_s"):
        smooth(z, dt=1 / FPS, r=0.05 ** 2, offsets_s=d[:-1])


def imaged(shutter: RollingShutter, frame_offsets, n, x_px=300.0, lead_s=0.0):
    """A marker's (x, y) as a camera with ``shutter`` images it in frames ``0..n-1`` (its
    row's time found by fixed-point iteration) and at the frames' times."""
    k = np.arange(n)
    t = k / FPS + frame_offsets
    y = path_px(t + lead_s)
    for _ in range(20):                    # the row a marker is on sets when it is imaged
        y = path_px(t + lead_s + shutter.row_offsets_s(y, H))
    return np.stack([np.full(n, x_px), y], axis=1), path_px(k / FPS + lead_s)


@pytest.mark.parametrize("direction", ["top-down", "bottom-up"])
def test_retimed_markers_are_where_they_were_at_their_frames_time(direction):
    """Two markers at different heights under a 0.9 ms rolling shutter and a capture clock
    jittered by 0.05 frame (noise 0.05 px): moved to their frames' times they are within the
    noise of the path there; as imaged, more than 2 px off."""
    rng = np.random.default_rng(2)
    n = 160
    shutter = RollingShutter(0.9e-3, direction)
    jitter = rng.normal(0, 0.05, n) / FPS
    first, truth_a = imaged(shutter, jitter, n)
    second, truth_b = imaged(shutter, jitter, n, x_px=320.0, lead_s=0.004)
    pos = np.stack([first, second], axis=1) + rng.normal(0, 0.05, (n, 2, 2))
    offsets = marker_offsets(pos, height=H, frame_offsets_s=jitter, shutter=shutter)
    moved = retimed(pos, offsets, FPS)
    truth = np.stack([truth_a, truth_b], axis=1)
    assert np.max(np.abs(pos[..., 1] - truth)) > 2.0
    miss = moved[..., 1] - truth
    assert np.sqrt(np.mean(miss ** 2)) < 0.06 and np.max(np.abs(miss)) < 0.25
    np.testing.assert_allclose(moved[..., 0], pos[..., 0], atol=1e-3)   # x still: kept


def bounce_px(t):
    """A marker's height (px), low in the frame, rising at 1500 px/s that turns back at
    0.12 s and falls at 1000 px/s (a knee at the legs' straight-pose stop: its velocity
    jumps)."""
    t = np.asarray(t, float)
    return 720.0 - 1500.0 * np.minimum(t, 0.12) + 1000.0 * np.clip(t - 0.12, 0.0, None)


@pytest.mark.parametrize("direction", ["top-down", "bottom-up"])
def test_a_velocity_jump_is_retimed_on_each_side_of_it(direction):
    """240 fps through a 3 ms rolling shutter (noise 0.05 px), the marker's velocity jumping
    at 0.12 s: given the frame of the jump, each side is moved by its own motion, every
    measurement within 0.2 px of the path at its frame's time (RMS within the noise); smoothed
    across the jump, the frames about it are moved by a share of the jump, half a pixel
    off."""
    fps, n = 240.0, 60
    rng = np.random.default_rng(3)
    shutter = RollingShutter(3e-3, direction)
    k = np.arange(n)
    y = bounce_px(k / fps)
    for _ in range(20):                    # the row a marker is on sets when it is imaged
        y = bounce_px(k / fps + shutter.row_offsets_s(y, H))
    pos = np.stack([np.full(n, 300.0), y], axis=1)[:, None, :] + rng.normal(0, 0.05, (n, 1, 2))
    offsets = marker_offsets(pos, height=H, shutter=shutter)
    truth = bounce_px(k / fps)
    jump = int(np.ceil(0.12 * fps))
    across = retimed(pos, offsets, fps)[:, 0, 1] - truth
    split = retimed(pos, offsets, fps, breaks=[jump])[:, 0, 1] - truth
    assert np.max(np.abs(across)) > 0.4
    assert np.max(np.abs(split)) < 0.2 and np.sqrt(np.mean(split ** 2)) < 0.07


def test_a_stretch_too_short_to_smooth_keeps_the_whole_tracks_move():
    """Breaks 5 frames apart: that stretch, too short to smooth on its own
    (``MIN_MEASURED``), is moved as the whole track moves it; a gap stays a gap, and the
    stretches long enough are moved on their own."""
    from pipeline.capture import MIN_MEASURED

    fps, n = 240.0, 60
    rng = np.random.default_rng(4)
    shutter = RollingShutter(3e-3, "top-down")
    k = np.arange(n)
    y = bounce_px(k / fps)
    pos = np.stack([np.full(n, 300.0), y], axis=1)[:, None, :] + rng.normal(0, 0.05, (n, 1, 2))
    pos[40:42] = np.nan                                  # a gap in the last stretch
    offsets = marker_offsets(pos, height=H, shutter=shutter)
    whole = retimed(pos, offsets, fps)
    short = (20, 20 + MIN_MEASURED // 2)
    split = retimed(pos, offsets, fps, breaks=short)
    np.testing.assert_array_equal(split[short[0]:short[1]], whole[short[0]:short[1]])
    assert np.isnan(split[40:42]).all() and np.isfinite(np.delete(split, [40, 41], 0)).all()
    assert not np.allclose(split[short[1]:, 0, 1], whole[short[1]:, 0, 1])


def test_frames_at_times_between_the_capture_times():
    assert frames_at(np.array([0.0105]), None, FPS)[0] == pytest.approx(10.5)
    off = np.array([0.0, 0.2, -0.1, 0.0]) / FPS      # frames at 0, 1.2, 1.9, 3 ms
    got = frames_at(np.array([0.0012, 0.00155, 0.0019, -0.001, 0.004]), off, FPS)
    np.testing.assert_allclose(got, [1.0, 1.5, 2.0, -1.0, 4.0])


def test_a_camera_file_gives_its_rolling_shutter(tmp_path):
    cam = CameraCalibration(640, 480, np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]]),
                            np.zeros(5), rolling_shutter=RollingShutter(2e-3, "bottom-up"))
    path = tmp_path / "c.toml"
    path.write_text(cam.to_toml())
    back = load_camera(path).rolling_shutter
    assert back.direction == "bottom-up" and back.readout_s == pytest.approx(2e-3)
    good = cam.to_toml().split("# the rolling shutter")[0]
    for extra, problem in (('readout = "top-down"\n', "readout needs rolling_shutter_ms"),
                           ("rolling_shutter_ms = -1\n", "rolling_shutter_ms must be"),
                           ('rolling_shutter_ms = 1\nreadout = "up"\n', "readout must be")):
        path.write_text(good + extra)
        with pytest.raises(CalibrationError, match=f"camera file {path}: {problem}"):
            load_camera(path)
    path.write_text(good + "rolling_shutter_ms = 1.5\n")
    assert load_camera(path).rolling_shutter == RollingShutter(1.5e-3, "top-down")


def rolling_tracks(readout_s: float, direction: str, fps: float = 1000.0):
    """A trial's joints as a camera of 640×400 at 1250 px/m with a rolling shutter images them
    (each marker at its row's time, noise 0.03 px), as tracks."""
    from pipeline.robot import load_robot
    from pipeline.synthetic.motion import trial_motion
    from pipeline.synthetic.raster import default_camera
    from pipeline.tracking import Tracks

    spec = load_robot()
    motion = trial_motion(spec, charged_angle_rad=np.radians(25.0), release_time_s=0.0304,
                          end_time_s=0.16)
    cam = default_camera(640, 400, scale_px_per_m=1250.0, focal_px=1350.0)
    n, shutter = 150, RollingShutter(readout_s, direction)
    t = np.arange(n) / 1000.0
    pos = cam.world_to_image(motion.joints_world(t).reshape(-1, 2)).reshape(n, 4, 2)
    for _ in range(15):                  # each marker at the time its row is read
        when = t[:, None] + shutter.row_offsets_s(pos[..., 1], 400)
        own = motion.joints_world(when.ravel()).reshape(n, 4, 4, 2)[:, range(4), range(4)]
        pos = cam.world_to_image(own.reshape(-1, 2)).reshape(n, 4, 2)
    pos = pos + np.random.default_rng(0).normal(0, 0.03, pos.shape)
    tracks = Tracks.from_rows(pos, np.full((n, 4), 50.0), fps=fps, width=640, height=400,
                              polarity=1, marker_radius_px=7.5, noise_sigma=2.0,
                              link_length_px=94.0)
    return spec, tracks


@pytest.mark.parametrize("direction", ["top-down", "bottom-up"])
def test_a_rolling_shutter_not_given_is_named_when_the_fall_is_not_free(direction):
    """Rows read over 0.8 ms: without the shutter the CoM does not fall freely, and the error
    names a rolling shutter read the right way over a range holding 0.8 ms (as one of the
    causes it lists: a frame rate 1.5 times too high is explained by a shutter too); with it
    given, the fall is free."""
    import dataclasses
    import warnings

    from pipeline.analysis import measure_tracks
    from pipeline.errors import FreeFallError

    spec, tracks = rolling_tracks(0.8e-3, direction)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(FreeFallError) as err:
            measure_tracks(tracks, "t.csv", spec)
        said = str(err.value)
        assert f"rolling shutter: the markers fall freely as if its rows were read {direction}" \
            in said and "--rolling-shutter-ms" in said
        lo, hi = (float(v) for v in said.split(f"read {direction} over ")[1].split(" ms")[0]
                  .split("–"))
        assert lo <= 0.8 <= hi
        given = dataclasses.replace(tracks, rolling_shutter=RollingShutter(0.8e-3, direction))
        fall = measure_tracks(given, "t.csv", spec).kinematics.flight_com_ay
        assert abs(fall.value + 9.81) < 3 * fall.sd + 0.3


def test_a_readout_slower_than_the_frame_interval_is_an_error():
    import dataclasses

    from pipeline.analysis import measure_tracks
    from pipeline.errors import MeasurementError

    spec, tracks = rolling_tracks(0.8e-3, "top-down")
    slow = dataclasses.replace(tracks, rolling_shutter=RollingShutter(5e-3, "top-down"))
    with pytest.raises(MeasurementError, match=r"reads its rows over 5 ms is slower than the "
                                               r"frame interval \(1 ms at 1000 fps\)"):
        measure_tracks(slow, "t.csv", spec)
    with pytest.raises(TypeError, match="readout_s is a number of seconds"):
        RollingShutter("0.5")


def test_the_flags_and_the_camera_file_each_give_what_they_name():
    """A readout time given keeps the camera file's order, an order given keeps its time;
    an order without any time is an error."""
    from pipeline.trial import TrialOptions

    cam = CameraCalibration(640, 480, np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]]),
                            np.zeros(5), rolling_shutter=RollingShutter(0.8e-3, "bottom-up"))
    plain = CameraCalibration(640, 480, cam.matrix, np.zeros(5))
    assert TrialOptions(rolling_shutter_ms=0.3).rolling_shutter(cam) == \
        RollingShutter(0.3e-3, "bottom-up")
    assert TrialOptions(readout="top-down").rolling_shutter(cam) == \
        RollingShutter(0.8e-3, "top-down")
    assert TrialOptions().rolling_shutter(cam) == cam.rolling_shutter
    assert TrialOptions(rolling_shutter_ms=1.0).rolling_shutter(None) == \
        RollingShutter(1e-3, "top-down")
    assert TrialOptions().rolling_shutter(plain) is None
    with pytest.raises(CalibrationError, match="--readout is the order of a rolling shutter"):
        TrialOptions(readout="bottom-up").rolling_shutter(plain)


ROLLING = [next(c for c in scene_matrix(44, seed=s) if c.kind == "rolling shutter")
           for s in (2, 7)]


@pytest.mark.slow
@pytest.mark.parametrize("case", ROLLING, ids=[f"{c.sensor.readout} {c.spec.knee_stop}"
                                               for c in ROLLING])
def test_a_clip_read_row_by_row_keeps_the_knees_through_their_meeting(tmp_path, case):
    """Rendered row by row (0.6–0.7 ms top-down, each row exposed about its own time), the
    shutter given as --rolling-shutter-ms gives it: every marker within the scene matrix's
    targets through the knees' meeting in flight (the knees placed by B and F moved to their
    row's time: B and F are read a third of a millisecond apart, which near the straight pose
    moves the knees the links put by many pixels), and the take-off within its targets."""
    errors = evaluate(case, tmp_path)
    assert errors.shortfalls("markers") == [] and errors.shortfalls("events") == []
    assert errors.swapped == 0


@pytest.mark.slow
@pytest.mark.parametrize("look", [0, 1])
def test_a_clip_captured_off_an_even_clock_is_timed_by_its_timestamps(tmp_path, look):
    """Rendered with each frame captured off the even clock (sd 0.06 ms, H.264 through PyAV,
    the capture times its timestamps): it is said, and the take-off is within the scene
    matrix's targets and 3 reported sd."""
    import dataclasses

    case = scene_matrix(2, seed=11)[look]
    case = dataclasses.replace(case, name=f"jitter{look}", codec="x264", crf=12,
                               sensor=dataclasses.replace(case.sensor, jitter_s=0.06e-3))
    errors = evaluate(case, tmp_path)
    assert errors.shortfalls("markers") == [] and errors.shortfalls("events") == []
    to = errors.takeoff
    for error, sd in ((to.frame, to.frame_sd), (to.angle_deg, to.angle_sd_deg),
                      (to.velocity_percent, to.velocity_sd_percent),
                      (to.efficiency, to.efficiency_sd)):
        assert abs(error) <= 3 * sd
    assert len(errors.warnings) == 1 and "captured at uneven times" in errors.warnings[0]


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
def test_a_phone_clips_take_off_is_within_its_sd_through_the_legs_stops(tmp_path, seed):
    """The scene matrix's phone scenes (240 fps colour H.264, a 2.9–3.6 ms rolling shutter,
    capture jitter of sd 0.17–0.25 ms), whose knees meet at the legs' straight-pose stop a
    few frames after the take-off: the take-off's instant, knee angle, CoM velocity and
    efficiency each within 3 reported sd of the truth, and the spec said to fit. Each seed
    caught one thing: one smoother across the stops (seed 0: the instant 4.8 sd early); the
    knee angle's rate read from the stance side alone (seed 2: 0.28° low, 4.5 sd); and on
    seed 4, the undamped fit started from the damped one landing on its stiffness bound (the
    instant 0.16 frame late, 3° high), and the last flight frames' leverage taken as
    precision (a false "spec does not fit")."""
    case = scene_matrix(seed=seed)[24]
    assert case.kind == "phone, 240 fps"
    errors = evaluate(case, tmp_path)
    to = errors.takeoff
    for error, sd in ((to.frame, to.frame_sd), (to.angle_deg, to.angle_sd_deg),
                      (to.velocity_percent, to.velocity_sd_percent),
                      (to.efficiency, to.efficiency_sd)):
        assert abs(error) <= 3 * sd
    assert not any("does not fit" in w for w in errors.warnings)
