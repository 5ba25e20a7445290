"""Markers that something touches (:mod:`pipeline.markers.detect`, :mod:`pipeline.markers.
centre`): a ruler's end, a cable, marker-like dots on the wall, in the scene matrix's looks
(:attr:`pipeline.synthetic.raster.Scene.clutter`): the robot found, and measured without the
object's pull, automatically and from points given by hand."""

import math

import cv2
import numpy as np
import pytest

from pipeline.markers.detect import find_robot, robot_from_points
from pipeline.synthetic.motion import trial_motion
from pipeline.synthetic.raster import FrameRenderer, Scene, Sensor, default_camera
from pipeline.synthetic.scenes import scene_matrix

CLUTTERED = [next(c for c in scene_matrix(42, seed=s) if c.kind == "clutter touching markers")
             for s in range(8)]
STILL_PX = 0.06
"""A still marker's centre: the matrix's 0.05 px RMS, for the largest of the four."""
MERGED_PX = 0.1
"""A marker merged with an object as bright as itself."""


def first_frame(case):
    motion = trial_motion(case.spec, charged_angle_rad=math.radians(case.charged_angle_deg),
                          release_time_s=0.05, end_time_s=0.06)
    renderer = FrameRenderer(motion, case.camera, sensor=case.sensor, scene=case.scene,
                             seed=case.seed)
    frame, truth = renderer.render(0)
    grey = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    return grey, np.array([[truth[f"{j}_x_px"], truth[f"{j}_y_px"]] for j in "BADF"])


@pytest.mark.parametrize("case", CLUTTERED, ids=[f"seed {s}" for s in range(8)])
def test_a_robot_among_clutter_is_found_and_pointed_at(case):
    """A ruler on the ground touching F, a cable touching a knee, dots like markers on the
    wall: the robot is found with every centre within 0.06 px, and from points clicked 2 px
    off each marker too."""
    frame, true = first_frame(case)
    noise = case.sensor.noise_sigma
    np.testing.assert_allclose(find_robot(frame, noise=noise).positions, true, atol=STILL_PX)
    clicks = {k: (round(x + 2.0), round(y - 2.0)) for k, (x, y) in zip("BADF", true)}
    np.testing.assert_allclose(robot_from_points(frame, clicks, noise=noise).positions, true,
                               atol=STILL_PX)


def ruler_touching(background, p, r, angle_deg, width, level):
    """A ruler ``width`` px wide from a marker of radius ``r`` at ``p`` outwards at
    ``angle_deg`` (anticlockwise from the image's right), its end touching the marker."""
    d = np.array([math.cos(math.radians(angle_deg)), -math.sin(math.radians(angle_deg))])
    n = np.array([-d[1], d[0]])
    a = p + d * (r + 0.3)
    b = a + d * 150.0
    mask = np.zeros(background.shape[:2], np.uint8)
    poly = np.array([a + n * width / 2, b + n * width / 2, b - n * width / 2, a - n * width / 2])
    cv2.fillPoly(mask, [np.round(poly * 16).astype(np.int32)], 255, cv2.LINE_AA, shift=4)
    m = mask.astype(np.float32) / 255
    return np.clip(np.rint(background * (1 - m) + level * m), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("joint", [0, 1, 3], ids=["B", "A", "F"])
@pytest.mark.parametrize("angle", [60.0, 120.0, 200.0])
def test_a_marker_merged_with_a_ruler_as_bright_as_itself_is_measured_without_its_pull(
        demonstrator, joint, angle):
    """A ruler wider than the marker and as bright touches it: the blob they make is neither
    round nor the marker's size, yet the marker is found within 0.1 px (its edges away from
    the ruler; or, where the blob is too far off, where the three other joints close the
    rhombus), and from a click 2 px off it: the rays just beside the ruler keep a little of
    its pull (up to 0.07 px here)."""
    motion = trial_motion(demonstrator, charged_angle_rad=math.radians(25.0),
                          release_time_s=0.05, end_time_s=0.06)
    renderer = FrameRenderer(motion, default_camera(640, 480), sensor=Sensor(exposure_s=0.0),
                             scene=Scene(backing_ratio=0.0, body_parts=False), seed=1)
    _, truth = renderer.render(0)
    true = np.array([[truth[f"{j}_x_px"], truth[f"{j}_y_px"]] for j in "BADF"])
    renderer.background = ruler_touching(renderer.background, true[joint], renderer.marker_r,
                                         angle, 3.0 * renderer.marker_r, 233.0)
    frame, _ = renderer.render(0)
    np.testing.assert_allclose(find_robot(frame, noise=2.0).positions, true, atol=MERGED_PX)
    clicks = {k: (round(x + 2.0), round(y - 2.0)) for k, (x, y) in zip("BADF", true)}
    np.testing.assert_allclose(robot_from_points(frame, clicks, noise=2.0).positions, true,
                               atol=MERGED_PX)
