"""The capture clock: container timestamps read as they are, and timing faults (a frame
repeated, a frame dropped) found from the motion and mended, or refused naming the frame."""

import json
import warnings

import numpy as np
import pytest

from pipeline.errors import PipelineWarning, VideoError
from pipeline.frames.source import clock_from_timestamps
from pipeline.synthetic.scenes import TARGETS
from pipeline.timing import TimingFault, UnresolvedFault, corrected_places, find_faults


# -- faults in tracked positions ------------------------------------------------------------
def motion(n=80, *, start=20, seed=0, noise=0.02, accel=0.12):
    """Four markers at rest until ``start``, then accelerating apart and up by ``accel``
    px/frame² (image y down), each centre with ``noise`` px of white noise: ``(n, 4, 2)``."""
    rng = np.random.default_rng(seed)
    t = np.clip(np.arange(n, dtype=float) - start, 0, None)
    base = np.array([[100.0, 50.0], [80.0, 100.0], [120.0, 100.0], [100.0, 150.0]])
    direction = np.array([[0.0, -1.0], [-0.6, -0.8], [0.6, -0.8], [0.0, -0.7]])
    travel = 0.5 * accel * t ** 2                         # from rest
    pos = base + travel[:, None, None] * direction
    return pos + rng.normal(0.0, noise, pos.shape)


def clock_of(pos_fn, sequence, **kw):
    """Positions of the camera frames ``sequence`` written one after the other."""
    full = pos_fn(max(sequence) + 1, **kw)
    return full[list(sequence)]


def test_no_faults_in_a_clean_clip_at_rest_or_moving():
    assert find_faults(motion()) == []
    assert find_faults(motion(start=200)) == []            # at rest throughout


def test_a_kink_in_the_motion_is_no_fault():
    """An acceleration that changes abruptly (a take-off; the release) is no timing fault."""
    pos = motion(90)
    t = np.arange(90.0) - 60
    pos[60:] += (0.5 * -0.2 * t[60:] ** 2)[:, None, None] * np.array([0.0, -1.0])
    assert find_faults(pos) == []


@pytest.mark.parametrize("acceleration", [0.12, 0.8, 1.6])
def test_a_start_from_rest_is_no_fault(acceleration):
    """The release at 240 fps: markers still, then accelerating by up to 1.6 px a frame² (a
    push filmed at a quarter of 1000 fps): neither the quadratic nor the line through frames
    that hold the start from rest judges the first frames of the motion."""
    assert find_faults(motion(60, accel=acceleration)) == []
    seq = [i for i in range(60) if i != 30]                 # a frame dropped later is found
    assert find_faults(clock_of(motion, seq, accel=acceleration)) == [
        TimingFault(30, "jump", 1)]


@pytest.mark.parametrize("gone", [58, 61, 62, 63, 64])
def test_a_frame_dropped_just_after_a_kink_is_found(gone):
    """Just after the acceleration changes abruptly the quadratic through the frames before
    fits no shift; the line through the last three does."""
    pos = motion(90)
    t = np.arange(90.0) - 60
    pos[60:] += (0.5 * -0.2 * t[60:] ** 2)[:, None, None] * np.array([0.0, -1.0])
    assert find_faults(pos[[i for i in range(90) if i != gone]]) == [
        TimingFault(gone, "jump", 1)]


def test_the_knees_stopping_at_once_is_no_fault():
    """Knees stopped against the straight pose (their velocity gone at one frame) while the
    body and foot go on."""
    pos = motion(90)
    pos[62:, 1:3] = pos[62, 1:3]
    assert find_faults(pos) == []


@pytest.mark.parametrize("gone", [(50,), (50, 51)])
def test_a_dropped_frame_is_a_jump_of_its_length(gone):
    seq = [i for i in range(90) if i not in gone]
    faults = find_faults(clock_of(motion, seq))
    assert faults == [TimingFault(50, "jump", len(gone))]


def test_repeated_frames_are_found_then_the_jump_back():
    """A frame written again (twice) in addition to the others: the repeats are the first
    fault; once left out (their places empty), the frames after them lie two earlier."""
    seq = list(range(56)) + [55, 55] + list(range(56, 90))
    pos = clock_of(motion, seq)
    assert find_faults(pos) == [TimingFault(56, "repeated"), TimingFault(57, "repeated")]
    pos[56:58] = np.nan                                   # as tracked on the mended clock
    assert find_faults(pos) == [TimingFault(58, "jump", -2)]


def test_frames_out_of_order_are_refused_naming_the_frame():
    seq = list(range(50)) + [51, 50] + list(range(52, 90))
    with pytest.raises(UnresolvedFault) as got:
        find_faults(clock_of(motion, seq))
    assert got.value.place == 50


