"""A joint hidden for a while (:mod:`pipeline.geometry`, :mod:`pipeline.smoothing`): the knee
angle and the CoM from the joints still seen and the linkage, with the wider sd of fewer
measurements; closed-form poses of the kite the links make."""

import math

import numpy as np
import pytest

from pipeline.columns import A, B, D, F
from pipeline.geometry import (fill_ends, fill_knees, hidden_end_variance, knee_angles,
                               raw_series)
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


@pytest.mark.parametrize("end", [B, F])
def test_a_hidden_end_is_placed_by_the_linkage(end, demonstrator):
    """B or F hidden, the three other joints seen: the end where the rhombus puts it (exact for
    a kite of equal links), so the knee angle and the CoM are those of the whole pose; the foot's
    height stays as measured (NaN: its lift is timed from its frames before and after)."""
    thetas = np.radians([40.0, 80.0, 120.0])
    world = np.stack([kite(th) for th in thetas])
    whole = raw_series(world, demonstrator)
    world[1, end] = np.nan
    np.testing.assert_allclose(fill_ends(world)[1], kite(thetas[1]), atol=1e-15)
    series = raw_series(world, demonstrator)
    np.testing.assert_allclose(series["knee_angle_raw_rad"], thetas, atol=1e-12)
    np.testing.assert_allclose(series["com_y_raw_m"], whole["com_y_raw_m"], atol=1e-15)
    assert np.isnan(series["foot_y_raw_m"][1]) == (end == F)
    two = world.copy()
    two[1, A] = np.nan                     # two joints hidden: nothing placed
    assert np.isnan(fill_ends(two)[1, end]).all()


@pytest.mark.parametrize("end", [B, F])
def test_a_placed_end_s_variance_is_that_of_its_noise(end, demonstrator):
    """The variance scales of :func:`hidden_end_variance` (the knee angle's and the CoM
    height's through the placed end, against through the four joints) agree within 5 % with a
    Monte Carlo of 40 000 poses whose markers carry independent noise of 0.1 mm, at three
    poses; 1 where every joint is seen; the knee angle's is 2 + cos θ."""
    rng = np.random.default_rng(3)
    for theta in np.radians([35.0, 90.0, 150.0]):
        pose = kite(theta)
        noisy = pose + rng.normal(0.0, 1e-4, (40_000, 4, 2))
        hidden = noisy.copy()
        hidden[:, end] = np.nan
        full, placed = raw_series(noisy, demonstrator), raw_series(hidden, demonstrator)
        pair = np.stack([pose, pose])
        pair[1, end] = np.nan
        scale = hidden_end_variance(pair, demonstrator)
        for key, column in (("knee_angle", "knee_angle_raw_rad"), ("com_y", "com_y_raw_m")):
            ratio = np.var(placed[column]) / np.var(full[column])
            assert scale[key][0] == 1.0
            assert scale[key][1] == pytest.approx(ratio, rel=0.05), (key, theta)
        # (the knee angle's comes out 2 + cos θ: 3 closed, 1 straight)
        assert scale["knee_angle"][1] == pytest.approx(2.0 + math.cos(theta), rel=1e-6)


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


def _paddle_clip(spec, joint: str, seed: int):
    """:func:`blurred_footage`'s trial rendered with the renderer's paddle crossing ``joint``
    (``texture_seed`` 1: at the push's middle, 2: at the take-off), and without it:
    ``(motion, clip, bare, covered)``, ``covered`` each frame's share of the joint's disc
    that the paddle changes."""
    from pipeline.synthetic.footage import NoisyFrames
    from pipeline.synthetic.motion import trial_motion
    from pipeline.synthetic.raster import FrameRenderer, Scene, Sensor, default_camera

    motion = trial_motion(spec, charged_angle_rad=math.radians(25.0),
                          release_time_s=20.37e-3, end_time_s=0.14)
    cam = default_camera(400, 480, scale_px_per_m=450.0, focal_px=800.0)
    sensor = Sensor(exposure_s=1e-3, noise_sigma=0.0)
    renderers = [FrameRenderer(motion, cam, sensor=sensor, scene=Scene(
        occluder=paddle, occluded_joint=joint if paddle else "", texture_seed=seed))
        for paddle in (True, False)]
    clip, bare = (NoisyFrames(r, 120) for r in renderers)
    yy, xx = np.mgrid[0:cam.height_px, 0:cam.width_px]
    covered = np.zeros(len(clip.frames))
    for i, (f, g) in enumerate(zip(clip.frames, bare.frames)):
        x, y = clip.truth[f"{joint}_x_px"][i], clip.truth[f"{joint}_y_px"][i]
        disc = (xx - x) ** 2 + (yy - y) ** 2 <= renderers[0].marker_r ** 2
        covered[i] = np.mean(np.abs(f[disc].astype(float) - g[disc]) > 1.0)
    return motion, clip, bare, covered


