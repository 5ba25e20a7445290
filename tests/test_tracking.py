import math

import numpy as np
import pandas as pd
import pytest

from pipeline import columns as col
from pipeline.camera import Camera
from pipeline.errors import TrackingError
from pipeline.render import (FrameRenderer, RenderedClip, Scene, Sensor, default_camera,
                             trial_motion)
from pipeline.tracking import TRACK_COLUMNS, track
from pipeline.video import open_video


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


def test_accuracy_with_noise_and_blur(motion):
    """RMS ≤ 0.15 px on static frames (σ = 2) and ≤ 0.3 px in the acceleration phase (1 ms)."""
    static = RenderedClip(FrameRenderer(motion, default_camera(), seed=3,
                                        sensor=Sensor(noise_sigma=2.0)), 30)
    err = errors_by_phase(track(static), static.truth, suffix="")
    assert len(err["hold"]) == 120
    assert np.sqrt(np.mean(err["hold"] ** 2)) <= 0.15
    blurred = RenderedClip(FrameRenderer(motion, default_camera(), seed=4,
                                         sensor=Sensor(noise_sigma=2.0, exposure_s=1e-3)), 160)
    tracks = track(blurred)
    err = errors_by_phase(tracks, blurred.truth)
    assert len(err["acceleration"]) == 4 * 48
    assert np.sqrt(np.mean(err["acceleration"] ** 2)) <= 0.3
    assert np.sqrt(np.mean(err["flight"] ** 2)) <= 0.3
    assert tracks.noise_sigma == pytest.approx(2.0, rel=0.15)
    assert tracks.polarity == 1 and tracks.marker_radius_px == pytest.approx(6.0, rel=0.05)
    # the exposure from the markers' motion blur: 1 ms at 1000 frames/s is one frame interval
    assert tracks.exposure_samples == 64
    assert tracks.exposure_frames == pytest.approx(1.0, rel=0.1)


def test_blur_measured_later_from_its_crop_is_the_same():
    """The tracker keeps a blurred marker's pixels (``blur_crop``) and measures them after
    the loop over frames: the same value as on the frame, also where the centre lies on a
    half pixel (where rounding the crop's own coordinates would pick another square)."""
    from pipeline.markers import blur_crop, blur_variance, crop_blur_variance

    yy, xx = np.mgrid[0:80, 0:90]
    for x, y in ((40.5, 30.25), (41.5, 33.5), (37.137, 41.862)):
        # a disc of radius 5 smeared 6 px along x (the mean of its shifted copies)
        cover = np.mean([np.clip(5.5 - np.hypot(xx - x - s, yy - y), 0, 1)
                         for s in np.linspace(-3, 3, 121)], axis=0)
        frame = np.round(40 + 150 * cover).astype(np.uint8)
        kw = dict(radius=5.0, polarity=1, direction=(1.0, 0.0), blur_px=6.0)
        crop, cx, cy = blur_crop(frame, x, y, radius=5.0, blur_px=6.0)
        whole = blur_variance(frame, x, y, **kw)
        assert crop_blur_variance(crop, cx, cy, **kw) == whole
        assert whole == pytest.approx(36 / 12, rel=0.15)       # b² / 12 for b = 6 px
    assert blur_crop(frame, 3.0, 40.0, radius=5.0, blur_px=6.0) is None   # off the frame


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
    assert np.sqrt(np.mean(everything ** 2)) < 0.1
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
        track(v, overlay=out, stop=40)
    with open_video(out) as ov:
        assert ov.count_frames() == 40
    assert not list(tmp_path.glob(".*partial*"))
    bad = tmp_path / "bad.mp4"
    bad.write_bytes((samples / "demonstrator.mp4").read_bytes()[:100_000] + b"\0" * 1000)
    with pytest.raises(Exception):
        with open_video(bad) as v:
            track(v, overlay=tmp_path / "never.mp4")
    assert not (tmp_path / "never.mp4").exists() and not list(tmp_path.glob(".*partial*"))


def test_known_polarity_and_diameter(samples):
    with open_video(samples / "demonstrator.mp4") as v:
        tracks = track(v, polarity=1, marker_diameter_px=12.0, stop=30)
    assert tracks.marker_radius_px == 6.0 and tracks.n_frames == 30


@pytest.mark.parametrize("name", ["demonstrator", "payload"])
def test_lean_path_gives_exactly_the_general_paths_tracks(samples, name, monkeypatch):
    """The usual frame's lean path (``_State._fast_step``) is only a faster way to the same
    result: with it turned off, every position, quality, gap and loss is identical."""
    from pipeline import tracking

    lean = tracking._State._fast_step
    taken = []

    def counted(self, frame, i):
        row = lean(self, frame, i)
        taken.append(row is not None)
        return row

    monkeypatch.setattr(tracking._State, "_fast_step", counted)
    with open_video(samples / f"{name}.mp4", fps=1000.0) as v:
        fast = track(v)
    assert sum(taken) > 0.9 * len(taken)          # it does carry the clip (knee merges too)
    monkeypatch.setattr(tracking._State, "_fast_step", lambda self, frame, i: None)
    with open_video(samples / f"{name}.mp4", fps=1000.0) as v:
        general = track(v)
    assert np.array_equal(fast.positions(), general.positions(), equal_nan=True)
    assert np.array_equal(fast.table[col.QUALITY], general.table[col.QUALITY])
    assert fast.gaps == general.gaps and fast.gaps and fast.lost == general.lost
    assert fast.exposure_frames == general.exposure_frames


def test_lean_path_loses_a_marker_as_the_general_path_does(motion, monkeypatch):
    from pipeline import tracking

    cam = Camera(640, 300, 450.0, (319.5, 280.0), focal_px=800.0)
    fast = track(RenderedClip(FrameRenderer(motion, cam, seed=6), 170))
    monkeypatch.setattr(tracking._State, "_fast_step", lambda self, frame, i: None)
    general = track(RenderedClip(FrameRenderer(motion, cam, seed=6), 170))   # the same frames
    assert fast.lost == general.lost and "B" in fast.lost and fast.gaps == general.gaps
    assert np.array_equal(fast.positions(), general.positions(), equal_nan=True)