def test_corrected_places_leave_out_repeats_and_move_later_frames():
    places = list(range(10))
    assert corrected_places(places, [TimingFault(4, "jump", 1)]) == [0, 1, 2, 3, 5, 6, 7, 8,
                                                                      9, 10]
    assert corrected_places(places, [TimingFault(4, "repeated")]) == [0, 1, 2, 3, None, 5, 6,
                                                                       7, 8, 9]
    mended = corrected_places(places, [TimingFault(4, "repeated")])
    assert corrected_places(mended, [TimingFault(5, "jump", -1)]) == [0, 1, 2, 3, None, 4, 5,
                                                                       6, 7, 8]
    assert corrected_places(places, [TimingFault(2, "jump", 1)], start=2) == [0, 1, 2, 3, 5,
                                                                               6, 7, 8, 9, 10]


# -- container timestamps --------------------------------------------------------------------
def test_timestamps_with_gaps_and_repeats_give_each_frame_its_place():
    t = np.array([0, 1, 2, 5, 5, 6, 7]) * 1e-3 + 0.25
    clock = clock_from_timestamps(t, path="c.mp4", tick_s=1e-6)
    assert clock.places == (0, 1, 2, 5, None, 6, 7)
    assert clock.missing == [3, 4] and clock.repeated == [4]
    assert clock.interval_s == pytest.approx(1e-3)


def test_frames_captured_at_uneven_times_keep_their_places_and_offsets():
    """A phone's clock: 240 fps with a capture jitter of sd 0.2 ms in the timestamps. Each
    frame keeps its place; its offset from that place is its jitter (up to the line the
    clock is fitted as: a shift and a rate within the jitter's own scatter)."""
    rng = np.random.default_rng(3)
    jitter = rng.normal(0.0, 0.2e-3, 120)
    t = 0.01 + np.arange(120) / 240 + jitter
    clock = clock_from_timestamps(np.round(t, 6), path="c.mp4", tick_s=1e-6)
    assert clock.places == tuple(range(120)) and clock.even
    assert 1 / clock.interval_s == pytest.approx(240, rel=2e-4)
    off = np.asarray(clock.offsets_s)
    line = np.polyval(np.polyfit(np.arange(120), jitter - off, 1), np.arange(120))
    assert np.max(np.abs(jitter - off - line)) < 2e-6          # the timestamps' 1 µs
    assert np.max(np.abs(line)) < 0.1e-3
    even = clock_from_timestamps(np.arange(50) / 240, path="c.mp4", tick_s=1e-6)
    assert even.offsets_s is None


def test_uneven_timestamps_are_refused_naming_the_frame():
    t = np.arange(20) * 1e-3
    t[7] += 0.4e-3
    with pytest.raises(VideoError, match="c.mp4: frame 7 .* 40% of a frame interval"):
        clock_from_timestamps(t, path="c.mp4", tick_s=1e-6)
    t = np.arange(20) * 1e-3
    t[9] = t[3]
    with pytest.raises(VideoError, match="backwards at frame 9"):
        clock_from_timestamps(t, path="c.mp4")


def test_a_clock_of_one_tick_a_frame_keeps_its_gaps_and_a_near_repeat_is_uneven():
    """1000 fps in 1 ms ticks (Matroska's) with a frame skipped every 20: each gap on the
    clock; a frame 0.45 intervals after the one before is uneven, not a repeat."""
    frames = [i for i in range(100) if i % 20 != 7]
    clock = clock_from_timestamps(np.array(frames) * 1e-3, path="c.mkv", tick_s=1e-3)
    assert clock.places == tuple(frames) and clock.missing == [7, 27, 47, 67, 87]
    with pytest.raises(VideoError, match="frame 3 is at 2.450 ms, 45% of a frame interval"):
        clock_from_timestamps(np.array([0, 1, 2, 2.45, 3, 4, 5, 6, 7, 8, 9]) * 1e-3,
                              path="c.mp4", tick_s=1e-6)


def test_a_coarse_time_base_is_no_unevenness():
    """960 fps in a 1/90000 s time base: 93.75 ticks a frame, rounded per frame."""
    t = np.round(np.arange(50) / 960 * 90000) / 90000
    assert clock_from_timestamps(t, path="c.mp4", tick_s=1 / 90000).places == tuple(range(50))


