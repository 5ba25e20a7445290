"""Markers that stand out in colour: the grey image the tracker reads, made from a colour
frame by a projection of its BGR values.

A colour camera's markers may differ from their surroundings in hue and hardly in luma (green
stickers on grey-blue links before a warm wall). The tracker reads one grey level a pixel; for
colour footage that is a projection ``grey = w · bgr + c`` (:class:`Projection`, applied by the
readers with :func:`cv2.transform`):

* named (``--marker-colour green``, or ``RRGGBB``): the named colour's chroma direction (its
  BGR less their mean), light markers; white and black are the luma, light or dark;
* otherwise the luma first (as for grey footage) and, where no robot is found there, the
  projection toward each sticker colour in turn (:func:`sticker_projections`);
* the robot found, the projection is refined from its markers: Fisher's discriminant of the
  markers' pixels against the ring around them (``Σ⁻¹ (μ_marker − μ_ring)``), the direction
  in which they stand out most over the spread of both (:func:`fisher_projection`).

Each projection is scaled so that the frame's colours span the 8-bit range (the contrast is
not lost to rounding, and no pixel saturates).
"""

from __future__ import annotations

import re
import threading
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["Projection", "LUMA", "COLOURS", "named_colour", "sticker_projections",
           "fisher_projection", "texture_noise"]

LUMA_WEIGHTS_BGR = (0.114, 0.587, 0.299)
"""ITU-R BT.601's luma (OpenCV's grey conversion), in BGR order."""


@dataclass(frozen=True)
class Projection:
    """``grey = weights · (b, g, r) + offset``, saturated to 0–255; ``polarity`` +1 where the
    markers come out light, −1 dark, ``None``: not known (found from the frame)."""

    weights: tuple[float, float, float]
    offset: float = 0.0
    polarity: int | None = None
    name: str = ""

    def apply(self, bgr: np.ndarray) -> np.ndarray:
        """The grey frame (uint8) of a BGR frame (uint8, ``H×W×3``)."""
        if bgr.ndim != 3:
            return bgr
        grey = cv2.transform(bgr, np.array([[*self.weights, self.offset]], np.float32))
        return grey if grey.ndim == 2 else grey[..., 0]

    def apply_yuv420(self, y: np.ndarray, u: np.ndarray, v: np.ndarray, *,
                     full_range: bool = False) -> np.ndarray:
        """The grey frame (uint8, a new array) straight from a 4:2:0 frame's planes: the
        projection is linear in the BGR levels, which are linear in Y, U and V (ITU-R BT.601;
        limited range unless ``full_range``), so it is one weighted sum of the luma and the
        chroma (the chroma's part at its own resolution in 16-bit integers, then upsampled).
        The chroma's two images are kept from frame to frame (:func:`_scratch`): allocated
        afresh, their memory's first touch cost several times the arithmetic."""
        a, b, c, d = yuv_coefficients(self.weights, self.offset, full_range=full_range)
        h, w = y.shape
        chroma = cv2.addWeighted(u, b, v, c, d, dst=_scratch("chroma", u.shape, np.int16),
                                 dtype=cv2.CV_16S)
        up = cv2.resize(chroma, (w, h), dst=_scratch("upsampled", (h, w), np.int16),
                        interpolation=cv2.INTER_LINEAR)
        return cv2.addWeighted(y, a, up, 1.0, 0.0, dtype=cv2.CV_8U)

    @property
    def is_luma(self) -> bool:
        return np.allclose(self.weights, LUMA_WEIGHTS_BGR) and self.offset == 0.0


_SCRATCH = threading.local()


def _scratch(name: str, shape: tuple[int, ...], dtype) -> np.ndarray:
    """A work image of this thread's, kept for the next call of the same shape (one per
    ``name``; its contents are not kept)."""
    held = getattr(_SCRATCH, "images", None)
    if held is None:
        held = _SCRATCH.images = {}
    image = held.get(name)
    if image is None or image.shape != tuple(shape) or image.dtype != dtype:
        image = held[name] = np.empty(shape, dtype)
    return image


LUMA = Projection(LUMA_WEIGHTS_BGR, 0.0, None, "luma")

BT601_LIMITED = (np.array([[1.164383, 2.017232, 0.0], [1.164383, -0.391762, -0.812968],
                           [1.164383, 0.0, 1.596027]]), 16.0)
"""B, G, R from ``(Y − 16, U − 128, V − 128)``: ITU-R BT.601, limited range (video's)."""
BT601_FULL = (np.array([[1.0, 1.772, 0.0], [1.0, -0.344136, -0.714136], [1.0, 0.0, 1.402]]),
              0.0)
"""... and full range (``yuvj420p``, JPEG's)."""


def yuv_coefficients(weights, offset: float, *, full_range: bool = False
                     ) -> tuple[float, float, float, float]:
    """``(a, b, c, d)`` with ``weights · (B, G, R) + offset = a Y + b U + c V + d``."""
    matrix, y0 = BT601_FULL if full_range else BT601_LIMITED
    a, b, c = np.asarray(weights, float) @ matrix
    return float(a), float(b), float(c), float(offset - a * y0 - 128.0 * (b + c))

COLOURS = {"red": "ff0000", "green": "00ff00", "blue": "0000ff", "yellow": "ffff00",
           "cyan": "00ffff", "magenta": "ff00ff", "orange": "ff8000", "purple": "8000ff",
           "pink": "ff80c0", "white": "ffffff", "black": "000000"}
"""The colour names ``--marker-colour`` knows (else ``RRGGBB``)."""

