"""A joint hidden for a while (:mod:`pipeline.geometry`, :mod:`pipeline.smoothing`): the knee
angle and the CoM from the joints still seen and the linkage, with the wider sd of fewer
measurements; closed-form poses of the kite the links make."""

import math

import numpy as np
import pytest

from pipeline.columns import A, B, D, F
from pipeline.geometry import fill_knees, knee_angles, raw_series
from pipeline.smoothing import smooth

L = 0.075


def kite(theta, tilt=0.2):
    """B, A, D, F of the rhombus of link ``L`` opened to knee angle ``theta``, its B→F axis
    tilted by ``tilt`` (rad) from the vertical, F at the origin."""
    half = L * math.sin(theta / 2)          # half the B–F distance
    wide = L * math.cos(theta / 2)          # each knee's distance from the axis
    up = np.array([math.sin(tilt), math.cos(tilt)])
    side = np.array([-up[1], up[0]])        # left of the axis
    f = np.zeros(2)
    mid = f + half * up
    return np.array([f + 2 * half * up, mid + wide * side, mid - wide * side, f])


def test_one_knee_hidden_the_other_gives_the_knee_angle(demonstrator):
    world = np.stack([kite(th) for th in np.radians([40.0, 80.0, 120.0])])
    world[1, A] = np.nan                   # A hidden in the second pose
    series = raw_series(world, demonstrator)
    np.testing.assert_allclose(series["knee_angle_raw_rad"], np.radians([40.0, 80.0, 120.0]),
                               atol=1e-12)
    th_a, th_d = knee_angles(world)
    assert math.isnan(th_a[1]) and th_d[1] == pytest.approx(math.radians(80.0))


def test_a_hidden_knee_is_placed_by_the_linkage_and_a_seen_one_kept():
    world = np.stack([kite(math.radians(70.0))] * 2)
    seen = world[1, D] + [1e-4, -2e-4]     # D measured a little off: kept as measured
    world[1, D] = seen
    world[1, A] = np.nan
    filled = fill_knees(world, L)
    np.testing.assert_allclose(filled[1, A], kite(math.radians(70.0))[A], atol=1e-3)
    np.testing.assert_array_equal(filled[1, D], seen)
    np.testing.assert_array_equal(filled[0], world[0])
    np.testing.assert_array_equal(filled[:, [B, F]], world[:, [B, F]])


def test_measurements_of_twice_the_variance_widen_the_smoothed_sd():
    """A still series (noise σ 1): where the measurements have twice the variance the
    smoothed sd is wider, and far from them within 1 %."""
    rng = np.random.default_rng(0)
    z = rng.normal(0.0, 1.0, 200)
    scale = np.ones(200)
    scale[90:110] = 2.0
    plain = smooth(z, dt=1e-3, r=1.0, q=1e6)
    wide = smooth(z, dt=1e-3, r=1.0, q=1e6, r_scale=scale)
    assert np.all(wide.sd[95:105, 0] > plain.sd[95:105, 0] * 1.01)
    np.testing.assert_allclose(wide.sd[:40, 0], plain.sd[:40, 0], rtol=0.01)   # far off: alike
    with pytest.raises(ValueError, match="r_scale"):
        smooth(z, dt=1e-3, r=1.0, r_scale=np.zeros(200))


@pytest.fixture(scope="module")
def paddled(demonstrator):
    """The blurred trial (:func:`blurred_footage`, noise σ 2) with a dark paddle, the links'
    grey, lifted up across knee A's path through the take-off: a 30 × 46 px head rising 4 px a
    frame, A wholly behind it for a few frames."""
    from pipeline.synthetic.footage import blurred_footage

    motion, clip = blurred_footage(demonstrator)
    truth = clip.truth
    to = int(round(motion.takeoff_time_s * clip.fps))
    ax, ay = truth["A_x_px"][to], truth["A_y_px"][to]
    hidden, clear = np.zeros(len(clip.frames), bool), np.zeros(len(clip.frames), bool)
    for i, frame in enumerate(clip.frames):
        top = ay + 60 - 4 * (i - (to - 20))             # the head's top edge rises
        x0, x1, y0, y1 = ax - 15, ax + 15, top, top + 46
        if y0 < frame.shape[0] and y1 > 0:
            ys = slice(int(max(y0, 0)), int(min(y1, frame.shape[0])))
            frame[ys, int(x0):int(x1)] = 40
            frame[int(max(y1, 0)):, int(ax - 3):int(ax + 3)] = 40          # its handle
        r = 6.0
        a = (truth["A_x_px"][i], truth["A_y_px"][i])
        hidden[i] = x0 <= a[0] - r and a[0] + r <= x1 and y0 <= a[1] - r and a[1] + r <= y1
        d = (truth["D_x_px"][i], truth["D_y_px"][i])
        clear[i] = (abs(a[0] - ax) > r + 5 or a[1] + r + 3 < y0) and \
            not (x0 - r - 3 < a[0] < x1 + r + 3 and y0 - r - 3 < a[1] < y1 + r + 3) and \
            math.hypot(a[0] - d[0], a[1] - d[1]) > 4 * r         # (not touching D)
    return motion, clip, hidden, clear, to


def test_a_knee_behind_a_paddle_is_a_gap_not_a_wrong_measurement(paddled, demonstrator):
    """Every measurement of A is where A was drawn within 0.6 px (a part covered that
    changes its look from its own, or moves it off the linkage by more than its radius, is a
    gap; the first measurements by the smear model after those by its edges have no look of
    their kind to be weighed against yet), A is a gap while wholly hidden and measured again in
    every frame after where it is clear of the paddle and its handle (and of D); the take-off
    knee angle (from D and the linkage, A hidden through it) within 0.6° and its sd, the CoM
    velocity within 0.5 %."""
    from pipeline.synthetic.footage import measure_trial

    motion, clip, hidden, clear, to = paddled
    assert hidden.sum() >= 3 and hidden[to - 3:to + 3].any()
    tracks, m = measure_trial(clip.source(seed=1), demonstrator)
    pos, truth = tracks.positions(), clip.truth
    err = np.hypot(pos[:, A, 0] - truth["A_x_px_exp"], pos[:, A, 1] - truth["A_y_px_exp"])
    seen = np.isfinite(err)
    assert np.max(err[seen]) < 0.6
    last = int(np.flatnonzero(hidden)[-1])
    assert not seen[hidden].any()
    assert seen[last + 1:][clear[last + 1:]].all() and clear[last + 1:].sum() >= 15
    kin = m.kinematics
    dk = math.degrees(kin.takeoff_angle.value) - motion.stance.takeoff.knee_angle_deg
    assert abs(dk) < 0.6 and abs(dk) < 3 * math.degrees(kin.takeoff_angle.sd)
    assert abs(kin.takeoff_com_vy.value / motion.stance.takeoff.com_vy_mps - 1) < 0.005