@pytest.mark.parametrize("joint, seed", [("F", 2), ("B", 1), ("F", 1), ("B", 2)])
def test_an_end_behind_a_paddle_is_a_gap_placed_by_the_linkage(joint, seed, demonstrator):
    """A paddle crosses the foot (or the body marker) at the take-off (or at the push): every
    measurement of it is where it was drawn within 0.6 px, it is a gap while half covered or
    more, measured again in every frame after the paddle has left it, and the take-off is
    still measured (the foot's lift from its frames before and after the gap, the knee angle
    and the CoM from the three joints seen): the knee angle within 0.6° and 3 sd, the CoM
    velocity within 0.5 % and 3 sd, the take-off instant within 0.05 frame and 3 sd. The
    smoothed knee angle's sd is wider where the end is placed than without the paddle."""
    from pipeline.synthetic.footage import measure_trial

    motion, clip, bare, covered = _paddle_clip(demonstrator, joint, seed)
    k = "BADF".index(joint)
    touched = np.flatnonzero(covered > 0)
    assert (covered >= 1.0).sum() >= 3
    tracks, m = measure_trial(clip.source(seed=1), demonstrator)
    pos, truth = tracks.positions(), clip.truth
    err = np.hypot(pos[:, k, 0] - truth[f"{joint}_x_px_exp"],
                   pos[:, k, 1] - truth[f"{joint}_y_px_exp"])
    seen = np.isfinite(err)
    assert np.max(err[seen]) < 0.6
    assert not seen[covered >= 0.5].any()
    assert seen[touched[-1] + 1:].all()
    kin, st = m.kinematics, motion.stance.takeoff
    dk = math.degrees(kin.takeoff_angle.value) - st.knee_angle_deg
    assert abs(dk) < 0.6 and abs(dk) < 3 * math.degrees(kin.takeoff_angle.sd)
    dv = kin.takeoff_com_vy.value - st.com_vy_mps
    assert abs(dv) < 0.005 * st.com_vy_mps and abs(dv) < 3 * kin.takeoff_com_vy.sd
    dt = kin.takeoff_time.value - motion.takeoff_time_s
    assert abs(dt) < 0.05 / clip.fps and abs(dt) < 3 * kin.takeoff_time.sd
    _, plain = measure_trial(bare.source(seed=1), demonstrator)
    gap = ~seen & (covered > 0)
    sd, sd_plain = (r.kinematics.timeseries["knee_angle_rad_sd"].to_numpy()[gap]
                    for r in (m, plain))
    assert np.all(sd > sd_plain)


@pytest.mark.slow
def test_a_foot_hidden_through_the_take_off_is_analysed_and_said(tmp_path, demonstrator):
    """The analysis of a clip (the default camera, H.264) whose foot a paddle hides through the
    take-off: the take-off within 0.6°, 0.5 % and 3 sd of the truth, the foot's gap in
    ``tracking.gaps``, and one warning naming its frames and the take-off's."""
    from pipeline.analysis import analyse_video
    from pipeline.synthetic.clips import render_trial
    from pipeline.synthetic.raster import Scene

    truth = render_trial(demonstrator, tmp_path / "hidden.mp4", seed=4,
                         scene=Scene(occluder=True, occluded_joint="F", texture_seed=2))
    with pytest.warns(Warning) as caught:
        result = analyse_video(tmp_path / "hidden.mp4", spec=demonstrator, decode_threads=1)
    to = result.summary.takeoff
    dk = to.knee_angle.value - truth["takeoff"]["knee_angle_deg"]
    assert abs(dk) < 0.6 and abs(dk) < 3 * to.knee_angle.sd
    dv = to.com_vertical_velocity.value - truth["takeoff"]["com_vertical_velocity_mps"]
    assert abs(dv) < 0.005 * truth["takeoff"]["com_vertical_velocity_mps"]
    assert abs(dv) < 3 * to.com_vertical_velocity.sd
    gaps = [g for g in result.summary.tracking.gaps if g.marker == "F"
            and g.first <= truth["takeoff"]["frame"] <= g.last + 1]
    assert len(gaps) == 1
    said = [str(w.message) for w in caught if "foot is hidden" in str(w.message)]
    assert len(said) == 1 and f"frames {gaps[0].first}–{gaps[0].last}" in said[0]
