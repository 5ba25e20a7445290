"""Disc markers: find them in a frame, and measure subpixel centres.

Polarity ``+1`` means light discs on a darker surround, ``-1`` dark discs on a lighter one.
A centre is the background-subtracted intensity-weighted centroid of the disc (the default, and
the most accurate measured here; see ``benchmarks/markers.py``) or a 2-D Gaussian fit. With
motion blur the centroid is the exposure-averaged position, which is what the timestamps
(mid-exposure) refer to.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
from scipy.optimize import least_squares

from .errors import TrackingError

__all__ = ["Measurement", "Candidate", "estimate_noise", "find_candidates", "measure",
           "window", "centroid", "blur_crop", "blur_variance", "crop_blur_variance",
           "find_robot", "RobotDetection"]

LIGHT, DARK = 1, -1
MIN_CONTRAST_SIGMA = 12.0
"""A marker stands at least this many noise σ above its surround ..."""
MIN_CONTRAST = 15.0
"""... and at least this many grey levels."""


class Measurement(NamedTuple):
    """One measured marker: centre (px), contrast and weight above background, blob size."""

    x: float
    y: float
    contrast: float      # peak − background, in grey levels (positive for either polarity)
    background: float
    mass: float          # Σ weights: grows when two discs merge
    radius: float        # from the weighted second moment (uniform disc: r = 2σ)
    cxx: float = math.nan  # weighted central second moments (px²): blur shows in them
    cxy: float = math.nan
    cyy: float = math.nan


@dataclass(frozen=True)
class Candidate:
    x: float
    y: float
    sigma: float
    response: float
    polarity: int


def estimate_noise(a: np.ndarray, b: np.ndarray) -> float:
    """Sensor noise σ (grey levels) from two frames of a static scene (robust MAD)."""
    d = (a[::2, ::2].astype(np.int16) - b[::2, ::2]).ravel()
    # the differences are integers in [-255, 255]: medians from their histogram
    values = np.arange(-255, 256, dtype=np.float64)
    counts = np.bincount(d + 255, minlength=511)
    med = _median_of_counts(values, counts)
    dev = np.abs(values - med)
    order = np.argsort(dev, kind="stable")
    mad = _median_of_counts(dev[order], counts[order])
    if mad == 0.0:  # quantised, nearly noise-free footage
        return max(float(d.std()) / math.sqrt(2.0), 0.3)
    return 1.4826 * mad / math.sqrt(2.0)


def _median_of_counts(values: np.ndarray, counts: np.ndarray) -> float:
    """``np.median`` of the sample holding ``counts[j]`` copies of ``values[j]`` (sorted)."""
    cum = np.cumsum(counts)
    n = int(cum[-1])
    upper = float(values[np.searchsorted(cum, n // 2, side="right")])
    if n % 2:
        return upper
    return (float(values[np.searchsorted(cum, n // 2 - 1, side="right")]) + upper) / 2.0


def _log_response(img: np.ndarray, sigma: float) -> np.ndarray:
    """Scale-normalised negative Laplacian of Gaussian (bright blobs positive)."""
    blur = cv2.GaussianBlur(img, (0, 0), sigma)
    return cv2.Laplacian(blur, cv2.CV_32F, ksize=3, scale=-(sigma * sigma))


def _scale_space(frame: np.ndarray, sigmas) -> tuple[np.ndarray, np.ndarray, list]:
    """Best LoG response over scales for light blobs (the largest) and for dark blobs (the
    smallest, negated), and the responses at every scale (for the scale of a peak).

    Scales from 4 px up are computed on a half-size image (pyrDown) and brought back.
    """
    img = frame.astype(np.float32)
    small = cv2.pyrDown(img)
    h, w = img.shape
    responses = [cv2.resize(_log_response(small, s / 2.0), (w, h),
                            interpolation=cv2.INTER_LINEAR) if s >= 4.0 else
                 _log_response(img, s) for s in sigmas]
    best, low = cv2.max(responses[0], responses[-1]), cv2.min(responses[0], responses[-1])
    for r in responses[1:-1]:
        cv2.max(best, r, dst=best)
        cv2.min(low, r, dst=low)
    return best, -low, responses


def _peaks(best: np.ndarray, responses: list, sigmas, polarity: int, max_candidates: int
           ) -> list[Candidate]:
    peaks = cv2.bitwise_and(cv2.compare(best, cv2.dilate(best, np.ones((5, 5), np.uint8)),
                                        cv2.CMP_EQ), cv2.compare(best, 0.0, cv2.CMP_GT))
    found = cv2.findNonZero(peaks)   # (x, y) in raster order, as np.nonzero gives them
    if found is None:
        return []
    xs, ys = found.reshape(-1, 2).T
    resp = best[ys, xs]
    order = np.argsort(resp)[::-1]

    def scale_of(idx):   # each peak's scale: the first with the strongest response there
        at = np.stack([r[ys[idx], xs[idx]] for r in responses])
        return np.asarray(sigmas, np.float32)[at.argmax(0) if polarity > 0 else at.argmin(0)]

    scale = scale_of(order[:8 * max_candidates])     # the peaks looked at, as a rule
    out: list[Candidate] = []
    for n, k in enumerate(order):
        if n == len(scale):
            scale = np.concatenate([scale, scale_of(order[n:])])
        x, y, s = float(xs[k]), float(ys[k]), float(scale[n])
        if any((c.x - x) ** 2 + (c.y - y) ** 2 < (1.5 * max(c.sigma, s)) ** 2 for c in out):
            continue
        out.append(Candidate(x, y, s, float(resp[k]), polarity))
        if len(out) >= max_candidates:
            break
    return out


def find_candidates(frame: np.ndarray, *, polarities=(1, -1),
                    sigmas=(2.0, 2.8, 4.0, 5.6, 8.0), max_candidates: int = 24,
                    half_size: bool = False) -> dict[int, list[Candidate]]:
    """Blob candidates over the whole frame (scale-space LoG maxima), strongest first,
    for each polarity asked for. ``half_size`` searches a half-size copy (4× faster; for
    markers of 8 px and more), returning full-size coordinates and scales."""
    if half_size:
        small = cv2.pyrDown(frame)
        found = find_candidates(small, polarities=polarities,
                                sigmas=tuple(s / 2 for s in sigmas if s >= 2.8),
                                max_candidates=max_candidates)
        return {p: [Candidate(2 * c.x + 0.5, 2 * c.y + 0.5, 2 * c.sigma, c.response, p)
                    for c in cs] for p, cs in found.items()}
    best_l, best_d, responses = _scale_space(frame, sigmas)
    out = {}
    if 1 in polarities:
        out[1] = _peaks(best_l, responses, sigmas, 1, max_candidates)
    if -1 in polarities:
        out[-1] = _peaks(best_d, responses, sigmas, -1, max_candidates)
    return out


_WINDOWS: dict[float, tuple] = {}

CENTRE_TOLERANCE_PX = 0.75
"""How far (px, along x and along y) a centroid may lie from its window's centre pixel: the
window reaches 1.5 px beyond the disc, so the disc's anti-aliased edge stays inside it."""