# -- whole clips -----------------------------------------------------------------------------
N_FRAMES = 105
CASES = {
    # name: (camera frames written, timestamps, the frame each warning names)
    "two frames skipped, honest timestamps": (
        tuple(i for i in range(N_FRAMES) if i not in (62, 63)), "capture", []),
    "a frame dropped in the push": (
        tuple(i for i in range(N_FRAMES) if i != 45), "even", ["missing before frame 45"]),
    "a frame dropped in flight": (
        tuple(i for i in range(N_FRAMES) if i != 70), "even", ["missing before frame 70"]),
    "a frame written twice in the push": (
        tuple(range(41)) + tuple(range(40, N_FRAMES)), "even",
        ["frame 41 repeats frame 40", "frame 42 and the later ones lie 1 interval earlier"]),
    "a frame written over the next in flight": (
        tuple(range(71)) + (70,) + tuple(range(72, N_FRAMES)), "even",
        ["frame 71 repeats frame 70"]),
}


@pytest.fixture(scope="module")
def fault_clips(tmp_path_factory, demonstrator):
    """The demonstrator (take-off near frame 64) filmed through faulty capture chains."""
    from pipeline.synthetic.clips import Capture, render_trial
    from pipeline.synthetic.raster import default_camera

    folder = tmp_path_factory.mktemp("timing")
    camera = default_camera(320, 400, scale_px_per_m=380.0)
    clips = {}
    for k, (name, (seq, stamps, _)) in enumerate(CASES.items()):
        path = folder / f"case{k}.mp4"
        truth = render_trial(demonstrator, path, camera=camera, hold_frames=16,
                             n_frames=N_FRAMES, seed=5, capture=Capture(seq, stamps))
        clips[name] = (path, truth)
    return clips


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_timing_faults_are_mended_and_said(fault_clips, case, demonstrator):
    """Each fault built from one rendered trial: the take-off within the scene matrix's
    targets (and 3 reported sd), each fault a warning naming its frame, recorded in
    ``summary.json``."""
    from pipeline.analysis import analyse_video

    path, truth = fault_clips[case]
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        result = analyse_video(path, spec=demonstrator, fps=1000.0)
    said = [str(w.message) for w in seen if issubclass(w.category, PipelineWarning)]
    for words in CASES[case][2]:
        assert any(words in s for s in said), (words, said)
    s = result.summary
    to = s.takeoff
    frame_err = to.frame - truth["takeoff"]["frame"]
    angle_err = to.knee_angle.value - truth["takeoff"]["knee_angle_deg"]
    v_err = to.com_vertical_velocity.value / truth["takeoff"]["com_vertical_velocity_mps"] - 1
    eff_err = s.efficiency.value - truth["efficiency"]
    assert abs(frame_err) <= min(TARGETS["takeoff_frames"], 3 * to.time.sd * 1000 + 0.01)
    assert abs(angle_err) <= min(TARGETS["angle_deg"], 3 * to.knee_angle.sd + 0.01)
    assert abs(100 * v_err) <= TARGETS["velocity_percent"]
    assert abs(eff_err) <= TARGETS["efficiency"]
    recorded = s.video.timing_faults if CASES[case][1] == "even" else []
    assert len(recorded) == len(CASES[case][2])
    assert json.loads(json.dumps(s.to_dict()))["video"]["timing_faults"] == recorded


@pytest.mark.slow
def test_frames_out_of_order_are_refused(tmp_path, demonstrator):
    from pipeline.analysis import analyse_video
    from pipeline.synthetic.clips import Capture, render_trial
    from pipeline.synthetic.raster import default_camera

    seq = tuple(range(50)) + (51, 50) + tuple(range(52, N_FRAMES))
    path = tmp_path / "swapped.mp4"
    render_trial(demonstrator, path, camera=default_camera(320, 400, scale_px_per_m=380.0),
                 hold_frames=16, n_frames=N_FRAMES, seed=5, capture=Capture(seq, "even"))
    with pytest.raises(VideoError, match=r"swapped.mp4: frame 50 lies \+1 frame intervals off"):
        analyse_video(path, spec=demonstrator, fps=1000.0)


@pytest.mark.slow
def test_the_first_passes_warnings_are_kept_when_a_fault_is_mended(tmp_path, demonstrator):
    """A clip exported at 30 fps with a frame dropped: tracked again on the mended clock, and
    the playback-rate warning of its first look is still said."""
    from pipeline.analysis import track_video
    from pipeline.synthetic.clips import Capture, render_trial
    from pipeline.synthetic.raster import Sensor, default_camera

    path = tmp_path / "drop30.mp4"
    render_trial(demonstrator, path, camera=default_camera(320, 400, scale_px_per_m=380.0),
                 sensor=Sensor(container_fps=30.0), hold_frames=16, n_frames=N_FRAMES,
                 seed=5, capture=Capture.dropping(N_FRAMES, (70,)))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        track_video(path)
    said = [str(w.message) for w in seen]
    assert any("looks like a playback rate" in s for s in said), said
    assert any("missing before frame 70" in s for s in said), said
