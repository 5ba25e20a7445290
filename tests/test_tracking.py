import math

import cv2
import numpy as np
import pandas as pd
import pytest

from pipeline import columns as col
from pipeline.errors import TrackingError, VideoError
from pipeline.frames.video import open_video
from pipeline.pinhole import Camera
from pipeline.synthetic.motion import trial_motion
from pipeline.synthetic.raster import FrameRenderer, RenderedClip, Scene, Sensor, default_camera
from pipeline.tracking import EXPOSURE_SAMPLES, TRACK_COLUMNS, Tracking, track
from pipeline.watchers import LIFT_PX, Crops, Overlay, crop_box


@pytest.fixture(scope="module")
def motion(demonstrator):
    return trial_motion(demonstrator, charged_angle_rad=math.radians(25),
                        release_time_s=30.37e-3, end_time_s=0.2)


def errors_by_phase(tracks, truth, suffix="_exp"):
    pos = tracks.positions()
    phase = truth["phase"].to_numpy()
    out = {}
    for p in ("hold", "acceleration", "flight"):
        e = []
        for k, j in enumerate(col.JOINTS):
            d = np.hypot(pos[:, k, 0] - truth[f"{j}_x_px{suffix}"],
                         pos[:, k, 1] - truth[f"{j}_y_px{suffix}"])[phase == p]
            e.append(d[np.isfinite(d)])
        out[p] = np.concatenate(e)
    return out


@pytest.mark.slow
def test_accuracy_with_noise_and_blur(motion):
    """RMS ≤ 0.05 px on still frames (σ = 2) and ≤ 0.15 px in the acceleration phase and
    the flight (1 ms exposure): the scene matrix's targets (``tests/test_scenes.py``)."""
    static = RenderedClip(FrameRenderer(motion, default_camera(), seed=3,
                                        sensor=Sensor(noise_sigma=2.0)), 30)
    err = errors_by_phase(track(static), static.truth, suffix="")
    assert len(err["hold"]) == 120
    assert np.sqrt(np.mean(err["hold"] ** 2)) <= 0.05
    blurred = RenderedClip(FrameRenderer(motion, default_camera(), seed=4,
                                         sensor=Sensor(noise_sigma=2.0, exposure_s=1e-3)), 160)
    tracks = track(blurred)
    err = errors_by_phase(tracks, blurred.truth)
    assert len(err["acceleration"]) == 4 * 48
    assert np.sqrt(np.mean(err["acceleration"] ** 2)) <= 0.15
    assert np.sqrt(np.mean(err["flight"] ** 2)) <= 0.15
    assert tracks.noise_sigma == pytest.approx(2.0, rel=0.15)
    assert tracks.polarity == 1 and tracks.marker_radius_px == pytest.approx(6.0, rel=0.05)
    # the exposure from the markers' smear: 1 ms at 1000 frames/s is one frame interval
    assert tracks.exposure_samples == EXPOSURE_SAMPLES
    assert tracks.exposure_frames == pytest.approx(1.0, rel=0.1)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["demonstrator", "payload", "distorted"])
def test_sample_videos_no_identity_swap(samples, name):
    truth = pd.read_csv(samples / f"{name}.truth.csv")
    with open_video(samples / f"{name}.mp4", fps=1000.0) as v:
        tracks = track(v)
    assert list(tracks.table.columns) == list(TRACK_COLUMNS)
    assert tracks.n_frames == len(truth)
    err = errors_by_phase(tracks, truth)
    everything = np.concatenate(list(err.values()))
    assert everything.max() < 0.5          # a swapped or wrong blob would be tens of px off
    assert np.sqrt(np.mean(everything ** 2)) < 0.05
    pos = tracks.positions()
    assert np.isfinite(pos[:, [0, 3]]).all()      # B and F never lost
    # knee gaps only where the knees come close (legs straight in flight), and never lost
    apart = np.hypot(truth["A_x_px"] - truth["D_x_px"], truth["A_y_px"] - truth["D_y_px"])
    missing = ~np.isfinite(pos[:, 1, 0])
    assert missing.any() and (apart[missing] < 30).all()
    assert not tracks.lost
    assert all(reason.startswith("merged") for m, a, b, reason in tracks.gaps)
    if name == "payload":
        assert tracks.polarity == -1   # dark markers, with a reflection spot and a timestamp


@pytest.mark.slow
def test_distractors_do_not_capture_a_marker(motion):
    scene = Scene(reflection_spot=True, timestamp=True)
    clip = RenderedClip(FrameRenderer(motion, default_camera(), scene=scene, seed=5,
                                      sensor=Sensor(exposure_s=1e-3)), 160)
    tracks = track(clip)
    everything = np.concatenate(list(errors_by_phase(tracks, clip.truth).values()))
    assert everything.max() < 0.5


