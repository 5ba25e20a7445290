"""Acceptance on footage this project did not render: clips from a separate renderer with
its own truth (``synthetic.external.footage_folder``: the folder ``TAKEOFF_EXTERNAL_FOOTAGE``
names). ``analyse`` runs on each as a user would
run it — e2 calibrated from its checkerboard photos first — and must measure, without any
setting chosen for these files:

* e1, e2, e5, e6, e7 (rolling shutter, given as a data sheet gives it), e9: take-off knee angle
  within 0.6°, CoM velocity within 0.5 %, efficiency within 0.005, take-off frame within 0.15;
* e3 (a 1 cm hop 0.36 s after release): within 1°, 2 % and 0.005;
* e8 (7 px markers, H.264 CRF 30): within 1°, 1 %, 0.01 and 0.15 frame;
* e10 (240 fps, a jittered capture clock, a rolling shutter): within 1.5°, 1 %, 0.01 and
  0.15 frame;
* e4: "no take-off" (exit 0, ``summary.json`` with ``"takeoff": null``).
"""


import pytest

from pipeline.synthetic.external import ENV, LIMITS, analyse, footage_folder

FOOTAGE = footage_folder()
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not FOOTAGE.is_dir(),
                                 reason=f"the external clips (another renderer's, with their "
                                        f"truth) are not here: set {ENV} to their folder")]


@pytest.mark.parametrize("name", sorted(LIMITS))
def test_takeoff_within_the_targets(tmp_path, name):
    rc, s, truth = analyse(FOOTAGE / name, tmp_path / "out")
    assert rc == 0 and s is not None
    angle, velocity, efficiency, frame = LIMITS[name]
    to, tt = s["takeoff"], truth["takeoff"]
    assert abs(to["knee_angle_deg"] - tt["knee_angle_deg"]) <= angle
    assert abs(100 * (to["com_vertical_velocity_mps"] / tt["com_vertical_velocity_mps"] - 1)) \
        <= velocity
    assert abs(s["efficiency"] - truth["efficiency"]) <= efficiency
    if frame is not None:
        assert abs(to["frame"] - tt["frame"]) <= frame


def test_a_robot_that_never_takes_off_is_a_result(tmp_path, capsys):
    rc, s, truth = analyse(FOOTAGE / "e4", tmp_path / "out")
    assert truth["takeoff"] is None
    assert rc == 0 and s is not None
    assert s["takeoff"] is None and s["classification"] == "no take-off"
    assert "no take-off:" in capsys.readouterr().out


@pytest.mark.filterwarnings("ignore:.*captured at uneven times")
def test_a_capture_rate_given_scales_the_timestamps_jitter_with_the_clock():
    """e10's frames captured at uneven times (its container's timestamps): with ``--fps``
    scaling the clock, each frame's offset is the same fraction of a frame interval."""
    import numpy as np

    from pipeline.analysis import track_video

    clip = FOOTAGE / "e10" / "e10.mp4"
    own = track_video(clip, frames=(0, 20), check_frame_rate=False).tracks
    scaled = track_video(clip, fps=1000.0, frames=(0, 20), check_frame_rate=False).tracks
    np.testing.assert_allclose(scaled.frame_offsets_s * scaled.fps,
                               own.frame_offsets_s * own.fps, atol=1e-9)
    assert np.max(np.abs(own.frame_offsets_s * own.fps)) > 0.05      # (it is jittered)
