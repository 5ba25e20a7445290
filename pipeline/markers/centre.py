"""One marker's centre, measured from the marker alone (and the frame's noise).

Polarity ``+1`` means light discs on a darker surround, ``-1`` dark discs on a lighter one.

A marker on a real robot is rarely alone: its links run into it, often brighter than the
background; the foot's marker sits on the ground line; a backing disc may or may not be there;
and during a 1 ms exposure a fast marker smears by as much as its own size, dragging its links
with it. A centre must come from the marker, not from that surround. Two measurements do it:

* :func:`edge_centre` — the marker's edge along rays from the estimated centre. On each ray the
  edge lies half-way between the marker's level and the level just beyond it *on that ray*, so
  a link, the ground line or a backing disc next to the marker moves no edge; a ray whose
  surround is not uniform (a link's side, another marker) is not used. A circle fitted to the
  edges gives the centre and the half-level radius. This is exact for a still marker and for
  a short smear, and cheap.
* :func:`smear_centre` — for a marker smeared by more than a fraction of its radius. During the
  exposure the marker disc, its backing disc and its links (bands of measured width from the
  joint towards the neighbouring joints) translate together by the smear vector, over a
  background that stays; each pixel is the exposure-average of what covered it, which is
  computed in closed form (the time each layer covers a point is an interval). The levels are
  solved by linear least squares and the centre (and, until the exposure is known, the smear
  length) by Gauss-Newton. The centre is the exposure-averaged position, which is what a
  frame's mid-exposure timestamp refers to. A body part beside the marker (a casing above the
  body's marker, a plate under the foot's) smears with it; where its straight edge was found
  on the still frame, it is one more layer, a half-plane, and it stays one where it explains
  the smeared pixels (else it was texture or the ground, which does not move).

:func:`measure_marker` chooses between them by the expected smear; :func:`marker_look` measures on a
still frame what the model needs (radius, contrast, backing disc, link widths, a body edge).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import NamedTuple, Sequence

import cv2
import numpy as np
from scipy.optimize import least_squares

from . import layers, rays

__all__ = ["Centre", "MarkerLook", "estimate_noise", "edge_centre", "smear_centre",
           "measure_marker", "marker_look", "spatial_noise", "edge_reach_px", "in_view",
           "min_contrast", "edges_tried", "SMEAR_MODEL_RADII", "MARKER_FLOOR_PX"]
MIN_CONTRAST_SIGMA = 12.0
"""A marker stands at least this many noise σ above its surround ..."""
MIN_CONTRAST = 15.0
"""... and at least this many grey levels of 8 bits (scaled to the frame's depth: 240 at 12
bits)."""


def min_contrast(noise: float, bit_depth: int = 8) -> float:
    """The least contrast (grey levels) of a marker in frames of this noise and depth."""
    return max(MIN_CONTRAST_SIGMA * noise, MIN_CONTRAST * 2.0 ** (bit_depth - 8))
SMEAR_MODEL_RADII = 0.5
"""A marker smeared by more than this many of its radii is measured by :func:`smear_centre`
(below it the edges are good to a few hundredths of a pixel; see ``benchmarks/markers.py``)."""
OUTLIER_SIGMAS = 4.0
"""Pixels whose residual from the layer model exceeds this many robust σ of the residuals
are left out of its fit."""
MARKER_FLOOR_PX = 0.02
"""The systematic error of a marker's centre (px) on the scenes measured (links, smear, the
ground line, codecs; see ``benchmarks/accuracy.py``): it does not average out over frames, and
still frames of a lossy codec, which show next to no noise, must not make it look smaller."""
RAY_STEP_PX = 0.5
HALO_PX = 1.5
"""The level beyond an edge is read this far outside the marker's outer boundary (the edge's
anti-aliasing and the interpolation reach about a pixel) ..."""
HALO_SIGMAS = 2.0
"""... or this many of the edge's blur σ (:func:`edge_blur_px`), where that is further: a
blurred step has all but settled there (96–98 % of its height, the rays' own smoothing
counted or not). A sharp edge's σ is below
``HALO_PX / HALO_SIGMAS`` (the halo stays :data:`HALO_PX`; ``tests/test_markers.py``); a
projection of colour, whose chroma is upsampled from 4:2:0 planes, blurs it by more than a
pixel, and a surround read nearer than the blur reaches shrinks the marker and puts a false
backing disc round it."""


class Centre(NamedTuple):
    """One measured marker.

    ``contrast`` is the marker's level above its surround and ``background`` the surround's
    level, both in the frame's grey levels (contrast positive for either polarity). ``radius``
    is the half-level radius of the edge (px). ``edges`` counts the rays whose edge was used
    (0 when the smear model measured it); ``smear_px`` is the smear length the model fitted or
    was given, ``rms`` its residual (grey levels), both NaN for the edge measurement;
    ``edge_rms_px`` is the used edges' RMS distance from the fitted circle (NaN for the
    model); ``edge_ratio`` the layer model's residual with a body edge over that without it,
    where both were fitted (:func:`smear_centre`).
    """

    x: float
    y: float
    contrast: float
    background: float
    radius: float
    edges: int = 0
    smear_px: float = math.nan
    rms: float = math.nan
    edge_rms_px: float = math.nan
    edge_ratio: float = math.nan


@dataclass(frozen=True)
class MarkerLook:
    """What one marker looks like, measured on a still frame (:func:`marker_look`).

    ``link_widths_px`` follows the order of the link directions it was measured with;
    ``backing_radius_px`` is ``None`` without a backing disc; ``halo_px`` is measured from
    the blur of its edge by :func:`marker_look` (:data:`HALO_SIGMAS`; else
    :data:`HALO_PX`). ``body_edges`` are straight
    edges of body parts beside the marker that may move with it (:func:`_body_edge`), each
    ``(m_x, m_y, distance_px)``: the unit normal away from the marker and the distance.
    """

    radius_px: float
    polarity: int
    contrast: float
    link_widths_px: tuple[float, ...] = ()
    backing_radius_px: float | None = None
    body_edges: tuple[tuple[float, float, float], ...] = ()
    halo_px: float = HALO_PX
    """How far beyond its edge the marker's surround is read (:data:`HALO_SIGMAS`)."""