def test_marker_leaving_the_view_is_lost_with_its_frame(motion):
    # a tight view: the body flies out of the top of the image during the flight
    cam = Camera(640, 300, 450.0, (319.5, 280.0), focal_px=800.0)
    clip = RenderedClip(FrameRenderer(motion, cam, seed=6), 170)
    tracks = track(clip)
    truth = clip.truth
    assert "B" in tracks.lost
    # lost once its marker window reaches the image edge, and before it leaves the image
    near_edge = truth.index[truth["B_y_px"] < 2 * 12][0]
    out_of_view = truth.index[truth["B_y_px"] < 0][0]
    assert near_edge <= tracks.lost["B"] <= out_of_view
    assert any(m == "B" and reason.startswith("lost") for m, _, _, reason in tracks.gaps)
    assert np.isnan(tracks.positions()[tracks.lost["B"]:, 0]).all()


def test_no_markers_is_a_tracking_error(tmp_path, motion):
    cam = Camera(640, 480, 450.0, (-2000.0, -2000.0), focal_px=800.0)  # robot out of view
    clip = RenderedClip(FrameRenderer(motion, cam, seed=0), 5, name=str(tmp_path / "x.mp4"))
    with pytest.raises(TrackingError, match=r"x.mp4: no four markers"):
        track(clip)


def test_overlay_is_written_only_on_success(tmp_path, samples):
    out = tmp_path / "overlay.mp4"
    with open_video(samples / "demonstrator.mp4") as v:
        tracking = Tracking(v, stop=40)
        with Overlay(out, tracking) as overlay:
            tracking.run(overlay)
    with open_video(out) as ov:
        assert ov.count_frames() == 40
    assert not list(tmp_path.glob(".*partial*"))
    bad = tmp_path / "bad.mp4"
    bad.write_bytes((samples / "demonstrator.mp4").read_bytes()[:100_000] + b"\0" * 1000)
    with pytest.raises(VideoError, match="bad.mp4"):
        with open_video(bad) as v:
            tracking = Tracking(v)
            with Overlay(tmp_path / "never.mp4", tracking) as overlay:
                tracking.run(overlay)
    assert not (tmp_path / "never.mp4").exists() and not list(tmp_path.glob(".*partial*"))


def test_the_tracker_streams_rows_to_its_consumers(samples):
    """Frames in, positions out: every frame's row reaches each consumer in order and the
    tracks are those rows; the crops kept for the report cover the robot's region from just
    before it moves to 20 frames after the foot's lift, every other frame, and every frame
    from 8 before the lift to 8 after."""
    seen = []
    with open_video(samples / "demonstrator.mp4") as v:
        tracking = Tracking(v)
        crops = Crops(tracking, window=20)
        tracks = tracking.run(lambda row: seen.append((row.index, row.positions.copy())),
                              crops)
    assert [k for k, _ in seen] == list(range(tracks.n_frames))
    np.testing.assert_array_equal(np.array([p for _, p in seen]), tracks.positions())
    kept = crops.crops()
    lift = crops.lift_at
    foot = tracks.positions()[:, 3, 1]
    assert lift is not None and foot[0] - foot[lift] > LIFT_PX >= foot[0] - foot[lift - 1]
    even = sorted(k for k in kept.images if k % 2 == 0)
    assert even == list(range(even[0], lift + 21, 2)) and even[0] < crops.moving_at <= even[5]
    assert {k for k in kept.images if k % 2} == {k for k in range(lift - 8, lift + 9) if k % 2}
    x0, y0, x1, y1 = crop_box(tracking)
    assert kept.origin == (x0, y0)
    assert all(img.shape == (y1 - y0, x1 - x0) for img in kept.images.values())


def test_known_polarity_and_diameter(samples):
    """Given polarity and diameter, the search looks for those; the radius is then
    measured."""
    with open_video(samples / "demonstrator.mp4") as v:
        tracks = track(v, polarity=1, marker_diameter_px=12.0, stop=30)
    assert tracks.marker_radius_px == pytest.approx(6.0, rel=0.02) and tracks.n_frames == 30


@pytest.mark.slow
def test_knees_that_pass_each_other_keep_their_identity(demonstrator):
    """Without a knee stop the legs straighten and cross in flight; the knees, hidden by
    each other while they meet, come back each on the side it was heading to."""
    spec = demonstrator.replace(knee_stop=False)
    motion = trial_motion(spec, charged_angle_rad=math.radians(25), release_time_s=20e-3,
                          end_time_s=0.14)
    clip = RenderedClip(FrameRenderer(motion, default_camera(), seed=8,
                                      sensor=Sensor(exposure_s=0.5e-3)), 130)
    tracks = track(clip, knees_pass=True)
    truth = clip.truth
    crossed = np.flatnonzero(truth["A_x_px"] > truth["D_x_px"])
    assert len(crossed) > 20                              # A is right of D after they pass
    err = errors_by_phase(tracks, truth)
    assert np.concatenate(list(err.values())).max() < 0.5
    assert np.isfinite(tracks.positions()[crossed[-1], 1:3]).all()
    # a tracker told the knees stop at the straight pose takes the mirror image: swapped
    swapped = errors_by_phase(track(clip, knees_pass=False), truth)["flight"]
    assert swapped.max() > 10.0


