"""Colour footage (:mod:`pipeline.markers.colour`): markers that stand out from links and wall
in hue only, read through a projection of their colour; rendered with exact truth."""

import cv2
import numpy as np
import pytest

from pipeline.analysis import analyse_video
from pipeline.errors import TrackingError
from pipeline.markers.centre import estimate_noise
from pipeline.markers.colour import LUMA, fisher_projection, named_colour
from pipeline.markers.detect import RobotNotFound, find_robot
from pipeline.synthetic.clips import render_trial
from pipeline.synthetic.raster import Scene, Sensor

GREEN, LINKS, WALL = (60.0, 180.0, 95.0), (150.0, 140.0, 125.0), (105.0, 150.0, 180.0)
"""Green stickers on grey-blue links before a warm wall (BGR): luma 141, 137 and 154 (a grey
conversion all but loses the markers: they stand out from their links by 4 grey levels)."""


def luma(bgr):
    return 0.114 * bgr[0] + 0.587 * bgr[1] + 0.299 * bgr[2]


def test_the_scene_differs_in_hue_not_in_luma():
    assert abs(luma(GREEN) - luma(LINKS)) < 5 and abs(luma(GREEN) - luma(WALL)) < 15


def test_a_named_colour_makes_its_markers_light():
    patch = np.array([[GREEN, LINKS, WALL]], np.uint8)
    grey = named_colour("green", patch).apply(patch)[0]
    assert grey[0] - max(grey[1], grey[2]) > 150          # the whole range between them
    assert named_colour("00FF00", patch).weights == named_colour("green", patch).weights
    white, black = named_colour("white"), named_colour("black")
    assert white.is_luma and white.polarity == 1 and black.is_luma and black.polarity == -1
    with pytest.raises(ValueError, match="a marker colour is one of red, .* or RRGGBB"):
        named_colour("greenish")


def disc_scene(rng, n=4, size=(120, 400)):
    """Discs of GREEN on a textured wall crossed by links (noise σ 2 per channel), their
    centres."""
    img = np.empty((*size, 3), np.float32)
    img[:] = WALL
    img[40:48, :] = LINKS
    centres = [(50.0 + 90 * k + 0.3 * k, 44.0 + 0.2 * k) for k in range(n)]
    for x, y in centres:
        cv2.circle(img, (int(round(x * 16)), int(round(y * 16))), 7 * 16, GREEN, -1,
                   cv2.LINE_AA, 4)
    img += rng.normal(0, 2.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), np.array(centres)


def test_fishers_direction_makes_the_markers_stand_out_far_more_than_the_luma():
    rng = np.random.default_rng(4)
    img, centres = disc_scene(rng)
    fitted = fisher_projection(img, centres, 7.0)
    grey, plain = fitted.apply(img).astype(float), LUMA.apply(img).astype(float)

    def separation(g):
        inside = np.mean([g[int(y), int(x)] for x, y in centres])
        return abs(inside - np.median(g[40:48])) / np.std(g[5:30, 5:395])

    assert separation(grey) > 5 * separation(plain) and separation(grey) > 20


@pytest.fixture(scope="module")
def colour_clip(tmp_path_factory, demonstrator):
    folder = tmp_path_factory.mktemp("colour")
    scene = Scene(colours_bgr=(GREEN, LINKS, WALL), backing_ratio=1.0, link_width_ratio=0.5,
                  marker_diameter_px=14.0, ground="line")
    truth = render_trial(demonstrator, folder / "green.mp4", scene=scene,
                         sensor=Sensor(colour=True, noise_sigma=2.0), crf=16, seed=5)
    return folder / "green.mp4", truth


def test_the_luma_of_the_colour_clip_shows_no_robot(colour_clip):
    path, _ = colour_clip
    cap = cv2.VideoCapture(str(path))
    ok, frame = cap.read()
    ok, second = cap.read()
    grey, grey2 = (cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in (frame, second))
    with pytest.raises(RobotNotFound):
        find_robot(grey, noise=estimate_noise(grey, grey2))


