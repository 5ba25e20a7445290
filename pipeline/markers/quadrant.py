"""Quadrant markers: discs of four quarters, black and white in turn (a checker's X-corner),
found and measured at their saddle point.

* **Found** as the strongest saddles of the image's grey levels: where the Hessian of the
  image smoothed at a marker's scale has the most negative determinant (scale-normalised,
  ``σ⁴ (I_xy² − I_xx I_yy)``, over a few scales), each at the scale where it is strongest.
* **Measured** at the saddle point to a fraction of a pixel by OpenCV's
  :func:`cv2.cornerSubPix` (each pixel's gradient about the corner is orthogonal to its
  direction from it: exact at an X-corner, whatever the pattern's turn and contrast) in a
  window of half the marker's radius, on the image smoothed by 1 px. A marker smeared by
  its motion stays point-symmetric about its exposure's mean position, so the saddle is
  still at its centre.
* Its **contrast** is the quarters' difference: the amplitude of the grey levels' second
  harmonic around a circle of 0.6 of the radius (black, white, black, white).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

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
    harmonic = [2.0 * abs(np.mean(ring * np.exp(-1j * k * phi))) for k in (1, 2, 3)]
    second = harmonic[1]                                         # the quarters' amplitude
    if max(harmonic[0], harmonic[2]) > ODD_FRACTION * second:  # not point-symmetric: an edge
        return None                                              # or a joint of links
    return Centre(cx, cy, 2.0 * second, float(ring.mean()), float(radius))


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
