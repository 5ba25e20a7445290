import math

import numpy as np
import pytest

from pipeline.errors import FitError, located
from pipeline.fit import fit, knee_floor_rad, nominal
from pipeline.markers.centre import MARKER_FLOOR_PX
from pipeline.synthetic.footage import measure_source, stiff_damped_footage


@pytest.fixture(scope="module")
def damped_stiff_trial(demonstrator):
    """A robot 10 % stiffer than its spec, with viscous damping in its knees, filmed at
    900 px/m with 24 px markers (1 ms exposure, noise σ = 2)."""
    return stiff_damped_footage(demonstrator)


@pytest.mark.slow
def test_fit_recovers_stiffness_and_natural_angle(damped_stiff_trial, demonstrator):
    true, motion, clips = damped_stiff_trial
    _, _, kin = measure_source(clips.source(seed=1), demonstrator)
    result = fit(kin, demonstrator)
    assert result.success
    assert result.stiffness_per_knee.value == pytest.approx(0.77, rel=0.03)
    assert abs(math.degrees(result.natural_angle.value) - 178.0) <= 2.0
    assert result.damping_per_knee.value == pytest.approx(0.002, rel=0.3)
    assert abs(result.release_time.value - motion.release_time_s) < 1e-4
    # the residual is what the markers' systematic error in motion allows: twice the floor,
    # on each end of a link (135 px here)
    link_px = 0.15 * 900.0
    assert result.rms_residual_rad < 2 * math.sqrt(2) * MARKER_FLOOR_PX / link_px
    # the fitted model predicts the take-off the footage shows
    to = motion.stance.takeoff
    assert result.model.takeoff.knee_angle_deg == pytest.approx(to.knee_angle_deg, abs=0.5)
    assert result.model.takeoff.com_vy_mps == pytest.approx(to.com_vy_mps, rel=0.005)
    # while the nominal (spec) model, softer and undamped, does not
    nom = nominal(demonstrator, kin.charged_angle.value).takeoff
    assert abs(nom.com_vy_mps / to.com_vy_mps - 1) > 0.01


@pytest.mark.slow
def test_fit_needs_the_acceleration_phase(damped_stiff_trial, demonstrator):
    import dataclasses

    _, _, clips = damped_stiff_trial
    _, _, kin = measure_source(clips.source(seed=2), demonstrator)
    ts = kin.timeseries.copy()
    ts.loc[int(kin.release_frame):, "knee_angle_raw_rad"] = np.nan
    with pytest.raises(FitError, match="^x.mp4: too few frames"), located("x.mp4"):
        fit(dataclasses.replace(kin, timeseries=ts), demonstrator)


@pytest.mark.slow
def test_a_damping_the_knee_angle_does_not_show_is_left_out(demonstrator):
    """The undamped demonstrator (450 px/m, 1 ms exposure) on four noise realisations: the
    fit keeps no damping, but its sd, and gives the stiffness within 0.2 %; kept, the damping
    the noise puts in takes the stiffness further than that. (A damped robot's damping is kept:
    ``test_fit_recovers_stiffness_and_natural_angle``.)"""
    from pipeline.synthetic.footage import blurred_footage

    _, clips = blurred_footage(demonstrator)
    k0 = demonstrator.stiffness_per_knee_Nm_per_rad
    left_out, kept = [], []
    for seed in range(1, 5):
        _, plane, kin = measure_source(clips.source(seed=seed), demonstrator)
        floor = knee_floor_rad(MARKER_FLOOR_PX * plane.metres_per_px,
                               demonstrator.segment_length_m)
        result = fit(kin, demonstrator, floor_rad=floor)
        assert result.damping_per_knee.value == 0.0 and result.damping_per_knee.sd > 0
        left_out.append(abs(result.stiffness_per_knee.value / k0 - 1))
        forced = fit(kin, demonstrator, floor_rad=floor, keep_damping=True)
        kept.append(abs(forced.stiffness_per_knee.value / k0 - 1))
    assert max(left_out) <= 0.002, left_out
    assert max(kept) > 0.002, kept
