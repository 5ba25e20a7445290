import math

import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.smoothing import (QUIET, _jumps, _loglik_fast, butterworth, central_difference,
                                fit_process_noise, smooth)

DT = 1e-3


def white_jerk_path(n, q, rng):
    """Simulate the constant-acceleration model itself: exact truth for the smoother."""
    F = np.array([[1, DT, DT**2 / 2], [0, 1, DT], [0, 0, 1]])
    Q = q * np.array([[DT**5 / 20, DT**4 / 8, DT**3 / 6], [DT**4 / 8, DT**3 / 3, DT**2 / 2],
                      [DT**3 / 6, DT**2 / 2, DT]])
    x = np.zeros(3)
    out = []
    chol = np.linalg.cholesky(Q)
    for _ in range(n):
        x = F @ x + chol @ rng.normal(size=3)
        out.append(x.copy())
    return np.array(out)


def test_maximum_likelihood_finds_the_process_noise_and_nis_is_one():
    rng = np.random.default_rng(0)
    q_true, r = 1e6, (2e-5) ** 2
    truth = white_jerk_path(800, q_true, rng)
    z = truth[:, 0] + rng.normal(0, math.sqrt(r), len(truth))
    q = fit_process_noise(z, dt=DT, r=r)
    assert q == pytest.approx(q_true, rel=0.3)
    s = smooth(z, dt=DT, r=r, q=q)
    assert s.nis == pytest.approx(1.0, abs=0.1)
    # the posterior sd is honest: ~95 % of the velocities within 2 sd
    inside = np.abs(s.x[100:, 1] - truth[100:, 1]) < 2 * s.sd[100:, 1]
    assert 0.9 < inside.mean() < 0.99


def test_an_event_lets_the_acceleration_jump():
    """Rest, then constant acceleration from a sub-frame instant (a release)."""
    rng = np.random.default_rng(1)
    t = np.arange(200) * DT
    t_r, a = 0.0804, 100.0
    y = np.where(t > t_r, 0.5 * a * (t - t_r) ** 2, 0.0)
    r = (1e-5) ** 2
    z = y + rng.normal(0, 1e-5, len(t))
    k = int(math.ceil(t_r / DT))
    v_true = np.where(t > t_r, a * (t - t_r), 0.0)
    plain = smooth(z, dt=DT, r=r)
    event = smooth(z, dt=DT, r=r, events=[k], event_scale=1000.0)
    err = lambda s: np.max(np.abs(s.x[k + 2:k + 30, 1] - v_true[k + 2:k + 30]))  # noqa: E731
    assert err(event) < 0.3 * err(plain)


def test_an_instant_between_frames_is_best_read_from_the_nearer_frame():
    """The acceleration jumps at a sub-frame instant (a take-off; value and rate continuous):
    the state carried from the nearer frame is closer to the truth there than the one carried
    from the frame before (over 200 noise realisations), and is that one's state when the
    frame before is the nearer."""
    rng = np.random.default_rng(3)
    t = np.arange(160) * DT
    a1, a2, r = 400.0, -100.0, (2e-5) ** 2
    errors = {-1: [], 0: []}
    for _ in range(200):
        t_j = (80 + rng.uniform(0.6, 0.95)) * DT
        y = np.where(t < t_j, 0.5 * a1 * t**2,
                     0.5 * a1 * t_j**2 + a1 * t_j * (t - t_j) + 0.5 * a2 * (t - t_j) ** 2)
        z = y + rng.normal(0, math.sqrt(r), len(t))
        s = smooth(z, dt=DT, r=r, q=1e7, events=[81], event_scale=1000.0)
        y_j = 0.5 * a1 * t_j**2
        for side in errors:
            errors[side].append(s.at(t_j, side=side)[0][0] - y_j)
    rms = {side: float(np.sqrt(np.mean(np.square(e)))) for side, e in errors.items()}
    assert rms[0] < 0.8 * rms[-1], rms
    early = 80.3 * DT
    assert np.array_equal(s.at(early, side=0)[0], s.at(early, side=-1)[0])
    assert np.array_equal(s.at(80.7 * DT, side=0)[0], s.at(80.7 * DT, side=+1)[0])