def _window(rw: float) -> tuple:
    """Cached integer-centred window: half size and size of the whole window (the disc and
    the ring around it), the ring mask, half size and size of the disc's own square, the
    disc mask on it (255/0) and the moment basis on it (rows 1, x, y over the disc's
    pixels, 0 outside it)."""
    win = _WINDOWS.get(rw)
    if win is None:
        r_out = rw + 2.5
        half = int(math.ceil(r_out)) + 1
        yy, xx = np.mgrid[-half:half + 1, -half:half + 1]
        d2 = xx * xx + yy * yy
        ring = np.where((d2 > (rw + 0.5) ** 2) & (d2 <= r_out * r_out), 255, 0).astype(np.uint8)
        h_in = int(math.floor(rw))       # the disc d² <= rw² lies within this square
        yy, xx = np.mgrid[-h_in:h_in + 1, -h_in:h_in + 1]
        disc = xx * xx + yy * yy <= rw * rw
        inner = np.where(disc, 255, 0).astype(np.uint8)
        basis = np.stack([np.ones(inner.size), (xx + h_in).ravel(), (yy + h_in).ravel()])
        win = _WINDOWS[rw] = (half, 2 * half + 1, ring, h_in, 2 * h_in + 1, inner,
                              (basis * disc.ravel()).astype(np.float64))
    return win


