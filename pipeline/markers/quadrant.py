"""Quadrant markers: discs of four quarters, black and white in turn (a checker's X-corner),
found and measured at their saddle point.

* **Found** as the strongest saddles of the image's grey levels: where the Hessian of the
  image smoothed at a marker's scale has the most negative determinant (scale-normalised,
  ``σ⁴ (I_xy² − I_xx I_yy)``, over a few scales), each at the scale where it is strongest.
* **Measured** at the saddle point: first by OpenCV's :func:`cv2.cornerSubPix` (each
  pixel's gradient about the corner is orthogonal to its direction from it) in a window of
  half the marker's radius, on the image smoothed by 1 px; then by a least-squares fit of a
  blurred checker, ``m + a erf(u/s) erf(v/s)`` (``u``, ``v``: the distances from its two
  edges, each at its own angle, so a camera askew to the marker still fits; ``s``: the blur,
  at least a pixel's width), to the pixels within :data:`FIT_RADII` of the radius: the
  quarters only, not the marker's rim, whose surround (links, background) pulls the
  gradients' corner off, and each pixel the mean of its sub-samples, so the pixel grid's
  phase does not move it either (the gradients' corner of a sharp marker square to the grid
  does move with it). A marker smeared by its motion stays point-symmetric about its
  exposure's mean position, and so is the model: the fit's centre is still there.
* Its **contrast** is the quarters' difference: the amplitude of the grey levels' second
  harmonic around a circle of 0.6 of the radius (black, white, black, white).
"""

from __future__ import annotations

import cmath
import math

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.special import erf

from .centre import Centre

__all__ = ["saddle_candidates", "quadrant_centre", "quadrant_radius", "SCALES"]

SCALES = (1.5, 2.0, 3.0, 4.0, 6.0)
"""The smoothing scales (px) the saddles are looked for at (a marker's radius is about twice
its scale)."""


def _response(frame: np.ndarray, sigma: float) -> np.ndarray:
    """The scale-normalised saddle strength ``σ⁴ (I_xy² − I_xx I_yy)`` (positive at
    saddles)."""
    g = cv2.GaussianBlur(frame.astype(np.float32), (0, 0), sigma)
    ixx = cv2.Sobel(g, cv2.CV_32F, 2, 0, ksize=3)
    iyy = cv2.Sobel(g, cv2.CV_32F, 0, 2, ksize=3)
    ixy = cv2.Sobel(g, cv2.CV_32F, 1, 1, ksize=3)
    return (ixy * ixy - ixx * iyy) * sigma ** 4


def saddle_candidates(frame: np.ndarray, *, most: int = 24,
                      region: tuple[int, int, int, int] | None = None
                      ) -> list[tuple[float, float, float, float]]:
    """The strongest saddles of ``frame`` (inside ``region``: x0, y0, x1, y1), strongest
    first: ``(x, y, scale, strength)``, one per place (within twice its scale)."""
    x0, y0, x1, y1 = region or (0, 0, frame.shape[1], frame.shape[0])
    crop = frame[y0:y1, x0:x1]
    found = []
    for sigma in SCALES:
        r = _response(crop, sigma)
        peaks = (r == cv2.dilate(r, np.ones((3, 3), np.uint8))) & (r > 0)
        ys, xs = np.nonzero(peaks)
        strongest = np.argsort(r[ys, xs])[::-1][:most]
        found += [(float(xs[k] + x0), float(ys[k] + y0), sigma, float(r[ys[k], xs[k]]))
                  for k in strongest]
    found.sort(key=lambda c: -c[3])
    kept: list[tuple[float, float, float, float]] = []
    for c in found:
        if all(math.hypot(c[0] - k[0], c[1] - k[1]) > 2 * max(c[2], k[2]) for k in kept):
            kept.append(c)
        if len(kept) >= most:
            break
    return kept


RING = 0.6
"""The contrast is read around a circle of this fraction of the radius."""
WINDOW = 0.6
"""The saddle point is refined in a window of this fraction of the radius (each side) ..."""
ODD_FRACTION = 0.25
"""A quadrant marker is point-symmetric about its centre: the odd harmonics of the grey levels
around it are below this fraction of the quarters' (a few per cent on real markers; a disc at a
joint of links, an edge: half and more)."""
SMOOTH_PX = 1.0
"""... of the image smoothed by a Gaussian of this sd (px): the noise averaged over more of
the quarters' edges, the saddle where it was (the pattern is point-symmetric)."""
FIT_RADII = 0.75
"""The checker is fitted to the pixels within this fraction of the radius of the saddle."""
PIXEL_BLUR = 0.02
"""The least blur the checker's edges are fitted with, ``s²`` (px²; ``s² = 2σ²``, keeping the
fit's gradients finite on a sharp marker) ..."""
SUBSAMPLES = 3
"""... each pixel the mean of this many by this many sub-samples of the checker (a pixel's
box: a sharp edge square to the grid is a ramp, not an erf)."""