def estimate_noise(a: np.ndarray, b: np.ndarray) -> float:
    """Sensor noise σ (grey levels) from two frames of a static scene (robust MAD)."""
    top = int(np.iinfo(a.dtype).max)
    d = (a[::2, ::2].astype(np.int32) - b[::2, ::2]).ravel()
    # the differences are integers in [-top, top]: medians from their histogram
    values = np.arange(-top, top + 1, dtype=np.float64)
    counts = np.bincount(d + top, minlength=2 * top + 1)
    med = _median_of_counts(values, counts)
    dev = np.abs(values - med)
    order = np.argsort(dev, kind="stable")
    mad = _median_of_counts(dev[order], counts[order])
    if mad == 0.0:  # quantised, nearly noise-free footage
        return max(float(d.std()) / math.sqrt(2.0), 0.3)
    return 1.4826 * mad / math.sqrt(2.0)


def spatial_noise(frame: np.ndarray) -> float:
    """Sensor noise σ (grey levels) from one frame's fine structure: the median absolute
    response to the kernel ``[[1, −2, 1], [−2, 4, −2], [1, −2, 1]]`` (which cancels smooth
    shading and edges), scaled to a σ (Immerkær's estimator, made robust). A lossy codec that
    freezes still frames hides the noise from frame differences, not from this."""
    kernel = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    small = frame[::2, ::2] if min(frame.shape[:2]) >= 200 else frame
    response = cv2.filter2D(small.astype(np.float32), -1, kernel)[1:-1, 1:-1]
    # |response| of pure noise is half-normal with σ·6: median = 0.6745·6σ
    return max(float(np.median(np.abs(response))) / (0.6745 * 6.0), 0.3)