_WEIGHTS: dict[tuple[int, float], np.ndarray] = {}


def _weights_table(polarity: int, level: float) -> np.ndarray:
    """Lookup table from grey level to weight: the marker's intensity above ``level``
    (light markers: the grey level; dark ones: 255 minus it), rounded half to even and
    floored at 0, as OpenCV's saturating uint8 subtraction gives it; float64, so that the
    weights' sums need no conversion (cached)."""
    key = (polarity, level)
    table = _WEIGHTS.get(key)
    if table is None:
        grey = np.arange(256.0)
        intensity = grey if polarity > 0 else 255.0 - grey
        table = _WEIGHTS[key] = np.clip(np.rint(intensity - level), 0, 255)
    return table


def measure(frame: np.ndarray, x: float, y: float, *, radius: float, polarity: int,
            noise: float, blur_px: float = 0.0, method: str = "centroid",
            iterations: int = 3, with_radius: bool = True,
            background: float | None = None) -> Measurement | None:
    """Subpixel centre of the disc marker near ``(x, y)`` in a ``uint8`` frame.

    The window is a circle of radius ``radius + 1.5 + blur_px/2`` (blur rounded up to 0.5 px)
    about a pixel; the background is the mean of a ring just outside it; weights are the
    intensity above background less 2.5 noise σ, so background noise carries no weight and
    the window's position within :data:`CENTRE_TOLERANCE_PX` of the centre does not bias the
    centroid. The window starts at the pixel nearest ``(x, y)`` and moves to the pixel
    nearest the centroid, up to ``iterations`` times, while the centroid lies farther than
    that from the window's centre. Returns ``None`` when
    no disc stands out of the noise or the window leaves the frame. ``background`` (grey
    levels), when known from the previous frame, is used instead of the ring mean.
    """
    c = centroid(frame, x, y, window(radius, blur_px), polarity, noise, background, iterations)
    if c is None:
        return None
    cx, cy, peak, bg, mass, mo = c
    size = math.sqrt(2.0 * (mo["mu20"] + mo["mu02"]) / mass) if with_radius else math.nan
    m = (cx, cy, peak, bg, mass, size, mo["mu20"] / mass, mo["mu11"] / mass, mo["mu02"] / mass)
    if method == "gaussian":
        return _gaussian_fit(frame, m, radius=radius, polarity=polarity)
    return Measurement(*m)


def window(radius: float, blur_px: float = 0.0) -> tuple:
    """The measuring window of :func:`measure` for a marker of ``radius`` blurred over
    ``blur_px`` (cached; for :func:`centroid`)."""
    return _window(radius + 1.5 + 0.25 * math.ceil(2.0 * blur_px))