def _fit_checker(frame: np.ndarray, x: float, y: float, radius: float, turn: float
                 ) -> tuple[float, float] | None:
    """The centre of the blurred checker ``m + a erf(u/s) erf(v/s)`` fitted to ``frame``'s
    pixels within :data:`FIT_RADII` of ``radius`` of ``(x, y)`` (its edges starting along
    ``turn`` and across it); ``None`` at the frame's edge, or where the fit ends more than
    half a radius away."""
    reach = FIT_RADII * radius
    x0, y0 = int(math.floor(x - reach)), int(math.floor(y - reach))
    x1, y1 = int(math.ceil(x + reach)) + 1, int(math.ceil(y + reach)) + 1
    h, w = frame.shape[:2]
    if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
        return None
    yy, xx = np.mgrid[y0:y1, x0:x1]
    inside = (xx - x) ** 2 + (yy - y) ** 2 <= reach * reach
    xs, ys = xx[inside].astype(float), yy[inside].astype(float)
    z = frame[y0:y1, x0:x1][inside].astype(float)

    n = SUBSAMPLES
    sub = (np.arange(n) + 0.5) / n - 0.5
    sx, sy = (a.ravel() for a in np.meshgrid(sub, sub))
    gx, gy = xs[:, None] + sx, ys[:, None] + sy          # each pixel's sub-samples
    two_over_root_pi = 2.0 / math.sqrt(math.pi)

    def parts(p):
        """Each sub-sample's offset from the centre (``dx``, ``dy``), its distances from the
        two edges over the blur (``u``, ``v``), and the blur ``s``."""
        cx, cy, t1, t2, blur = p[:5]
        s = math.sqrt(blur * blur + PIXEL_BLUR)
        dx, dy = gx - cx, gy - cy
        return dx, dy, (dy * math.cos(t1) - dx * math.sin(t1)) / s, \
            (dy * math.cos(t2) - dx * math.sin(t2)) / s, s

    def checker(u, v):
        """Each pixel's mean of its sub-samples' ``erf(u) erf(v)``."""
        return (erf(u) * erf(v)).mean(axis=1)

    def residuals(p):
        _, _, u, v, _ = parts(p)
        return p[5] + p[6] * checker(u, v) - z

    def jacobian(p):
        dx, dy, u, v, s = parts(p)
        t1, t2, blur, a = p[2], p[3], p[4], p[6]
        eu, ev = erf(u), erf(v)
        # d erf(distance / s) / d distance
        gu, gv = two_over_root_pi * np.exp(-u * u) / s, two_over_root_pi * np.exp(-v * v) / s
        columns = [(gu * math.sin(t1) * ev + eu * gv * math.sin(t2)),
                   -(gu * math.cos(t1) * ev + eu * gv * math.cos(t2)),
                   gu * (-dy * math.sin(t1) - dx * math.cos(t1)) * ev,
                   eu * gv * (-dy * math.sin(t2) - dx * math.cos(t2)),
                   -(gu * u * ev + eu * gv * v) * blur / s]
        jac = np.empty((len(z), 7))
        for k, col in enumerate(columns):
            jac[:, k] = a * col.mean(axis=1)
        jac[:, 5] = 1.0
        jac[:, 6] = (eu * ev).mean(axis=1)
        return jac

    start = [x, y, turn, turn + 0.5 * math.pi, 0.7]      # (a blur of 0.7 px to start from)
    b = checker(*parts(start)[2:4])
    db = b - b.mean()
    a = float(np.dot(db, z - z.mean()) / max(float(np.dot(db, db)), 1e-9))
    fit = least_squares(residuals, [*start, float(z.mean() - a * b.mean()), a], jac=jacobian,
                        method="lm", max_nfev=100, ftol=1e-6, xtol=1e-6)
    cx, cy = float(fit.x[0]), float(fit.x[1])
    if not fit.success or math.hypot(cx - x, cy - y) > 0.5 * radius:
        return None
    return cx, cy