def test_quiet_stretch_keeps_the_acceleration_constant():
    rng = np.random.default_rng(2)
    t = np.arange(120) * DT
    y = 1.0 + 3.0 * t - 4.905 * t**2
    z = y + rng.normal(0, 1e-5, len(t))
    s = smooth(z, dt=DT, r=1e-10, quiet_from=0)
    np.testing.assert_allclose(s.x[2:, 2], -9.81, atol=0.05)   # after the diffuse start
    np.testing.assert_allclose(s.x[2:, 1], 3.0 - 9.81 * t[2:], atol=2e-3)


def test_gaps_are_bridged_and_interpolated():
    t = np.arange(100) * DT
    y = np.sin(2 * math.pi * 5 * t)
    z = y.copy()
    z[40:50] = np.nan
    s = smooth(z, dt=DT, r=1e-8)
    assert s.n_measured == 90
    np.testing.assert_allclose(s.x[40:50, 0], y[40:50], atol=1e-3)
    x, P = s.at(0.0455)
    assert x[0] == pytest.approx(math.sin(2 * math.pi * 5 * 0.0455), abs=1e-3)
    with pytest.raises(ValueError, match="variance must be > 0"):
        smooth(z, dt=DT, r=0.0)


def test_central_difference_and_butterworth():
    t = np.arange(400) * DT
    y = np.sin(2 * math.pi * 3 * t)
    v, _ = central_difference(y, DT)
    np.testing.assert_allclose(v[1:-1], 2 * math.pi * 3 * np.cos(2 * math.pi * 3 * t[1:-1]),
                               rtol=0, atol=2e-3)
    f, vf = butterworth(y + 1e-3 * np.random.default_rng(0).normal(size=len(t)), DT,
                        cutoff_hz=20)
    np.testing.assert_allclose(f[50:-50], y[50:-50], atol=3e-3)


def test_a_kink_reads_the_value_at_a_take_off_from_both_sides():
    """240 fps: released at a sub-frame instant, the value grows with a rising acceleration
    (constant jerk) until a sub-frame take-off, then on with a constant one; value and rate
    continuous (a knee angle's). Over 100 noise draws (σ 1e-3, the take-off 29 units a frame
    fast), the value at the take-off read with kinks at both instants is within 0.003 RMS of
    the truth (0.0021 here); with events in their frames, which let the value and rate jump
    too, the stance side's rate is read from its side alone and lags the rising acceleration:
    its mean error is low by more than five times the kinks' (0.010 low here, the kinks'
    0.0009) and its RMS more than five times theirs (0.023)."""
    dt = 1.0 / 240.0
    rng = np.random.default_rng(7)
    t = np.arange(60) * dt
    t_r, jerk, a_flight = 20.3 * dt, 2e6, 1e3

    def stance(x):
        return np.where(x > t_r, jerk * (x - t_r) ** 3 / 6.0, 0.0)

    errors = {"kinks": [], "events": []}
    for _ in range(100):
        t_j = (40 + rng.uniform(0.2, 0.8)) * dt
        rate = jerk * (t_j - t_r) ** 2 / 2.0
        y = np.where(t < t_j, stance(t),
                     stance(t_j) + rate * (t - t_j) + 0.5 * a_flight * (t - t_j) ** 2)
        z = y + rng.normal(0.0, 1e-3, len(t))
        for name, how in (("kinks", {"kinks": [t_r / dt, t_j / dt]}),
                          ("events", {"events": [math.ceil(t_r / dt), math.ceil(t_j / dt)]})):
            s = smooth(z, dt=dt, r=1e-6, event_scale=3e4, **how)
            errors[name].append(s.at(t_j, side=0)[0][0] - stance(t_j))
    kinks, events = np.array(errors["kinks"]), np.array(errors["events"])
    rms = {name: float(np.sqrt(np.mean(e ** 2))) for name, e in (("kinks", kinks),
                                                                   ("events", events))}
    assert rms["kinks"] < 0.003
    assert np.mean(events) < -5.0 * abs(np.mean(kinks)) and rms["events"] > 5.0 * rms["kinks"]