def centroid(frame: np.ndarray, x: float, y: float, win: tuple, polarity: int,
             noise: float, background: float | None = None, iterations: int = 3,
             second_moments: bool = True, out: tuple | None = None):
    """The core of :func:`measure` in the window ``win`` (from :func:`window`).

    Returns ``(x, y, contrast, background, mass, moments)`` or ``None``. ``moments`` are
    OpenCV's moments of the weights; without ``second_moments`` they are ``None`` and the
    sums come from one product with the window's moment basis instead (the same exact
    integer sums, at less cost: this runs for every marker in every frame). ``out``, a
    float64 array the size of the disc's square and a flat view of it, receives the weights
    (no allocation).
    """
    h, w = frame.shape[:2]
    half, n, ring, h_in, n_in, inner, basis = win
    mo = None
    lift = 2.5 * noise
    ix, iy = int(round(x)), int(round(y))
    for _ in range(max(iterations, 1)):
        x0, y0 = ix - half, iy - half
        if x0 < 0 or y0 < 0 or x0 + n > w or y0 + n > h:
            return None
        if background is None:
            around = frame[y0:y0 + n, x0:x0 + n]
            bg = cv2.mean(around if polarity > 0 else cv2.bitwise_not(around), ring)[0]
        else:
            bg = background if polarity > 0 else 255.0 - background
        # the weights vanish outside the disc: only its own square is read
        x0, y0 = ix - h_in, iy - h_in
        level = bg + lift
        whole = round(level)
        # p − level rounded half to even is p − round(level), except at exact halves
        wts = cv2.LUT(frame[y0:y0 + n_in, x0:x0 + n_in],
                      _weights_table(polarity, level if abs(level - whole) == 0.5 else whole),
                      None if out is None else out[0])
        if second_moments:
            wts = cv2.bitwise_and(wts, wts, mask=inner)
            mo = cv2.moments(wts)
            mass, m10, m01 = mo["m00"], mo["m10"], mo["m01"]
        else:                             # the basis is 0 outside the disc
            mass, m10, m01 = basis.dot(wts.reshape(-1) if out is None else out[1]).tolist()
        if mass <= 0.0:
            return None
        peak = cv2.minMaxLoc(wts, inner)[1] + lift
        if peak < 6.0 * noise:
            return None
        cx = x0 + m10 / mass
        cy = y0 + m01 / mass
        if abs(cx - ix) <= CENTRE_TOLERANCE_PX and abs(cy - iy) <= CENTRE_TOLERANCE_PX:
            break
        ix, iy = round(cx), round(cy)
    return cx, cy, peak, bg if polarity > 0 else 255.0 - bg, mass, mo


def _blur_disc_radius(radius: float, blur_px: float) -> float:
    """Radius of the disc whose blur :func:`blur_variance` measures (a ring around it gives
    the background)."""
    return radius + 1.5 + 0.5 * blur_px


def blur_crop(frame: np.ndarray, x: float, y: float, *, radius: float, blur_px: float):
    """A copy of the square of pixels :func:`blur_variance` reads about ``(x, y)``, with
    ``(x, y)`` in the copy's coordinates, for :func:`crop_blur_variance` (now or later);
    None if the square leaves the frame."""
    half = int(math.ceil(_blur_disc_radius(radius, blur_px) + 2.5)) + 1   # the ring's edge
    x0, y0, n = int(round(x)) - half, int(round(y)) - half, 2 * half + 1
    h, w = frame.shape[:2]
    if x0 < 0 or y0 < 0 or x0 + n > w or y0 + n > h:
        return None
    return frame[y0:y0 + n, x0:x0 + n].copy(), x - x0, y - y0


def blur_variance(frame: np.ndarray, x: float, y: float, *, radius: float, polarity: int,
                  direction: tuple[float, float], blur_px: float) -> float:
    """Second moment along ``direction`` minus across it (px²), without a noise threshold.

    A disc smeared over a length ``b`` has ``b²/12`` more variance along its motion than
    across it, so this measures the exposure: ``b = speed × exposure``. Returns NaN if the
    window leaves the frame.
    """
    crop = blur_crop(frame, x, y, radius=radius, blur_px=blur_px)
    if crop is None:
        return math.nan
    return crop_blur_variance(*crop, radius=radius, polarity=polarity, direction=direction,
                              blur_px=blur_px)