def _ring(frame: np.ndarray, x: float, y: float, radius: float) -> np.ndarray:
    """The grey levels around a circle of :data:`RING` of ``radius`` about ``(x, y)``
    (bilinear, 32 samples; empty where it leaves the frame)."""
    phi = np.linspace(0.0, 2 * math.pi, 32, endpoint=False)
    r = RING * radius
    px, py = x + r * np.cos(phi), y + r * np.sin(phi)
    h, w = frame.shape[:2]
    if px.min() < 0 or py.min() < 0 or px.max() > w - 2 or py.max() > h - 2:
        return np.zeros(0)
    # (of the pixels the circle's samples lie between only: not the whole frame made float)
    x0, y0 = int(px.min()), int(py.min())
    crop = frame[y0:int(py.max()) + 2, x0:int(px.max()) + 2].astype(np.float32)
    return cv2.remap(crop, (px - x0).astype(np.float32)[None, :],
                     (py - y0).astype(np.float32)[None, :], cv2.INTER_LINEAR)[0]


def quadrant_centre(frame: np.ndarray, x: float, y: float, *, radius: float
                    ) -> Centre | None:
    """The saddle point of the quadrant marker near ``(x, y)`` (see the module's notes), its
    contrast (the quarters' difference) and the mean of its ring; ``None`` where no
    quarters show around it (a ring not point-symmetric: :data:`ODD_FRACTION`) or it is at
    the frame's edge."""
    h, w = frame.shape[:2]
    win = max(int(round(WINDOW * radius)), 2)
    pad = 2 * win + 4                  # the window may move by its size, and the blur's reach
    x0, y0 = int(x) - pad, int(y) - pad
    if x0 < 0 or y0 < 0 or x0 + 2 * pad + 1 > w or y0 + 2 * pad + 1 > h:
        return None
    crop = cv2.GaussianBlur(frame[y0:y0 + 2 * pad + 1, x0:x0 + 2 * pad + 1].astype(np.float32),
                            (0, 0), SMOOTH_PX)
    pt = np.array([[[x - x0, y - y0]]], np.float32)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)
    cv2.cornerSubPix(crop, pt, (win, win), (-1, -1), criteria)
    cx, cy = float(pt[0, 0, 0]) + x0, float(pt[0, 0, 1]) + y0
    if math.hypot(cx - x, cy - y) > radius:
        return None
    ring = _ring(frame, cx, cy, radius)
    if not len(ring):
        return None
    phi = np.linspace(0.0, 2 * math.pi, len(ring), endpoint=False)
    coefficients = [complex(np.mean(ring * np.exp(-1j * k * phi))) for k in (1, 2, 3)]
    harmonic = [2.0 * abs(c) for c in coefficients]
    second = harmonic[1]                                         # the quarters' amplitude
    if max(harmonic[0], harmonic[2]) > ODD_FRACTION * second:  # not point-symmetric: an edge
        return None                                              # or a joint of links
    # (the quarters' edges' turn from the second harmonic's phase: the ring goes as
    # sin 2(φ − turn))
    turn = -0.5 * (cmath.phase(coefficients[1]) + 0.5 * math.pi)
    fitted = _fit_checker(frame, cx, cy, radius, turn)
    if fitted is None:
        return None
    return Centre(*fitted, 2.0 * second, float(ring.mean()), float(radius))


HALF_AMPLITUDE = 0.5
"""A quadrant marker's radius is where its quarters' amplitude around a circle falls below
this fraction of its largest."""


def quadrant_radius(frame: np.ndarray, x: float, y: float, *, most_px: float) -> float | None:
    """The radius of the quadrant marker centred at ``(x, y)``: where the quarters' amplitude
    around circles about it (every half pixel out to ``most_px``) falls below
    :data:`HALF_AMPLITUDE` of its largest, interpolated; ``None`` where it does not fall
    within ``most_px``."""
    radii = np.arange(1.0, most_px + 0.25, 0.5)
    amp = []
    for r in radii:
        ring = _ring(frame, x, y, r / RING)
        if not len(ring):
            break
        phi = np.linspace(0.0, 2 * math.pi, len(ring), endpoint=False)
        amp.append(abs(np.mean(ring * np.exp(-2j * phi))))
    amp = np.asarray(amp)
    if len(amp) < 3:
        return None
    top = int(np.argmax(amp))
    below = np.flatnonzero(amp[top:] < HALF_AMPLITUDE * amp[top])
    if not len(below):
        return None
    k = top + int(below[0])
    a0, a1 = amp[k - 1], amp[k]
    level = HALF_AMPLITUDE * amp[top]
    return float(radii[k - 1] + (a0 - level) / max(a0 - a1, 1e-9) * (radii[k] - radii[k - 1]))