@pytest.mark.filterwarnings("ignore:.*the fit cannot pin the spring")
@pytest.mark.parametrize("colour", [None, "green"])
def test_a_colour_clip_is_measured_through_its_markers_colour(colour_clip, demonstrator,
                                                              colour):
    """Found in the sticker colours' projections (or in the one named), refined by Fisher's
    discriminant: the take-off within 0.6°, 0.5 %, 0.005 and 0.15 frame, each within 3 sd.
    (The chroma's codec texture is the projection's noise, 6 grey levels here: at that noise
    the fit to the knee angle cannot pin the spring, as on the 7 px markers of e8, and says
    so; the take-off is measured from the tracks.)"""
    path, truth = colour_clip
    s = analyse_video(path, spec=demonstrator, fps=1000.0, marker_colour=colour)
    s = s.summary.to_dict()
    to, tt = s["takeoff"], truth["takeoff"]
    dk = to["knee_angle_deg"] - tt["knee_angle_deg"]
    dv = to["com_vertical_velocity_mps"] - tt["com_vertical_velocity_mps"]
    de = s["efficiency"] - truth["efficiency"]
    assert abs(dk) <= 0.6 and abs(dk) <= 3 * to["knee_angle_sd_deg"] + 0.05
    assert abs(dv / tt["com_vertical_velocity_mps"]) <= 0.005
    assert abs(dv) <= 3 * to["com_vertical_velocity_sd_mps"] + 0.005
    assert abs(de) <= 0.005 and abs(to["frame"] - tt["frame"]) <= 0.15
    assert s["tracking"]["colour"] == "fitted"        # refined from the markers found


def test_a_marker_colour_for_a_grey_clip_is_an_error(samples, demonstrator):
    with pytest.raises(TrackingError, match="needs a colour video, and this one is grey"):
        analyse_video(samples / "demonstrator.mp4", spec=demonstrator, marker_colour="red")


@pytest.mark.parametrize("fmt", ["yuv420p", "yuvj420p"])
def test_a_projection_from_the_planes_is_the_projection_of_the_bgr_frame(fmt):
    """A smooth colour frame in 4:2:0: its projection computed from the planes (no BGR frame
    made) is that of FFmpeg's own BGR conversion of it, wherever no level saturates: up to a
    constant of at most 1.5 BGR levels (FFmpeg's rounding), with a scatter below one
    (the chroma's upsampling differs)."""
    import av

    yy, xx = np.mgrid[0:96, 0:128].astype(float)
    bgr = np.stack([60 + xx, 180 - 0.8 * yy, 95 + 0.5 * xx + 0.5 * yy], axis=2)
    frame = av.VideoFrame.from_ndarray(np.clip(bgr, 0, 255).astype(np.uint8), format="bgr24")
    frame = frame.reformat(format=fmt)
    back = frame.to_ndarray(format="bgr24")
    projection = named_colour("green", back)
    planes = [np.frombuffer(p, np.uint8).reshape(-1, p.line_size) for p in frame.planes]
    direct = projection.apply_yuv420(planes[0][:96, :128], planes[1][:48, :64],
                                     planes[2][:48, :64], full_range=fmt == "yuvj420p")
    via_bgr = projection.apply(back).astype(float)
    inside = (via_bgr > 2) & (via_bgr < 253)
    gain = float(np.linalg.norm(projection.weights))        # grey levels per BGR level
    assert inside.mean() > 0.5
    miss = (direct.astype(float) - via_bgr)[inside] / gain
    assert abs(np.mean(miss)) < 1.5 and np.std(miss) < 1.0


def test_each_projected_frame_is_its_own_array():
    """The planes' projection keeps its work images from call to call, never its result: a
    frame projected before is unchanged by the next one; two threads projecting different
    frames at once, 30 times each, each get their own frame's projection every time."""
    import threading

    rng = np.random.default_rng(5)
    planes = [(rng.integers(0, 256, (96, 128), np.uint8), rng.integers(0, 256, (48, 64), np.uint8),
               rng.integers(0, 256, (48, 64), np.uint8)) for _ in range(2)]
    projection = named_colour("green")
    first = projection.apply_yuv420(*planes[0])
    kept = first.copy()
    second = projection.apply_yuv420(*planes[1])
    assert not np.shares_memory(first, second)
    np.testing.assert_array_equal(first, kept)
    truth = [kept, second.copy()]
    assert np.any(truth[0] != truth[1])
    wrong = []
    start = threading.Barrier(2)

    def project(k):
        start.wait()
        for _ in range(30):
            got = projection.apply_yuv420(*planes[k])
            wrong.append(not np.array_equal(got, truth[k]))
    workers = [threading.Thread(target=project, args=(k,)) for k in (0, 1)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    assert len(wrong) == 60 and not any(wrong)