def crop_blur_variance(crop: np.ndarray, x: float, y: float, *, radius: float, polarity: int,
                       direction: tuple[float, float], blur_px: float) -> float:
    """:func:`blur_variance` on a square from :func:`blur_crop` (``(x, y)`` in its
    coordinates)."""
    rw = _blur_disc_radius(radius, blur_px)
    n = crop.shape[0]
    p = crop.astype(np.float64) * polarity
    yy, xx = np.mgrid[0:n, 0:n]
    d2 = (xx - x) ** 2 + (yy - y) ** 2
    ring = (d2 > (rw + 0.5) ** 2) & (d2 <= (rw + 2.5) ** 2)
    wts = np.where(d2 <= rw * rw, p - p[ring].mean(), 0.0)
    mass = wts.sum()
    if mass <= 0:
        return math.nan
    cx, cy = (wts * xx).sum() / mass, (wts * yy).sum() / mass
    ux, uy = direction
    along = ((xx - cx) * ux + (yy - cy) * uy) ** 2
    across = (-(xx - cx) * uy + (yy - cy) * ux) ** 2
    return float((wts * (along - across)).sum() / mass)


def _gaussian_fit(frame: np.ndarray, m: tuple, *, radius: float, polarity: int
                  ) -> Measurement | None:
    """Refine a centroid by least-squares fit of a 2-D Gaussian plus constant background."""
    cx, cy, peak, bg, mass, rad = m[:6]
    half = int(math.ceil(radius + 3))
    x0, y0 = int(round(cx)) - half, int(round(cy)) - half
    patch = frame[y0:y0 + 2 * half + 1, x0:x0 + 2 * half + 1].astype(float) * polarity
    yy, xx = np.mgrid[0:patch.shape[0], 0:patch.shape[1]]

    def resid(p):
        a, mx, my, s, b = p
        return (b + a * np.exp(-((xx - mx) ** 2 + (yy - my) ** 2) / (2 * s * s)) - patch).ravel()

    p0 = (peak, cx - x0, cy - y0, radius / 1.5, bg * polarity)
    fit = least_squares(resid, p0, method="lm")
    a, mx, my, s, b = fit.x
    return Measurement(mx + x0, my + y0, a, b * polarity, mass, rad, *m[6:])


@dataclass(frozen=True)
class RobotDetection:
    """The four joint markers found in one frame, in the order B, A, D, F."""

    positions: np.ndarray      # (4, 2) px
    polarity: int
    radius: float              # marker radius, px
    contrast: float            # mean contrast above background
    link_length_px: float
    link_spread: float         # relative spread of the four link lengths


@functools.lru_cache(maxsize=None)
def _combinations(n: int) -> np.ndarray:
    """Every choice of 4 of ``n`` indices, ``(C(n, 4), 4)`` (read-only, cached)."""
    combos = np.array(list(itertools.combinations(range(n), 4)), np.intp).reshape(-1, 4)
    combos.flags.writeable = False
    return combos


def _rhombi(points: np.ndarray, combos: np.ndarray):
    """Order every 4-point combination as B (top), A (left), D (right), F (bottom).

    Returns the ordered points ``(n, 4, 2)``, the relative spread of the four link lengths
    ``(n,)`` and whether A and D lie on opposite sides of the B–F axis ``(n,)``.
    """
    pts = points[combos]                                     # (n, 4, 2)
    order = np.argsort(pts[:, :, 1], axis=1)
    pts = np.take_along_axis(pts, order[:, :, None], axis=1)  # by image y: B, ?, ?, F
    mid = pts[:, 1:3]
    swap = mid[:, 0, 0] > mid[:, 1, 0]
    mid = np.where(swap[:, None, None], mid[:, ::-1], mid)   # A: smaller x
    ordered = np.stack([pts[:, 0], mid[:, 0], mid[:, 1], pts[:, 3]], axis=1)
    b, a, d, f = (ordered[:, k] for k in range(4))
    links = np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(a - f, axis=1),
                      np.linalg.norm(b - d, axis=1), np.linalg.norm(d - f, axis=1)], axis=1)
    spread = links.std(axis=1) / links.mean(axis=1)
    axis = f - b
    side = lambda q: axis[:, 0] * (q[:, 1] - b[:, 1]) - axis[:, 1] * (q[:, 0] - b[:, 0])  # noqa
    opposite = side(a) * side(d) < 0
    return ordered, spread, opposite, links.mean(axis=1)


