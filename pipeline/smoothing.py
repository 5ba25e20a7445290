"""Kalman (RTS) smoothing of measured trajectories with filterpy.

Each series (a coordinate, a knee angle, the CoM height) is smoothed with a
constant-acceleration state ``[value, rate, acceleration]`` driven by white jerk of spectral
density ``q`` (``filterpy.common.Q_continuous_white_noise``) — a quintic smoothing spline. The
measurement variance ``r`` comes from the static frames before release; ``q`` is the one that
maximises the innovation likelihood (checked by the normalised innovation squared, ≈ 1). The
release and the take-off are discontinuities: in the step through each, the process noise
grows by a large "event" covariance (passed as per-step ``Qs`` to both ``batch_filter`` and
``rts_smoother``), so the acceleration may jump there instead of being smeared across them.
An event in a frame (``events``: the legs' stops) lets the value, rate and acceleration each
jump within the step into it; a kink at an instant (``kinks``: the release and the take-off of
a knee angle, whose value and rate are continuous) lets only the acceleration jump, at that
instant within its step, so the rate on either side of it is read from both.

For comparison, :func:`central_difference` and :func:`butterworth` are the usual alternatives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter
from scipy.optimize import minimize_scalar
from scipy.signal import butter, filtfilt

__all__ = ["Smoothed", "smooth", "fit_process_noise", "central_difference", "butterworth",
           "transition"]


def transition(dt: float) -> np.ndarray:
    """Constant-acceleration state transition over ``dt``."""
    return np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class Smoothed:
    """A smoothed series: state means ``x`` (n, 3) and covariances ``P`` (n, 3, 3)."""

    x: np.ndarray = field(repr=False)
    P: np.ndarray = field(repr=False)
    dt: float
    q: float                  # white-jerk spectral density
    r: float                  # measurement variance
    log_likelihood: float
    nis: float                # mean normalised innovation squared (≈ 1 when consistent)
    n_measured: int

    @property
    def sd(self) -> np.ndarray:
        """Standard deviations (n, 3) of value, rate and acceleration."""
        return np.sqrt(np.maximum(np.einsum("nii->ni", self.P), 0.0))

    def at(self, t: float, *, t0: float = 0.0, side: int = -1
           ) -> tuple[np.ndarray, np.ndarray]:
        """State and its covariance at time ``t`` (sub-frame), extrapolated from a frame.

        ``side=-1`` uses the frame at or before ``t``, ``+1`` the one after, ``0`` the nearer
        of the two (the shorter extrapolation, where an event between them lets the
        acceleration jump at ``t`` and either side's state holds up to it).
        """
        pos = (t - t0) / self.dt
        if side == 0:
            side = -1 if pos - math.floor(pos) < 0.5 else +1
        k = int(math.floor(pos)) if side < 0 else int(math.ceil(pos))
        k = min(max(k, 0), len(self.x) - 1)
        F = transition((pos - k) * self.dt)
        return F @ self.x[k], F @ self.P[k] @ F.T


QUIET = 1e-9
"""Process noise of a ``quiet`` stretch, relative to the fitted one."""


def _event_cov(scale: float, dt: float) -> np.ndarray:
    """Covariance of an acceleration jump of size ``scale`` within one step."""
    s = np.array([0.5 * scale * dt * dt, scale * dt, scale])
    return np.diag(s * s)


def _jumps(n: int, events: Sequence[int], kinks: Sequence[float], scale: float
           ) -> dict[int, np.ndarray]:
    """The event covariances (frame units) by the step they are added to (the step into
    frame ``k``): each of ``events`` a frame whose value, rate and acceleration may each jump
    (:func:`_event_cov`); each of ``kinks`` an instant (frames, fractional) where only the
    acceleration jumps, by ``scale``: a fraction ``f`` into its step, the jump moves the
    step's end state by ``(½(1 − f)², 1 − f, 1)`` times it."""
    out: dict[int, np.ndarray] = {}
    for k in events:
        if 0 <= k < n:
            out[k] = out.get(k, 0.0) + _event_cov(scale, 1.0)
    for e in kinks:
        k = int(math.ceil(e))
        if 0 <= k < n:
            rest = k - e
            g = scale * np.array([0.5 * rest * rest, rest, 1.0])
            out[k] = out.get(k, 0.0) + np.outer(g, g)
    return out


def _filter(z: np.ndarray, r: float, q: float, jumps: dict[int, np.ndarray],
            quiet_from: int | None = None, spread: float = 1.0,
            offsets: np.ndarray | None = None, r_scale: np.ndarray | None = None):
    """filterpy's batch filter on a series already in frame units (dt = 1, unit noise), with
    the steps' event covariances ``jumps`` (:func:`_jumps`); ``offsets`` (frame units): when
    each measurement was taken after its frame's time."""
    n, dt = len(z), 1.0
    F = transition(dt)
    Q = Q_continuous_white_noise(dim=3, dt=dt, spectral_density=q)
    Qs = [Q] * n
    if quiet_from is not None:  # constant acceleration from there on (e.g. free fall)
        Q0 = Q_continuous_white_noise(dim=3, dt=dt, spectral_density=q * QUIET)
        Qs[max(quiet_from, 0):] = [Q0] * (n - max(quiet_from, 0))
    for k, jump in jumps.items():
        Qs[k] = Qs[k] + jump
    Fs = [F] * n
    kf = KalmanFilter(dim_x=3, dim_z=1)
    kf.F, kf.H, kf.R = F, np.array([[1.0, 0.0, 0.0]]), np.array([[r]])
    first = np.flatnonzero(np.isfinite(z))
    kf.x = np.array([[float(z[first[0]]) if len(first) else 0.0], [0.0], [0.0]])
    big = (10.0 * max(spread, 1.0)) ** 2  # diffuse: batch_filter predicts before the first update
    kf.P = np.diag([big, big, big])
    zs = [None if not np.isfinite(v) else np.array([[v]]) for v in z]
    Hs = None if offsets is None else [np.array([[1.0, d, 0.5 * d * d]]) for d in offsets]
    Rs = None if r_scale is None else [np.array([[r * v]]) for v in r_scale]
    means, covs, means_p, covs_p = kf.batch_filter(zs, Fs=Fs, Qs=Qs, Hs=Hs, Rs=Rs)
    return kf, means, covs, means_p, covs_p, Fs, Qs


class _Units:
    """Frame units: time in frames, values in units of the measurement noise (well
    conditioned: the measurement variance is 1)."""

    def __init__(self, z: np.ndarray, dt: float, r: float) -> None:
        finite = z[np.isfinite(z)]
        self.offset = float(finite[0]) if len(finite) else 0.0
        self.scale = math.sqrt(r)
        self.spread = (float(np.ptp(finite)) if len(finite) else 0.0) / self.scale
        self.dt = dt

    def series(self, z):
        return (z - self.offset) / self.scale

    def r(self, r):
        return r / self.scale**2

    def q(self, q):
        return q * self.dt**5 / self.scale**2

    def q_back(self, q):
        return q * self.scale**2 / self.dt**5

    def event(self, e):
        return e * self.dt**2 / self.scale

    def state_back(self, x, P):
        u = np.array([self.scale, self.scale / self.dt, self.scale / self.dt**2])
        x = x * u
        x[:, 0] += self.offset
        return x, P * u[:, None] * u[None, :]


def _innovations(z, means_p, covs_p, r, offsets=None, skip: int = 3, r_scale=None):
    """Innovations and their variances (each measurement ``offsets`` frames after its frame,
    ``None``: at it); the first ``skip`` measurements (diffuse) excluded."""
    ok = np.flatnonzero(np.isfinite(z))[skip:]
    d = np.zeros(len(ok)) if offsets is None else np.asarray(offsets, float)[ok]
    H = np.stack([np.ones_like(d), d, 0.5 * d * d], axis=1)
    nu = z[ok] - np.einsum("ni,ni->n", H, means_p[ok, :, 0])
    s = np.einsum("ni,nij,nj->n", H, covs_p[ok], H) + r * (
        1.0 if r_scale is None else np.asarray(r_scale, float)[ok])
    return nu, s


def _log_likelihood(z, means_p, covs_p, r, offsets=None, r_scale=None
                    ) -> tuple[float, float]:
    nu, s = _innovations(z, means_p, covs_p, r, offsets, r_scale=r_scale)
    if not len(nu) or not np.all(s > 0):  # no data, or round-off broke the covariance
        return -math.inf, math.nan
    ll = -0.5 * float(np.sum(nu * nu / s + np.log(2 * math.pi * s)))
    return ll, float(np.mean(nu * nu / s))


def _loglik_fast(z: np.ndarray, r: float, q: float, jumps: dict[int, np.ndarray],
                 quiet_from: int | None, spread: float, skip: int = 3) -> float:
    """The innovation log-likelihood of :func:`_filter` (frame units; ``jumps`` the steps'
    event covariances, :func:`_jumps`), in plain floats.

    The same predict-then-update recursion as filterpy's ``batch_filter``, written out for the
    3-state model so that the likelihood search costs microseconds per frame.
    """
    n = len(z)
    big = (10.0 * max(spread, 1.0)) ** 2
    finite = np.isfinite(z)
    first = np.flatnonzero(finite)
    x0, x1, x2 = (float(z[first[0]]) if len(first) else 0.0), 0.0, 0.0
    p00, p01, p02, p11, p12, p22 = big, 0.0, 0.0, big, 0.0, big
    qa = (q / 20.0, q / 8.0, q / 6.0, q / 3.0, q / 2.0, q)
    qq = tuple(v * QUIET for v in qa)
    ev = {int(k): tuple(float(v) for v in c[np.triu_indices(3)]) for k, c in jumps.items()}
    zl = z.tolist()
    ll, seen = 0.0, 0
    two_pi = 2.0 * math.pi
    log = math.log
    for k in range(n):
        # predict: x = F x, P = F P Fᵀ + Q with F = [[1, 1, ½], [0, 1, 1], [0, 0, 1]]
        x0, x1 = x0 + x1 + 0.5 * x2, x1 + x2
        a00 = p00 + 2 * p01 + p02 + p11 + p12 + 0.25 * p22
        a01 = p01 + p02 + p11 + 1.5 * p12 + 0.5 * p22
        a02 = p02 + p12 + 0.5 * p22
        a11 = p11 + 2 * p12 + p22
        a12 = p12 + p22
        Q = qq if quiet_from is not None and k >= quiet_from else qa
        p00, p01, p02 = a00 + Q[0], a01 + Q[1], a02 + Q[2]
        p11, p12, p22 = a11 + Q[3], a12 + Q[4], p22 + Q[5]
        if k in ev:
            je = ev[k]
            p00, p01, p02 = p00 + je[0], p01 + je[1], p02 + je[2]
            p11, p12, p22 = p11 + je[3], p12 + je[4], p22 + je[5]
        if not finite[k]:
            continue
        nu = zl[k] - x0
        S = p00 + r
        if S <= 0.0:
            return -math.inf
        seen += 1
        if seen > skip:
            ll -= 0.5 * (nu * nu / S + log(two_pi * S))
        k0, k1, k2 = p00 / S, p01 / S, p02 / S
        x0, x1, x2 = x0 + k0 * nu, x1 + k1 * nu, x2 + k2 * nu
        p00, p01, p02, p11, p12, p22 = (p00 - k0 * p00, p01 - k0 * p01, p02 - k0 * p02,
                                        p11 - k1 * p01, p12 - k1 * p02, p22 - k2 * p02)
    return ll if seen > skip else -math.inf


def fit_process_noise(z: np.ndarray, *, dt: float, r: float, events: Sequence[int] = (),
                      kinks: Sequence[float] = (), event_scale: float = 0.0,
                      window: tuple[int, int] | None = None,
                      quiet_from: int | None = None,
                      bounds_log10: tuple[float, float] = (-12.0, 6.0)) -> float:
    """The white-jerk density ``q`` maximising the innovation likelihood of ``z``.

    Only ``z[window[0]:window[1]]`` is used (the events and kinks shifted accordingly), which
    keeps the search fast on long clips. ``bounds_log10`` bound q in frame units (time in
    frames, values in units of the measurement noise).
    """
    z = np.asarray(z, float)
    lo, hi = window if window is not None else (0, len(z))
    zw = z[lo:hi]
    u = _Units(zw, dt, r)
    zn, rn, en = u.series(zw), u.r(r), u.event(event_scale)
    jumps = _jumps(hi - lo, [k - lo for k in events], [e - lo for e in kinks], en)
    quiet = None if quiet_from is None else quiet_from - lo

    def cost(log_q: float) -> float:
        ll = _loglik_fast(zn, rn, 10.0**log_q, jumps, quiet, u.spread)
        return -ll if math.isfinite(ll) else 1e300

    res = minimize_scalar(cost, bounds=bounds_log10, method="bounded",
                          options={"xatol": 0.02})
    return u.q_back(10.0 ** float(res.x))


def smooth(z: np.ndarray, *, dt: float, r: float, q: float | None = None,
           events: Sequence[int] = (), kinks: Sequence[float] = (), event_scale: float = 0.0,
           window: tuple[int, int] | None = None, quiet_from: int | None = None,
           offsets_s: np.ndarray | None = None, r_scale: np.ndarray | None = None
           ) -> Smoothed:
    """RTS-smooth the series ``z`` (NaN where missing) sampled every ``dt`` seconds.

    Parameters
    ----------
    r
        Measurement variance (unit²), e.g. from the static frames.
    q
        White-jerk spectral density (unit²/s⁵); ``None``: maximum likelihood
        (:func:`fit_process_noise`, over ``window``).
    events
        Frame indices at which the acceleration may jump (the step *into* that frame), the
        value and the rate with it (by the jump's share of the step).
    kinks
        Instants (frames from the first, fractional) at which only the acceleration jumps:
        the value and the rate are continuous through them.
    event_scale
        Size of those jumps (unit/s²): the event covariance is that of a jump of this size.
    quiet_from
        From this frame on the acceleration is constant (no process noise): the CoM after
        take-off falls freely. An event at that frame lets the acceleration change there.
    offsets_s
        When each measurement was taken after its frame's time (s; a rolling shutter's row,
        a capture clock's jitter): each is then a measurement of the state at its own time,
        and the smoothed states are at the frames' times. The process noise is fitted as if
        every measurement were at its frame (the offsets are a small part of an interval).
    r_scale
        Each measurement's variance in units of ``r`` (a knee angle from one knee where the
        other is hidden: 2); the process noise is fitted as if all were ``r``.
    """
    z = np.asarray(z, float)
    if r <= 0 or not math.isfinite(r):
        raise ValueError(f"measurement variance must be > 0, got {r!r}")
    if q is None:
        q = fit_process_noise(z, dt=dt, r=r, events=events, kinks=kinks,
                              event_scale=event_scale, window=window, quiet_from=quiet_from)
    u = _Units(z, dt, r)
    zn, rn = u.series(z), u.r(r)
    offsets = None if offsets_s is None else np.asarray(offsets_s, float) / dt
    if offsets is not None and (offsets.shape != z.shape or not np.isfinite(offsets).all()):
        raise ValueError("offsets_s must be finite, one for each measurement")
    if r_scale is not None and (np.shape(r_scale) != z.shape or not np.all(
            np.asarray(r_scale) > 0)):
        raise ValueError("r_scale must be > 0, one for each measurement")
    jumps = _jumps(len(zn), events, kinks, u.event(event_scale))
    kf, means, covs, means_p, covs_p, Fs, Qs = _filter(zn, rn, u.q(q), jumps, quiet_from,
                                                       u.spread, offsets, r_scale)
    xs, Ps, _, _ = kf.rts_smoother(means, covs, Fs=Fs, Qs=Qs)
    ll, nis = _log_likelihood(zn, means_p, covs_p, rn, offsets, r_scale)
    x, P = u.state_back(xs[:, :, 0], Ps)
    return Smoothed(x, P, float(dt), float(q), float(r),
                    ll - len(zn[np.isfinite(zn)]) * math.log(u.scale), nis,
                    int(np.isfinite(z).sum()))


def central_difference(z: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Rate and acceleration by central differences (``numpy.gradient``)."""
    v = np.gradient(z, dt)
    return v, np.gradient(v, dt)


def butterworth(z: np.ndarray, dt: float, *, cutoff_hz: float, order: int = 4
                ) -> tuple[np.ndarray, np.ndarray]:
    """Zero-lag (forward-backward) Butterworth low-pass, then central differences.

    Returns the filtered series and its rate.
    """
    b, a = butter(order, cutoff_hz * 2.0 * dt)
    f = filtfilt(b, a, z)
    return f, np.gradient(f, dt)