def _median_of_counts(values: np.ndarray, counts: np.ndarray) -> float:
    """``np.median`` of the sample holding ``counts[j]`` copies of ``values[j]`` (sorted)."""
    cum = np.cumsum(counts)
    n = int(cum[-1])
    upper = float(values[np.searchsorted(cum, n // 2, side="right")])
    if n % 2:
        return upper
    return (float(values[np.searchsorted(cum, n // 2 - 1, side="right")]) + upper) / 2.0


@functools.lru_cache(maxsize=None)
def _rays(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors of ``n`` rays evenly spread around the circle: cosines and sines."""
    phi = 2.0 * np.pi * np.arange(n) / n
    cos, sin = np.cos(phi), np.sin(phi)
    cos.flags.writeable = sin.flags.writeable = False
    return cos, sin


def _ray_count(radius: float) -> int:
    """Rays about 1.5 px apart along the edge, a multiple of 4 from 32 to 48 (on a small
    marker with wide links a ray beside a link's is dropped with it: 32 keep enough)."""
    return min(max(4 * round(2.0 * math.pi * radius / 6.0), 32), 48)


ITERATION_ROOM_PX = 2
"""The edge measurement reads a square this much wider than the rays need, in which its
estimate may move (by more, it is not the marker near the guess; after a rough first guess
of the radius and centre, half that radius more)."""
EDGE_BLUR_PX = 0.5
"""The rays of :func:`edge_centre` read the image smoothed by a Gaussian of this σ (px):
bilinear interpolation between pixels then follows an edge without a bias that depends on
where the edge falls between pixels (pixel locking, 0.02–0.03 px on a 12 px marker without
it, a third of that with it; the smoothing is symmetric, so it moves no centre)."""


_SMOOTHING = cv2.getGaussianKernel(5, EDGE_BLUR_PX).astype(np.float32)[:, 0]
"""The Gaussian of :data:`EDGE_BLUR_PX` (5 taps: to 4 σ)."""


def _window(shape: tuple[int, ...], x: float, y: float, half: int
            ) -> tuple[int, int, int, int] | None:
    """The square within ``half`` px of the pixel nearest ``(x, y)``, clipped to a frame of
    ``shape``, as ``(x0, y0, x1, y1)``; ``None`` if nothing of it is inside."""
    h, w = shape[:2]
    ix, iy = int(round(x)), int(round(y))
    x0, y0 = max(ix - half, 0), max(iy - half, 0)
    x1, y1 = min(ix + half + 1, w), min(iy + half + 1, h)
    return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None


def _smoothed_crop(frame: np.ndarray, x: float, y: float, half: int, polarity: int):
    """:func:`_crop` smoothed by :data:`EDGE_BLUR_PX` (for the rays), in one filtering."""
    box = _window(frame.shape, x, y, half)
    if box is None:
        return None, 0.0, 0.0
    x0, y0, x1, y1 = box
    # (a dark marker's crop negated by the filter)
    img = cv2.sepFilter2D(frame[y0:y1, x0:x1], cv2.CV_32F, _SMOOTHING, polarity * _SMOOTHING,
                          borderType=cv2.BORDER_REPLICATE)
    return img, x - x0, y - y0


def edge_reach_px(radius: float, smear: tuple[float, float] = (0.0, 0.0),
                  halo: float = HALO_PX) -> float:
    """How far from a marker's centre (px) :func:`edge_centre` reads the image: the marker,
    its edge and the surround beyond it must lie this far inside the frame (a marker cut by
    the image's edge has no edge to measure; its centre would be off by a tenth of a pixel).
    The surround is read ``halo`` beyond the smeared marker and 1.5 px further,
    interpolated, on the smoothed image."""
    return (radius + 0.5 * math.hypot(*smear) + halo + (_FURTHER + 1) * RAY_STEP_PX
            + 3.0 * EDGE_BLUR_PX + 1.0)


def in_view(shape: tuple[int, ...], x: float, y: float, reach: float) -> bool:
    """Whether ``(x, y)`` lies at least ``reach`` px inside a frame of ``shape``."""
    h, w = shape[:2]
    return reach <= x <= w - 1 - reach and reach <= y <= h - 1 - reach


def _crop(frame: np.ndarray, x: float, y: float, half: int, polarity: int):
    """The square of ``frame`` within ``half`` px of the pixel nearest ``(x, y)`` (clipped to
    the frame) as float32, negated for dark markers, and ``(x, y)`` in its coordinates."""
    box = _window(frame.shape, x, y, half)
    if box is None:
        return None, 0.0, 0.0
    x0, y0, x1, y1 = box
    img = frame[y0:y1, x0:x1].astype(np.float32)
    if polarity < 0:
        np.negative(img, out=img)
    return img, x - x0, y - y0


def edge_centre(frame: np.ndarray, x: float, y: float, *, radius: float, polarity: int,
                smear: tuple[float, float] = (0.0, 0.0), noise: float = 1.0,
                contrast: float | None = None, radius_known: bool = False,
                iterations: int = 3, halo: float = HALO_PX) -> Centre | None:
    """Centre of the disc marker near ``(x, y)`` from its edge along rays.

    Each ray is sampled every half pixel (bilinear) on the image smoothed by
    :data:`EDGE_BLUR_PX` (the loops are compiled: :mod:`pipeline.markers.rays`). The marker's
    level is the mean within a pixel of the centre; the level beyond the edge is read on the same
    ray just outside the marker's outer boundary (the edge plus half the ``smear`` along the ray,
    plus ``halo``: :data:`HALO_PX`, or the look's ``halo_px``); the edge is where the ray first
    falls half-way between the two. A ray is not used when the marker does not stand out of
    that surround by 0.4 of its ``contrast`` (the first frame's, when known), or when the
    surround is not uniform: along the ray over 1.5 px, and between neighbouring rays (a
    link's side, another marker). A circle fitted to
    the edges (radius and centre, linear least squares) moves the estimate; this is repeated
    up to ``iterations`` times, until it moves by less than :data:`pipeline.markers.rays.SETTLED_PX`
    (within :data:`ITERATION_ROOM_PX` of the guess). When the usable edges lie on one side only
    (a marker on the ground line, among its links) and ``radius_known``, the circle keeps
    ``radius``; when it is not known (a first guess, off by up to about half itself), the rays
    are first sized and centred on every edge found on them. An edge far off the fitted circle
    (:data:`pipeline.markers.rays.OUTLIER_SIGMAS`) is left out and the circle fitted again.
    Returns ``None`` when fewer than a quarter of the rays (and fewer than 6) are usable, when
    they do not pin the centre, or when the marker and its surround do not lie wholly inside the
    frame (:func:`edge_reach_px`).

    A smear shorter than about the radius makes the half-level edge a slightly pinched
    circle, symmetric about the exposure-averaged centre: beyond that, use
    :func:`smear_centre`.
    """
    cx, cy = float(x), float(y)
    room = ITERATION_ROOM_PX
    if not radius_known:   # size and centre the rays on the marker's steepest edges first
        got = _rough_centre(frame, cx, cy, radius, polarity)
        if got is None:
            return None
        cx, cy, radius = got          # measured on every edge found: known well enough
        radius_known = True
        room += int(math.ceil(0.5 * radius))     # (but the centre only to half of it)
    geo = _geometry(radius, math.hypot(*smear), halo=halo)
    reach = edge_reach_px(radius, smear, halo)
    if not in_view(frame.shape, cx, cy, reach):
        return None
    # the smoothed image about the guess, wide enough for the estimate to move by `room`
    img, ox, oy = _smoothed_crop(frame, cx, cy, int(math.ceil(reach)) + room, polarity)
    x0, y0 = cx - ox, cy - oy                    # the crop's origin in the frame
    # (the estimate keeps its surround inside the crop, so inside the frame)
    fitted, x1, y1, a0, used, surround, rms, inside = rays.edge_centre(
        img, ox, oy, reach, geo.cos, geo.sin, float(smear[0]), float(smear[1]), radius,
        halo, geo.first, _FURTHER, RAY_STEP_PX, geo.samples, noise,
        -1.0 if contrast is None else contrast, radius_known, iterations)
    if not fitted:
        return None
    return Centre(x0 + x1, y0 + y1, inside - surround, polarity * surround, a0, used,
                  edge_rms_px=rms)


def _rough_centre(frame: np.ndarray, x: float, y: float, radius: float, polarity: int
                  ) -> tuple[float, float, float] | None:
    """Centre and radius of a marker from a guess off by up to about half the radius: the
    circle through the steepest descent along each of rays twice the guessed radius long,
    repeated until it settles (at most 4 times). Rays whose edge lies far off that circle (an
    object touching the marker, whose edge they found instead) are left out and the circle
    fitted again (:func:`pipeline.markers.rays.robust_circle`)."""
    for _ in range(4):
        n = _ray_count(radius)
        geo = _geometry(2.0 * radius, n=n)
        img, ox, oy = _smoothed_crop(frame, x, y, geo.half, polarity)
        if img is None:
            return None
        edge, ok = rays.steepest_edges(img, ox, oy, geo.cos, geo.sin, RAY_STEP_PX,
                                       geo.samples, max(int(0.3 * radius / RAY_STEP_PX), 1))
        fitted, grown, dx, dy = rays.robust_circle(geo.cos[ok], geo.sin[ok], edge[ok])
        if not fitted or not 0.5 <= grown <= 2.0 * radius:
            return None
        x, y = x + dx, y + dy
        settled = abs(grown - radius) < 0.2 and dx * dx + dy * dy < 0.04
        radius = float(grown)
        if settled:
            break
    return x, y, radius


@dataclass(frozen=True, eq=False)
class _RayGeometry:
    """The rays of :func:`edge_centre`: ``n`` directions, ``samples`` samples every
    :data:`RAY_STEP_PX` from the centre."""

    cos: np.ndarray            # (n,)
    sin: np.ndarray
    samples: int
    half: int                  # half size of the square the rays lie in
    first: int                 # the first sample searched for the edge


@functools.lru_cache(maxsize=256)
def _ray_geometry(n: int, radius: float, samples: int) -> _RayGeometry:
    cos, sin = _rays(n)
    return _RayGeometry(cos, sin, samples,
                        int(math.ceil((samples - 1) * RAY_STEP_PX)) + 2,
                        max(int(0.3 * radius / RAY_STEP_PX), 1))


def _geometry(radius: float, smear_px: float = 0.0, n: int | None = None,
              halo: float = HALO_PX) -> _RayGeometry:
    """``n`` rays (by default :func:`_ray_count`) for a marker of ``radius`` smeared by
    ``smear_px``, long enough to read its surround ``halo`` beyond it (and 3 px more)."""
    n = n or _ray_count(radius)
    far = (radius + 0.5 * smear_px + halo) / RAY_STEP_PX
    return _ray_geometry(n, round(radius, 1), int(math.ceil(far + 3.0 / RAY_STEP_PX)) + 3)


_FURTHER = int(round(1.5 / RAY_STEP_PX))
"""The surround's second reading, 1.5 px beyond the first (in samples)."""


# ------------------------------------------------------------------------------------------
# the smear model
# ------------------------------------------------------------------------------------------
class _LayerModel:
    """The pixels around a smeared marker and the exposure-averaged layer model of them."""

    def __init__(self, frame: np.ndarray, x: float, y: float, e: np.ndarray, b: float,
                 look: MarkerLook, links: Sequence[np.ndarray],
                 others: Sequence[tuple[float, float, float]] = (),
                 background: np.ndarray | None = None, reach: float | None = None) -> None:
        outer = look.backing_radius_px or look.radius_px
        reach = outer + 3.0 if reach is None else reach
        half = int(math.ceil(reach + 0.5 * b)) + 1
        img, ox, oy = _crop(frame, x, y, half, look.polarity)
        self.ok = img is not None and img.shape == (2 * half + 1, 2 * half + 1)
        if not self.ok:
            return
        # the pixels within `reach` of the smear segment (fixed during the fit), other
        # markers' left out
        self.px, self.py, self.z = layers.window_pixels(
            img, ox, oy, float(x), float(y), float(e[0]), float(e[1]), float(b), float(reach),
            np.array(others, float).reshape(-1, 3))
        if background is not None:      # the scene without the robot, where it is known
            bg = background[self.py.astype(np.intp), self.px.astype(np.intp)].astype(np.float64)
            self.ground_columns = np.stack([bg * look.polarity, np.ones_like(bg)])
        else:                           # a level and its slopes
            self.ground_columns = np.stack([np.ones_like(self.z), (self.px - x) / reach,
                                            (self.py - y) / reach])
        self.x, self.y, self.e, self.look = float(x), float(y), e, look
        self.links = np.array(links, float).reshape(-1, 2)

    def keep(self, mask: np.ndarray) -> None:
        """Fit only the pixels where ``mask`` is true."""
        self.px, self.py, self.z = self.px[mask], self.py[mask], self.z[mask]
        # (C order, as the compiled kernels were built for: an F-ordered copy compiles again)
        self.ground_columns = np.ascontiguousarray(self.ground_columns[:, mask])

    def _layers(self, look: MarkerLook) -> tuple:
        """The layers of ``look`` as :mod:`pipeline.markers.layers` takes them: the disc's and the
        backing disc's radii (0: none), the links' directions and widths, the body edges."""
        return (float(look.radius_px), float(look.backing_radius_px or 0.0), self.links,
                np.array(look.link_widths_px, float),
                np.array(look.body_edges, float).reshape(-1, 3))

    def solve(self, cx: np.ndarray, cy: np.ndarray, b: np.ndarray,
              look: MarkerLook | None = None):
        """Residuals ``(P, N)`` and levels ``(P, k)`` (the ground's: a level and its x and y
        slopes, or a gain on the known background and an offset; then one per layer) for
        ``P`` sets of centre and smear length (arrays ``(P,)``), with the layers of ``look``
        (by default the model's): see :mod:`pipeline.markers.layers`."""
        return layers.fit_levels(self.px, self.py, self.z, self.ground_columns,
                                 np.asarray(cx, float), np.asarray(cy, float),
                                 np.asarray(b, float), float(self.e[0]), float(self.e[1]),
                                 *self._layers(look or self.look))

    def gauss_newton(self, p: np.ndarray, free: int, iterations: int, wander: float,
                     look: MarkerLook):
        """Fit the centre (and the smear's length, with ``free == 3``) from ``p``, updated in
        place, with the layers of ``look``: :func:`pipeline.markers.layers.gauss_newton` from where
        the model was made. The residuals ``(N,)`` and levels ``(k,)`` of its last
        evaluation, or ``None`` if the centre wandered more than ``wander`` px."""
        ok, res, levels = layers.gauss_newton(
            self.px, self.py, self.z, self.ground_columns, p, free, iterations, self.x,
            self.y, wander, float(self.e[0]), float(self.e[1]), *self._layers(look))
        return (res, levels) if ok else None


def smear_centre(frame: np.ndarray, x: float, y: float, *, look: MarkerLook,
                 smear: tuple[float, float], links: Sequence[Sequence[float]] = (),
                 others: Sequence[tuple[float, float, float]] = (),
                 background: np.ndarray | None = None, fit_smear: bool = True,
                 compare_edges: bool = False, iterations: int = 4) -> Centre | None:
    """Exposure-averaged centre of a smeared marker, by the layer model (see the module).

    ``smear`` is the marker's displacement over the exposure (px; its direction from the
    tracked motion, its length the exposure times the speed); with ``fit_smear`` its length
    is fitted too (while the exposure is not yet known). ``links`` are unit vectors from the
    joint along each of its links (the order of ``look.link_widths_px``); ``others`` are
    ``(x, y, clearance)`` of other markers near it, whose pixels within ``clearance`` are left
    out; ``background`` is the scene without the robot (frame-sized), which then replaces a
    level and slopes as the ground under the layers. A body edge of the ``look`` that the
    smeared window reaches is drawn as a layer that moves with the marker; with
    ``compare_edges`` the model is fitted without it too, on the same pixels, and the edge is
    kept if it takes away at least :data:`BODY_EDGE_GAIN` of the residual sum of squares (the
    returned ``edge_ratio``: with the edge over without it). Gauss-Newton with a
    forward-difference Jacobian (:func:`pipeline.markers.layers.gauss_newton`). Returns ``None`` if
    the marker's window leaves the frame or the fit wanders off (by more than a radius).
    """
    b = math.hypot(*smear)
    e = np.asarray(smear, float) / b if b > 0 else np.array([1.0, 0.0])
    fit_smear = fit_smear and b >= 1.0
    dirs = [np.asarray(d, float) / math.hypot(*d) for d in links]
    model = _LayerModel(frame, x, y, e, b, look, dirs, others, background)
    if not model.ok or len(model.z) < 20:
        return None
    free = 3 if fit_smear else 2
    wander = look.radius_px       # a fit that moves further has left the marker
    # a body edge the window does not reach is no layer; one it reaches, with the comparison
    # asked for, is weighed against the model without it on the same pixels
    reached = tuple(edge for edge in look.body_edges if _edge_in_reach(model, x, y, e, b, edge))
    look = replace(look, body_edges=reached) if reached != look.body_edges else look
    looks = [look, replace(look, body_edges=())] if reached and compare_edges else [look]
    fits = []
    for lk in looks:
        p = np.array([x, y, b])
        got = model.gauss_newton(p, free, iterations, wander, lk)
        if got is not None:
            fits.append((float(np.sum(got[0] ** 2)), lk, p, got))
    if not fits:
        return None
    edge_ratio = fits[0][0] / max(fits[1][0], 1e-12) if len(fits) == 2 else math.nan
    _, look, p, (res, levels) = fits[1] if edge_ratio > 1.0 - BODY_EDGE_GAIN else fits[0]
    # pixels the layers cannot describe (parts of the robot that are neither marker, backing
    # nor link, such as a body beside the marker) are left out, and the fit is run again
    scale = 1.4826 * float(np.median(np.abs(res - np.median(res))))
    odd = np.abs(res) > OUTLIER_SIGMAS * max(scale, 1.0)
    if odd.any() and (~odd).sum() >= 20:
        model.keep(~odd)
        got = model.gauss_newton(p, free, iterations, wander, look)
        if got is None:
            return None
        res, levels = got
    cols = model.ground_columns
    ground = float(np.mean(sum(g * v for g, v in zip(cols, levels))))
    # the marker stands out of its backing disc, if it has one, else of the ground
    surround = levels[len(cols) + 1] if look.backing_radius_px is not None else ground
    return Centre(float(p[0]), float(p[1]), float(levels[len(cols)] - surround),
                  float(look.polarity * ground), look.radius_px, 0, float(p[2]),
                  float(np.sqrt(np.mean(res * res))), edge_ratio=edge_ratio)


def _edge_in_reach(model: _LayerModel, x: float, y: float, e: np.ndarray, b: float,
                   edge: tuple[float, float, float]) -> bool:
    """Whether the body beyond ``edge`` reaches any of the model's pixels during the
    exposure."""
    mx, my, dist = edge
    reach = (model.px - x) * mx + (model.py - y) * my + 0.5 * b * abs(e[0] * mx + e[1] * my)
    return bool(len(reach)) and float(reach.max()) + 1.0 >= dist


def edges_tried(look: MarkerLook, smear: tuple[float, float]) -> bool:
    """Whether :func:`measure_marker` tries a marker's edges first at this smear: smeared by at
    most :data:`SMEAR_MODEL_RADII` radii, or keeping it and its edge on its backing disc."""
    b = math.hypot(*smear)
    on_backing = look.backing_radius_px is not None and \
        look.radius_px + 0.5 * b + look.halo_px + 1.0 <= look.backing_radius_px
    return b <= SMEAR_MODEL_RADII * look.radius_px or on_backing


def measure_marker(frame: np.ndarray, x: float, y: float, *, look: MarkerLook, noise: float,
                   smear: tuple[float, float] = (0.0, 0.0),
                   links: Sequence[Sequence[float]] = (),
                   others: Sequence[tuple[float, float, float]] = (),
                   background: np.ndarray | None = None,
                   fit_smear: bool = True, compare_edges: bool = False) -> Centre | None:
    """Centre of the marker near ``(x, y)``: by its edges (:func:`edge_centre`) while its
    expected smear is at most :data:`SMEAR_MODEL_RADII` radii or, on a backing disc, keeps the
    marker and its edge on the disc, else by the layer model (:func:`smear_centre`), which
    also takes over where the edges cannot pin the centre (a marker half on the ground line,
    hemmed in by its links). (Smeared into links or ground of another level, the edges are
    pulled; a backing disc is one level all round.)"""
    if edges_tried(look, smear):
        c = edge_centre(frame, x, y, radius=look.radius_px, polarity=look.polarity,
                        smear=smear, noise=noise, contrast=look.contrast, radius_known=True,
                        halo=look.halo_px)
        if c is not None:
            return c
    return smear_centre(frame, x, y, look=look, smear=smear, links=links, others=others,
                        background=background, fit_smear=fit_smear,
                        compare_edges=compare_edges)


def _profiles(frame: np.ndarray, c: Centre, polarity: int, rho: np.ndarray
              ) -> np.ndarray | None:
    """The frame along :func:`_ray_count` rays from a marker's centre, at the distances
    ``rho`` (px; bilinear, NaN outside the frame; negated for a dark marker): ``(rays,
    len(rho))``, or ``None`` where the rays leave the frame altogether."""
    cos, sin = _rays(_ray_count(c.radius))
    img, ox, oy = _crop(frame, c.x, c.y, int(math.ceil(rho[-1])) + 2, polarity)
    if img is None:
        return None
    return cv2.remap(img, (ox + cos[:, None] * rho).astype(np.float32),
                     (oy + sin[:, None] * rho).astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=math.nan)


EDGE_BLUR_REACH_PX = 6.0
""":func:`edge_blur_px` reads the edge's profile this far beyond the marker's edge."""


def edge_blur_px(frame: np.ndarray, c: Centre, polarity: int) -> float:
    """The σ (px) of the Gaussian blur that gives a still marker's edge its steepest slope:
    the step from the marker's inner level (within half its radius) to the lowest level
    beyond its edge (within :data:`EDGE_BLUR_REACH_PX`) over √(2π) times that slope, on the
    rays' median profile (the few rays across links are outvoted). NaN where the rays leave
    the frame (they stay within :func:`edge_reach_px` of a marker measured by its edges)."""
    rho = np.arange(0.0, c.radius + EDGE_BLUR_REACH_PX, RAY_STEP_PX)
    prof = _profiles(frame, c, polarity, rho)
    if prof is None or not np.isfinite(prof).all():
        return math.nan
    profile = np.median(prof, axis=0)
    inner = float(np.median(profile[rho <= 0.5 * c.radius]))
    outer = float(np.min(profile[rho >= c.radius]))
    steepest = float(np.max(-np.diff(profile))) / RAY_STEP_PX
    if not steepest > 0.0 or not inner > outer:
        return math.nan
    return (inner - outer) / (math.sqrt(2.0 * math.pi) * steepest)


def _backing_radius(frame: np.ndarray, c: Centre, polarity: int, halo: float = HALO_PX
                    ) -> float | None:
    """Radius of a backing disc around a still marker, if there is one: on most rays, a
    second edge between the level just outside the marker (``halo`` beyond its edge) and the
    level further out, at the same radius (within 1 px)."""
    n = _ray_count(c.radius)
    rho = np.arange(c.radius + halo, 3.5 * c.radius + 3.0, RAY_STEP_PX)
    if len(rho) < 2:
        return None
    prof = _profiles(frame, c, polarity, rho)
    if prof is None:
        return None
    near, far = prof[:, 0], prof[:, -1]
    step = near - far                       # light marker: a darker backing has step < 0
    level = 0.5 * (near + far)
    cross = np.argmax((prof - level[:, None]) * np.sign(step)[:, None] < 0, axis=1)
    ok = (np.abs(step) >= 0.25 * c.contrast) & (cross > 0) & np.isfinite(far)
    if ok.sum() < 0.6 * n:
        return None
    radii = rho[cross[ok]]
    if np.std(radii) > 1.0 or abs(np.median(step[ok])) < 0.25 * c.contrast:
        return None
    return float(np.median(radii))


class StillMarker(NamedTuple):
    """A still marker measured by :func:`marker_look`: its centre and its look."""

    centre: Centre
    look: MarkerLook


def marker_look(frame: np.ndarray, x: float, y: float, *, polarity: int, noise: float,
                radius_px: float, links: Sequence[Sequence[float]] = (),
                body_edge: bool = False) -> StillMarker | None:
    """Measure a still marker near ``(x, y)``: its centre by its edges, and what the layer
    model needs — the disc's radius, a backing disc, the width of each link along
    ``links`` (unit vectors from the joint) — by fitting the model to the frame (no smear);
    with ``body_edge`` also the straight edge of a body part beside it (:func:`_body_edge`:
    the body's and the foot's markers, not the knees', which are joints of links only).
    The edge's blur (:func:`edge_blur_px`) sets how far beyond it the surround is read, then
    and while tracking (the look's ``halo_px``, :data:`HALO_SIGMAS`). ``radius_px`` is a first
    guess. Returns ``None`` if the marker's edge cannot be measured.
    """
    c, halo, used = None, HALO_PX, HALO_PX
    for _ in range(2):                       # the guess of the radius may be poor
        used = halo
        c = edge_centre(frame, x, y, radius=radius_px, polarity=polarity, noise=noise,
                        halo=halo) or c
        if c is None:
            return None
        x, y, radius_px = c.x, c.y, c.radius
        blur = edge_blur_px(frame, c, polarity)       # a blurred edge: its surround further
        halo = max(halo, HALO_SIGMAS * blur) if math.isfinite(blur) else halo
    if halo > used:                          # measured once more with the halo found last
        c = edge_centre(frame, x, y, radius=radius_px, polarity=polarity, noise=noise,
                        halo=halo) or c
    backing = _backing_radius(frame, c, polarity, halo)
    dirs = [np.asarray(d, float) / math.hypot(*d) for d in links]
    guess = MarkerLook(c.radius, polarity, c.contrast, (c.radius,) * len(dirs), backing,
                       halo_px=halo)
    if not dirs:
        return StillMarker(c, guess)
    e = np.array([1.0, 0.0])
    model = _LayerModel(frame, c.x, c.y, e, 0.0, guess, dirs)
    if not model.ok:
        return StillMarker(c, guess)

    def residuals(p):
        look = MarkerLook(p[2], polarity, c.contrast, tuple(p[3:]), backing, halo_px=halo)
        model.look = look
        return model.solve(p[:1], p[1:2], np.zeros(1))[0][0]

    p0 = np.array([c.x, c.y, c.radius, *guess.link_widths_px])
    top = 2.0 * (backing or c.radius)
    fit = least_squares(residuals, p0, bounds=([c.x - 2, c.y - 2, 0.5 * c.radius]
                                               + [0.5] * len(dirs),
                                               [c.x + 2, c.y + 2, 1.5 * c.radius]
                                               + [top] * len(dirs)),
                        diff_step=1e-3, x_scale=1.0, xtol=1e-4, ftol=1e-4)
    look = MarkerLook(float(fit.x[2]), polarity, c.contrast, tuple(map(float, fit.x[3:])),
                      backing, halo_px=halo)
    edge = _body_edge(frame, c, look, dirs) if body_edge else None
    if edge is not None:
        look = replace(look, body_edges=(edge,))
    return StillMarker(c, look)


BODY_EDGE_REACH_RADII = 2.0
"""A body edge is looked for this many marker radii beyond the marker's outer boundary (and
3 px more): how far past its own window the marker's smeared window reaches, half the longest
smear the layer model measures (1.5 diameters: 1.5 radii), with half a radius to spare."""
BODY_EDGE_PIXELS = 1500
"""The body edge is fitted on at most about this many of its window's pixels."""
BODY_EDGE_GAIN = 0.2
"""A body edge found on the still frame is drawn, on a smeared marker, only where it takes
away at least this fraction of the layer model's residual sum of squares: a casing or a foot
plate beside the marker takes away most of it, an edge found in texture or on the ground, which
does not move with the marker, next to nothing (``tests/test_markers.py`` holds the verdict
both ways)."""


def _body_edge(frame: np.ndarray, c: Centre, look: MarkerLook, dirs: Sequence[np.ndarray]
               ) -> tuple[float, float, float] | None:
    """The straight edge of a body part beside a still marker (a casing, a foot plate), as
    ``(m_x, m_y, distance)``: the unit normal pointing away from the marker and the edge's
    distance from its centre (px).

    The layer model without smear is fitted on a window :data:`BODY_EDGE_REACH_RADII` wider
    than the marker's; of a grid of half-planes beyond the marker (directions every 10°,
    distances every half pixel) the one whose coverage, apart from the ground's level and
    slopes, best matches the residuals starts a least-squares fit of the model with the
    half-plane as one more layer. The edge that explains the window best is returned even
    where there is none (texture, the ground): whether a part beyond it moves with the marker
    shows only in motion (:func:`smear_centre`, ``compare_edges``). The window's pixels are
    thinned to about :data:`BODY_EDGE_PIXELS`. ``None`` when the window leaves the frame."""
    outer = look.backing_radius_px or look.radius_px
    reach = outer + BODY_EDGE_REACH_RADII * look.radius_px + 3.0
    model = _LayerModel(frame, c.x, c.y, np.array([1.0, 0.0]), 0.0, look, dirs, reach=reach)
    if not model.ok or len(model.z) < 20:
        return None
    stride = max(int(math.sqrt(len(model.z) / BODY_EDGE_PIXELS)), 1)
    if stride > 1:      # every k-th row and column of a large marker's window
        model.keep((np.round(model.px) % stride == 0) & (np.round(model.py) % stride == 0))
    at = (np.array([c.x]), np.array([c.y]), np.zeros(1))
    r0 = model.solve(*at)[0][0]
    dx, dy = model.px - c.x, model.py - c.y
    ground, _ = np.linalg.qr(np.stack([np.ones_like(dx), dx, dy], axis=1))
    off = np.hypot(dx, dy) > outer + 0.5                 # the pixels beside the marker
    angles = np.radians(np.arange(0.0, 360.0, 10.0))
    along = np.cos(angles)[:, None] * dx + np.sin(angles)[:, None] * dy
    best = (0.0, 0.0, 0.0)
    for dist in np.arange(outer + 1.0, reach - 1.0, 0.5):
        h = np.clip(along - dist + 0.5, 0.0, 1.0) * off              # (directions, pixels)
        h -= (h @ ground) @ ground.T                    # apart from the ground's level, slopes
        hh = np.einsum("ij,ij->i", h, h)
        gain = (h @ r0) ** 2 / np.maximum(hh, 1e-9)
        k = int(np.argmax(gain))
        if gain[k] > best[0]:
            best = (float(gain[k]), float(angles[k]), float(dist))
    if best[0] <= 0.0:
        return None

    def residuals(p: np.ndarray) -> np.ndarray:
        edge = (math.cos(p[0]), math.sin(p[0]), p[1])
        model.e = np.array(edge[:2])    # pixel boxes along the normal: smooth in the distance
        return model.solve(*at, replace(look, body_edges=(edge,)))[0][0]

    fit = least_squares(residuals, np.array(best[1:]), x_scale=np.array([0.05, 0.5]),
                        diff_step=1e-3, xtol=1e-4, ftol=1e-4)
    return (math.cos(fit.x[0]), math.sin(fit.x[0]), float(fit.x[1]))