SPAN = 250.0
"""A projection of the frame's pixels spans this many grey levels (about the middle) ..."""
MAX_GAIN = 16.0
"""... gained up to this many times (a frame of one flat colour is not blown up to noise)."""


def _scaled(direction: np.ndarray, frame: np.ndarray | None, polarity: int | None,
            name: str) -> Projection:
    """The projection onto ``direction`` (BGR), scaled and centred on ``frame`` (where
    given)."""
    w = np.asarray(direction, float)
    w = w / max(float(np.linalg.norm(w)), 1e-12)
    if frame is None:
        gain, centre = 1.0, 0.0
    else:       # every pixel (the markers are a few of them), none saturated
        p = cv2.transform(frame.astype(np.float32), np.array([w], np.float32))
        lo, hi = float(p.min()), float(p.max())
        gain = min(SPAN / max(hi - lo, 1e-6), MAX_GAIN)
        centre = 0.5 * (lo + hi)
    w = w * gain
    return Projection((float(w[0]), float(w[1]), float(w[2])), 128.0 - gain * centre,
                      polarity, name)


def _rgb(text: str) -> np.ndarray:
    """``RRGGBB`` (or a name of :data:`COLOURS`) as BGR floats 0–1."""
    hexa = COLOURS.get(text.lower(), text.lower().lstrip("#"))
    if not re.fullmatch(r"[0-9a-f]{6}", hexa):
        known = ", ".join(COLOURS)
        raise ValueError(f"a marker colour is one of {known} or RRGGBB (hex), not {text!r}")
    r, g, b = (int(hexa[i:i + 2], 16) / 255.0 for i in (0, 2, 4))
    return np.array([b, g, r])


def named_colour(text: str, frame: np.ndarray | None = None) -> Projection:
    """The projection for markers of a named colour (see the module's notes); ``frame``
    (BGR) scales it. Raises :class:`ValueError` for a colour it does not know."""
    bgr = _rgb(text)
    chroma = bgr - bgr.mean()
    if np.linalg.norm(chroma) < 0.05:              # white, grey or black: the luma
        return Projection(LUMA_WEIGHTS_BGR, 0.0, 1 if bgr.mean() >= 0.5 else -1, text)
    return _scaled(chroma, frame, 1, text)


def sticker_projections(frame: np.ndarray) -> list[Projection]:
    """The projections toward each chromatic colour of :data:`COLOURS` (a sticker is a
    saturated colour, which comes out light there and the greys of links and walls dark),
    scaled on ``frame`` (BGR): those tried where the luma shows no robot."""
    return [named_colour(name, frame) for name, hexa in COLOURS.items()
            if len(set(hexa[i:i + 2] for i in (0, 2, 4))) > 1]


RIDGE = 1.0
"""Added to the covariance's diagonal (grey levels²): a flat colour does not make it
singular."""


def fisher_projection(frame: np.ndarray, positions: np.ndarray, radius_px: float
                      ) -> Projection:
    """The direction in which the markers at ``positions`` ``(k, 2)`` (px) stand out most
    from the ring around them in the BGR ``frame`` (Fisher's discriminant; the markers light),
    scaled on the frame."""
    h, w = frame.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w]
    inner, ring = [], []
    r = max(float(radius_px), 1.5)
    for x, y in np.asarray(positions, float):
        x0, x1 = int(max(x - 3 * r - 1, 0)), int(min(x + 3 * r + 2, w))
        y0, y1 = int(max(y - 3 * r - 1, 0)), int(min(y + 3 * r + 2, h))
        d = np.hypot(xx[y0:y1, x0:x1] - x, yy[y0:y1, x0:x1] - y)
        patch = frame[y0:y1, x0:x1].reshape(-1, 3).astype(float)
        inner.append(patch[(d <= 0.6 * r).ravel()])
        ring.append(patch[((d >= 1.6 * r) & (d <= 3.0 * r)).ravel()])
    a, b = np.concatenate(inner), np.concatenate(ring)
    if len(a) < 3 or len(b) < 3:
        raise ValueError("too few marker pixels to measure their colour")
    cov = 0.5 * (np.cov(a.T) + np.cov(b.T)) + RIDGE * np.eye(3)
    direction = np.linalg.solve(cov, a.mean(axis=0) - b.mean(axis=0))
    return _scaled(direction, frame, 1, "fitted")


TEXTURE_QUANTILE = 75.0
"""The projection's noise is this percentile of the texture inside its blobs ..."""
TEXTURE_BLOBS = 12
"""... of the strongest this many of either polarity."""


def texture_noise(grey: np.ndarray) -> float:
    """The grey levels' scatter inside the blobs of a colour projection (their sd within
    0.6 of their radius): a codec keeps still frames' chroma alike, so frame differences do
    not show its blockiness, which the subsampled chroma puts inside every coloured object.
    The marker search and the tracker take it as the projection's noise."""
    from .detect import find_candidates

    found = find_candidates(grey, polarities=(1, -1), max_candidates=TEXTURE_BLOBS)
    h, w = grey.shape
    sds = []
    for c in (c for cs in found.values() for c in cs):
        r = c.sigma * np.sqrt(2.0)
        x0, x1 = int(max(c.x - r - 1, 0)), int(min(c.x + r + 2, w))
        y0, y1 = int(max(c.y - r - 1, 0)), int(min(c.y + r + 2, h))
        yy, xx = np.mgrid[y0:y1, x0:x1]
        inside = np.hypot(xx - c.x, yy - c.y) <= 0.6 * r
        if inside.sum() >= 5:
            sds.append(float(grey[y0:y1, x0:x1][inside].std()))
    return float(np.percentile(sds, TEXTURE_QUANTILE)) if sds else 0.0