@given(seed=st.integers(0, 2**32 - 1), n=st.integers(8, 120), log_q=st.floats(-12.0, 6.0),
       gaps=st.floats(0.0, 0.4), event=st.floats(0.0, 50.0),
       quiet=st.one_of(st.none(), st.integers(0, 120)))
@settings(max_examples=200, deadline=None)
def test_the_fast_likelihood_is_filterpys(seed, n, log_q, gaps, event, quiet):
    """The hand-written recursion behind the process-noise search gives the log-likelihood
    filterpy's ``KalmanFilter`` accumulates (predict with its Q, update where there is a
    measurement; the first three updates, from the diffuse start, left out), on random series
    with gaps, acceleration jumps and a quiet stretch, over the search's whole range of q.
    In frame units, as the search calls it: unit measurement noise. To 1e-6 relative: filterpy
    updates the covariance in Joseph form, the recursion in the short form, and where q is
    far too small for the series (a likelihood thousands of units below its maximum) their
    round-off differs by up to ~2e-7 of it. The diffuse start's width (ten times the series'
    spread, in noise units) is held to at most 10³: wider, as a random walk of 120 frames
    makes it, and with the first updates frames apart, the start is so ill-conditioned that
    both round off by ~1e-6 of the likelihood from exact arithmetic, in opposite directions
    (how the prior conditions the start is not what this test checks)."""
    r = 1.0
    rng = np.random.default_rng(seed)
    z = np.cumsum(np.cumsum(rng.normal(size=n))) + rng.normal(scale=math.sqrt(r), size=n)
    z[rng.random(n) < gaps] = np.nan
    if not np.isfinite(z).any():
        z[0] = 0.0
    events = sorted(set(rng.integers(0, n, size=2).tolist()))
    spread = min(float(np.nanmax(z) - np.nanmin(z)) / math.sqrt(r), 100.0)
    q = 10.0**log_q

    kf = KalmanFilter(dim_x=3, dim_z=1)
    kf.F = np.array([[1.0, 1.0, 0.5], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])
    kf.H, kf.R = np.array([[1.0, 0.0, 0.0]]), np.array([[r]])
    kf.x = np.array([[z[np.isfinite(z)][0]], [0.0], [0.0]])
    kf.P = np.eye(3) * (10.0 * max(spread, 1.0)) ** 2
    jump = np.diag([0.5 * event, event, event]) ** 2
    kinks = [float(k) - 1.0 + f for k, f in zip(events, rng.random(len(events))) if k >= 1]
    expected, updates = 0.0, 0
    for k in range(n):
        Q = Q_continuous_white_noise(dim=3, dt=1.0,
                                     spectral_density=q * (QUIET if quiet is not None
                                                           and k >= quiet else 1.0))
        kink = sum(event ** 2 * np.outer(g, g) for e in kinks if math.ceil(e) == k
                   for g in [np.array([0.5 * (k - e) ** 2, k - e, 1.0])])
        kf.predict(Q=Q + (jump if k in events else 0.0) + kink)
        if np.isfinite(z[k]):
            kf.update(np.array([[z[k]]]))
            updates += 1
            if updates > 3:
                expected += kf.log_likelihood
    got = _loglik_fast(z, r, q, _jumps(n, events, kinks, event), quiet, spread)
    if updates <= 3:
        assert got == -math.inf
    else:
        assert got == pytest.approx(expected, rel=1e-6, abs=1e-6)
