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


def _line_fit(x, y):
    from scipy.optimize import least_squares
    return least_squares(lambda p: p[0] + p[1] * x - y, [0.0, 0.0],
                         jac=lambda p: np.stack([np.ones_like(x), x], axis=1))


def test_fit_covariance_is_the_classical_one_where_every_frame_has_the_same_noise():
    """A straight line through 40 points of equal noise, 2000 draws: the covariance's mean
    slope variance is within 10 % of the draws' spread of the slope and of the Jacobian's
    covariance scaled by the reduced chi-square."""
    from pipeline.fit import fit_covariance
    from pipeline.kinematics import correlation_factor

    rng = np.random.default_rng(5)
    x = np.linspace(0.0, 1.0, 40) ** 2          # uneven leverage, as frames near an end
    slopes, ours, classical = [], [], []
    for _ in range(2000):
        sol = _line_fit(x, 1.0 + 2.0 * x + rng.normal(0.0, 3.0, len(x)))
        slopes.append(sol.x[1])
        ours.append(fit_covariance(sol)[1, 1] / correlation_factor(sol.fun))
        chi2 = np.sum(sol.fun ** 2) / (len(x) - 2)
        classical.append(np.linalg.inv(sol.jac.T @ sol.jac)[1, 1] * max(chi2, 1.0))
    assert np.mean(ours) == pytest.approx(np.var(slopes), rel=0.1)
    assert np.mean(ours) == pytest.approx(np.mean(classical), rel=0.1)


def test_a_frame_that_nearly_alone_pins_a_parameter_widens_its_sd_as_far_as_it_moves_it():
    """Forty points of unit noise in 0 ≤ x ≤ 1 and one at x = 3 (its leverage 0.64), 20
    noise units off the line: the slope it moves lies within 2 of the covariance's sds of the
    slope without it (its frame-to-frame correlation factor divided out: 1.7 here), where the
    sandwich without the leverage (HC0) puts it more than 2.5 off (2.7) and the Jacobian's
    covariance scaled by the reduced chi-square more than 3."""
    from pipeline.fit import fit_covariance
    from pipeline.kinematics import correlation_factor

    rng = np.random.default_rng(6)
    x = np.r_[np.linspace(0.0, 1.0, 40), 3.0]
    y = 1.0 + 2.0 * x + np.r_[rng.normal(0.0, 1.0, 40), 20.0]
    with_it, without = _line_fit(x, y), _line_fit(x[:-1], y[:-1])
    moved = abs(with_it.x[1] - without.x[1])
    J, r = with_it.jac, with_it.fun
    bread = np.linalg.inv(J.T @ J)
    sd = math.sqrt(fit_covariance(with_it)[1, 1] / correlation_factor(r))
    hc0 = math.sqrt((bread @ (J.T @ (J * (r ** 2)[:, None])) @ bread)[1, 1])
    classical = math.sqrt(bread[1, 1] * np.sum(r ** 2) / (len(x) - 2))
    assert moved < 2.0 * sd
    assert moved > 2.5 * hc0 and moved > 3.0 * classical