def _hidden(clip, x, y, radius, first, last):
    """``clip`` as a video source whose frames ``first``..``last`` have a disc of the
    frame's median grey over ``(x, y)``."""
    from pipeline.frames.video import VideoSource

    class Source(VideoSource):
        backend = "render"

        def __init__(self):
            super().__init__(clip.path, None)
            self.width, self.height = clip.width, clip.height
            self.container_fps, self.claimed_frames = clip.container_fps, clip.claimed_frames

        def _decode(self):
            for i, (_, frame) in enumerate(clip.frames()):
                frame = np.array(frame)
                if first <= i <= last:
                    cv2.circle(frame, (int(round(x)), int(round(y))), radius,
                               int(np.median(frame)), -1)
                yield frame

    return Source()


def test_a_joint_not_found_in_the_first_frames_is_an_error(motion, tmp_path):
    """Tracking refuses what is not the robot: the foot marker found in the first frame but
    hidden in the next four is an error naming it (``analyse track`` reports it, exit 1)."""
    clip = RenderedClip(FrameRenderer(motion, default_camera(), seed=9), 20,
                        name=str(tmp_path / "hidden.mp4"))
    _, first = clip.renderer.render(0)
    with pytest.raises(TrackingError, match=r"hidden.mp4: marker F is not found in the first "
                                            r"5 frames"):
        track(_hidden(clip, first["F_x_px"], first["F_y_px"], 10, 1, 4))


def test_a_search_region_picks_one_of_two_robots(samples):
    """Two robots in view (the sample's first frame twice, side by side): --roi picks the
    one asked for; its markers are where the single robot's are, shifted by exactly the
    copy's offset. A region without a robot is an error that says so."""
    from pipeline.markers.centre import estimate_noise
    from pipeline.markers.detect import find_robot

    with open_video(samples / "demonstrator.mp4") as v:
        (_, f0), (_, f1) = [(i, f.copy()) for i, f in v.frames(0, 2)]
    noise = estimate_noise(f0, f1)
    alone = find_robot(f0, noise=noise)
    h, w = f0.shape
    two = np.hstack([f0, f0])
    for roi, dx in (((0, 0, w, h), 0), ((w, 0, 2 * w, h), w)):
        got = find_robot(two, noise=noise, roi=roi)
        np.testing.assert_allclose(got.positions, alone.positions + [dx, 0], atol=1e-6)
    x0 = int(alone.positions[:, 0].min()) - 20
    with pytest.raises(TrackingError, match=r"no four markers .* in the search region"):
        find_robot(two, noise=noise, roi=(0, 0, x0, h))


def test_points_at_a_later_frame_bring_a_lost_marker_back(blurred_trial):
    """A marker hidden long enough to be lost for good: the points read off a later frame
    (``--points-frame``) start the tracker afresh there, and from then on every marker is
    tracked as in the clip without the hiding (within 0.05 px); the loss is a closed gap."""
    _, footage = blurred_trial
    truth = footage.truth
    hide = range(10, 16)                       # frames in which knee A is painted over

    class Hidden(type(footage.source(1))):
        def _decode(self):
            for i, frame in enumerate(super()._decode()):
                if i in hide:
                    x, y = truth.loc[i, "A_x_px"], truth.loc[i, "A_y_px"]
                    cv2.circle(frame, (int(round(x)), int(round(y))), 14, 95, -1)
                yield frame

    def tracked(source, **options):
        tracking = Tracking(source, max_gap=4, **options)
        return tracking.run()

    plain = tracked(footage.source(1))
    lost = tracked(Hidden())
    assert lost.lost["A"] == 10 and np.isnan(lost.positions()[16:, 1]).all()
    at = 40
    given = {j: (truth.loc[at, f"{j}_x_px"] + 0.3, truth.loc[at, f"{j}_y_px"] - 0.3)
             for j in col.JOINTS}
    back = tracked(Hidden(), points=given, points_frame=at)
    assert back.lost == plain.lost and back.lost.get("A") != 10
    assert ("A", 10, at - 1, "not found (missed)") in [tuple(g) for g in back.gaps]
    np.testing.assert_allclose(back.positions()[at:], plain.positions()[at:], atol=0.05)
    np.testing.assert_array_equal(back.positions()[:10], lost.positions()[:10])
    with pytest.raises(TrackingError, match="the points' frame 200 must lie in the frames"):
        Tracking(footage.source(1), points=given, points_frame=200, stop=120)
    stale = {j: (truth.loc[0, f"{j}_x_px"], truth.loc[0, f"{j}_y_px"]) for j in col.JOINTS}
    with pytest.raises(TrackingError, match=r"frame 90: no marker B found near --points B="):
        tracked(footage.source(1), points=stale, points_frame=90)
    with pytest.raises(TrackingError, match=r"the points' frame 200 is not in the clip \(its "
                                            r"last frame tracked is 119\)"):
        tracked(footage.source(1), points=given, points_frame=200)