def find_robot(frame: np.ndarray, *, noise: float, polarity: int | None = None,
               diameter_px: float | None = None, path: str = "frame") -> RobotDetection:
    """Find B, A, D, F in a static frame from the linkage's topology.

    Every set of four strong blob candidates (of either polarity, unless given) is scored as a
    rhombus (four equal links, B on top, F at the bottom, A left, D right); the best one wins.
    Large frames are searched at half size first, then at full size if nothing was found.
    """
    big = min(frame.shape[:2]) >= 600 and (diameter_px is None or diameter_px >= 8)
    if big:
        try:
            return _find_robot(frame, noise, polarity, diameter_px, path, half_size=True)
        except TrackingError:
            pass
    return _find_robot(frame, noise, polarity, diameter_px, path, half_size=False)


def _find_robot(frame, noise, polarity, diameter_px, path, *, half_size) -> RobotDetection:
    polarities = (LIGHT, DARK) if polarity is None else (polarity,)
    best = None
    all_cands = find_candidates(frame, polarities=polarities, max_candidates=12,
                                half_size=half_size)
    for pol in polarities:
        cands = all_cands[pol]
        if diameter_px is not None:
            want = diameter_px / 2 / math.sqrt(2)
            cands = [c for c in cands if 0.5 * want <= c.sigma <= 2.0 * want] or cands
        meas = []
        for c in cands:
            r = diameter_px / 2 if diameter_px else c.sigma * math.sqrt(2)
            m = measure(frame, c.x, c.y, radius=r, polarity=pol, noise=noise)
            if m is not None:
                m = measure(frame, m.x, m.y, radius=m.radius if not diameter_px else r,
                            polarity=pol, noise=noise) or m
                if m.contrast >= max(MIN_CONTRAST_SIGMA * noise, MIN_CONTRAST) and \
                        m.radius >= 1.0:
                    meas.append(m)
        if len(meas) < 4:
            continue
        combos = _combinations(len(meas))
        pts = np.array([[m.x, m.y] for m in meas])
        radii = np.array([m.radius for m in meas])[combos]
        contrast = np.array([m.contrast for m in meas])[combos]
        ordered, spread, opposite, link = _rhombi(pts, combos)
        size_spread = radii.std(axis=1) / radii.mean(axis=1)
        score = spread + 0.5 * size_spread - 0.02 * np.log(contrast.min(axis=1) + 1.0)
        similar = contrast.min(axis=1) * 3.0 >= contrast.max(axis=1)
        score[~opposite | ~similar | (link < 3 * radii.mean(axis=1))] = np.inf
        j = int(np.argmin(score))
        if np.isfinite(score[j]) and (best is None or score[j] < best[0]):
            best = (float(score[j]), ordered[j], pol, float(radii[j].mean()),
                    float(contrast[j].mean()), float(spread[j]))
    if best is None or best[5] > 0.2:
        raise TrackingError(f"video {path}: no four markers forming the robot's linkage were "
                            "found in the first frame (markers missing, or not disc markers)")
    _, ordered, pol, radius, contrast, spread = best
    if diameter_px:
        radius = diameter_px / 2
    links = [np.hypot(*(ordered[i] - ordered[j])) for i, j in ((0, 1), (1, 3), (0, 2), (2, 3))]
    return RobotDetection(ordered, pol, radius, contrast, float(np.mean(links)), spread)
