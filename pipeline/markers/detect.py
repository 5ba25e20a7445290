"""The robot in one frame: its four joint markers among the blobs, with their identities.

Scale-space LoG blobs of either polarity (:func:`find_candidates`) are measured by their edges
(:func:`~pipeline.markers.centre.edge_centre`); only round ones are kept, and the four that form
the robot's rhombus (four links equal within :data:`MAX_LINK_SPREAD`, radii within
:data:`MAX_SIZE_SPREAD`; B on top, F at the bottom, A left, D right) fix the identities, the
polarity and the marker size (:func:`find_robot`). Positions the user read off a picture seed
them instead (:func:`robot_from_points`).
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass, replace
from typing import Sequence

import cv2
import numpy as np

from ..errors import TrackingError
from .centre import Centre, edge_centre, min_contrast

__all__ = ["Candidate", "find_candidates", "RobotDetection", "Blob", "RobotNotFound",
           "find_robot", "robot_from_points", "MAX_LINK_SPREAD", "MAX_SIZE_SPREAD"]

LIGHT, DARK = 1, -1
QUADRANT = 0
"""The "polarity" of quadrant markers (black and white quarters: :mod:`.quadrant`)."""
MARKER_KINDS = {"light": LIGHT, "dark": DARK, "quadrant": QUADRANT}
"""The markers' kinds by name (``--markers``), as the tracker's polarity."""


def kind_of(polarity: int) -> str:
    """The name of the markers of ``polarity`` (:data:`MARKER_KINDS`)."""
    return next(name for name, p in MARKER_KINDS.items() if p == polarity)


@dataclass(frozen=True)
class Candidate:
    x: float
    y: float
    sigma: float
    response: float
    polarity: int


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
                    sigmas=(2.0, 2.8, 4.0, 5.6, 8.0, 11.3), max_candidates: int = 24,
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


# ------------------------------------------------------------------------------------------
# the edge along rays
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RobotDetection:
    """The joint markers found in one frame, in the order of ``joints``: B, A, D, F (the
    rhombus) or B, F (a robot of two markers, :func:`find_pair`)."""

    positions: np.ndarray      # (4, 2) px
    polarity: int
    radius: float              # marker radius, px
    contrast: float            # mean contrast above background
    link_length_px: float
    link_spread: float         # relative spread of the four link lengths
    candidates: tuple = ()     # the round blobs the search measured (Blob), strongest first
    joints: tuple = ("B", "A", "D", "F")   # the markers found, in the positions' order


@functools.lru_cache(maxsize=None)
def _combinations(n: int) -> np.ndarray:
    """Every choice of 4 of ``n`` indices, ``(C(n, 4), 4)`` (read-only, cached)."""
    combos = np.array(list(itertools.combinations(range(n), 4)), np.intp).reshape(-1, 4)
    combos.flags.writeable = False
    return combos


def _rhombi(points: np.ndarray, combos: np.ndarray):
    """Order every 4-point combination as B (top), A (left), D (right), F (bottom): the
    rhombus's diagonals are the two pairs whose segments cross; B–F is the one nearer the
    image's vertical (a robot leaning, or a flat charged rhombus tilted, may have a knee
    higher than B), B its upper end, A the other's left end.

    Returns the ordered points ``(n, 4, 2)``, the relative spread of the four link lengths
    ``(n,)`` and whether A and D lie on opposite sides of the B–F axis ``(n,)``.
    """
    pts = points[combos]                                     # (n, 4, 2)
    pairings = np.array([[0, 1, 2, 3], [0, 2, 1, 3], [0, 3, 1, 2]])
    cand = pts[:, pairings]                                  # (n, 3, 4, 2): p, q | r, s

    def side(o, u, w):                                       # which side of o→u w lies on
        return ((u[..., 0] - o[..., 0]) * (w[..., 1] - o[..., 1])
                - (u[..., 1] - o[..., 1]) * (w[..., 0] - o[..., 0]))

    p, q, r, t = (cand[:, :, k] for k in range(4))
    crossing = (side(p, q, r) * side(p, q, t) < 0) & (side(r, t, p) * side(r, t, q) < 0)
    k = np.argmax(crossing, axis=1)                          # the diagonals (or 0: none)
    diag = cand[np.arange(len(pts)), k]                      # (n, 4, 2)
    first, second = diag[:, :2], diag[:, 2:]
    upright = lambda pair: np.abs(pair[:, 1, 0] - pair[:, 0, 0]) / np.maximum(  # noqa: E731
        np.linalg.norm(pair[:, 1] - pair[:, 0], axis=1), 1e-12)
    swap = upright(first) > upright(second)
    axis = np.where(swap[:, None, None], second, first)
    knees = np.where(swap[:, None, None], first, second)
    axis = np.where((axis[:, 0, 1] > axis[:, 1, 1])[:, None, None], axis[:, ::-1], axis)
    knees = np.where((knees[:, 0, 0] > knees[:, 1, 0])[:, None, None], knees[:, ::-1], knees)
    ordered = np.stack([axis[:, 0], knees[:, 0], knees[:, 1], axis[:, 1]], axis=1)
    b, a, d, f = (ordered[:, k] for k in range(4))
    links = np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(a - f, axis=1),
                      np.linalg.norm(b - d, axis=1), np.linalg.norm(d - f, axis=1)], axis=1)
    spread = links.std(axis=1) / links.mean(axis=1)
    opposite = crossing.any(axis=1)
    return ordered, spread, opposite, links.mean(axis=1)


ROUND_PX = 0.15
"""A marker's edges lie on a circle: their RMS distance from it is at most this (px), plus
three times the noise over the contrast (the edges' own scatter), on a still frame (a
disc's edge is within a few hundredths; a patch of a backing ring or of a link, whose edges
are not a circle, is tenths off)."""
MAX_LINK_SPREAD = 0.05
"""The four joints found form the robot's rhombus when its four link lengths agree to this
relative standard deviation (a camera a little oblique, links not quite equal) ..."""
MAX_SIZE_SPREAD = 0.15
"""... and its four markers' radii to this one."""


@dataclass(frozen=True)
class Blob:
    """A round blob measured in a frame: centre and radius (px), contrast (grey levels) and
    polarity (+1 light, −1 dark)."""

    x: float
    y: float
    radius: float
    contrast: float
    polarity: int


class RobotNotFound(TrackingError):
    """The automatic search found no four markers forming the robot's linkage. ``frame`` is
    the frame searched and ``candidates`` the round blobs measured in it (strongest first),
    for a picture from which the user can read the markers' positions."""

    def __init__(self, message: str, frame: np.ndarray, candidates: list[Blob],
                 region: "Roi | None" = None,
                 joints: tuple[str, ...] = ("B", "A", "D", "F")) -> None:
        super().__init__(message)
        self.frame = frame
        self.candidates = candidates
        self.region = region            # the search region (--roi), None: the whole frame
        self.joints = joints            # the markers searched for


Roi = tuple[int, int, int, int]
"""A search region in pixels: x0, y0, x1, y1 (x1 and y1 exclusive)."""


def _search_region(frame: np.ndarray, roi: Roi | None) -> Roi:
    """``roi`` (default: the whole frame) clipped to the frame; one too small to search is an
    error naming it."""
    h, w = frame.shape[:2]
    x0, y0, x1, y1 = roi if roi is not None else (0, 0, w, h)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1 - x0 < 8 or y1 - y0 < 8:
        raise TrackingError(f"the search region {roi} holds almost none of the {w}x{h} "
                            "image")
    return x0, y0, x1, y1


def find_robot(frame: np.ndarray, *, noise: float, polarity: int | None = None,
               diameter_px: float | None = None, roi: Roi | None = None,
               bit_depth: int = 8, pixel_step: int = 1) -> RobotDetection:
    """Find B, A, D, F in a static frame from the linkage's topology.

    Every set of four strong blob candidates (of either polarity, unless given) is scored as a
    rhombus (four equal links, B on top, F at the bottom, A left, D right); the best one wins.
    Large frames are searched at half size first, then at full size if nothing was found.
    With ``roi`` only blobs inside that region are candidates; ``bit_depth`` is the grey
    levels' (:func:`min_contrast`); ``pixel_step`` the image's own pixel in frame pixels (2 for
    a projection of colour whose chroma is subsampled 4:2:0: the markers' edges are as round as
    that resolution draws them, :data:`ROUND_PX` as many times). Raises :class:`RobotNotFound`
    (with the blobs it measured) when no four of them form the linkage.
    """
    x0, y0, x1, y1 = _search_region(frame, roi)
    region = (x0, y0, x1, y1)
    big = min(y1 - y0, x1 - x0) >= 600 and (diameter_px is None or diameter_px >= 8)
    if big:
        try:
            return _find_robot(frame, noise, polarity, diameter_px, region, bit_depth,
                               half_size=True, round_px=ROUND_PX * pixel_step)
        except RobotNotFound:
            pass
    return _find_robot(frame, noise, polarity, diameter_px, region, bit_depth,
                       half_size=False, round_px=ROUND_PX * pixel_step)


MIN_RADIUS_PX = 2.0
"""A blob smaller than this (px, radius) is no marker (the tracker measures none smaller)."""
OTHER_SCALES = (math.sqrt(2.0), 1.0 / math.sqrt(2.0), 0.5)
"""The radii, as fractions of a candidate's own, at which a candidate not measured at its own
is measured again (in this order)."""


def _measured_blobs(frame, cands: Sequence[Candidate], pol: int, noise: float,
                    diameter_px: float | None, bit_depth: int,
                    round_px: float = ROUND_PX, *, other_scales: bool = True
                    ) -> list[Centre]:
    """The candidates that are round disc markers, measured by their edges. With
    ``other_scales``, a candidate whose scale is off is measured again at the scales about it
    (:data:`OTHER_SCALES`): a step too small where the blob's peak lies on the marker's dimmer
    side, one or two too large where the blob is the marker merged with something touching
    it (a ruler's end)."""
    meas = []
    for c in cands:
        r = diameter_px / 2 if diameter_px else c.sigma * math.sqrt(2)
        m = edge_centre(frame, c.x, c.y, radius=r, polarity=pol, noise=noise)
        for factor in OTHER_SCALES if other_scales and not diameter_px else ():
            if m is not None:
                break
            m = edge_centre(frame, c.x, c.y, radius=r * factor, polarity=pol, noise=noise)
        if m is not None and not diameter_px:   # the blob's scale is a rough radius
            m = edge_centre(frame, m.x, m.y, radius=m.radius, polarity=pol, noise=noise) or m
        if m is not None and m.radius >= MIN_RADIUS_PX and \
                m.contrast >= min_contrast(noise, bit_depth) and \
                m.edge_rms_px <= round_px + 3.0 * noise / m.contrast:
            meas.append(m)
    return meas


def _find_robot(frame, noise, polarity, diameter_px, region, bit_depth, *, half_size,
                round_px: float = ROUND_PX) -> RobotDetection:
    polarities = (LIGHT, DARK) if polarity is None else (polarity,)
    best = None
    x0, y0, x1, y1 = region
    found = find_candidates(frame[y0:y1, x0:x1], polarities=polarities, max_candidates=12,
                            half_size=half_size)
    seen: list[Blob] = []
    candidates = {}
    for pol in polarities:
        cands = [Candidate(c.x + x0, c.y + y0, c.sigma, c.response, c.polarity)
                 for c in found[pol]]
        if diameter_px is not None:
            want = diameter_px / 2 / math.sqrt(2)
            cands = [c for c in cands if 0.5 * want <= c.sigma <= 2.0 * want] or cands
        candidates[pol] = cands
    # each blob at its own scale first; only where that finds no robot, at the scales about
    # it and by closing the rhombus from three (a marker something touches)
    for harder in (False, True):
        for pol in polarities:
            meas = _measured_blobs(frame, candidates[pol], pol, noise, diameter_px, bit_depth,
                                   round_px, other_scales=harder)
            for m in meas:                # one blob per marker (candidates can converge)
                if all(math.hypot(m.x - b.x, m.y - b.y) > b.radius for b in seen):
                    seen.append(Blob(m.x, m.y, m.radius, m.contrast, pol))
            found_here = _best_rhombus(meas, pol)
            if harder and found_here is None:
                found_here = _completed(frame, meas, pol, noise, bit_depth, round_px)
            if found_here is not None and (best is None or found_here[0] < best[0]):
                best = found_here
        if best is not None:
            break
    if best is None or best[5] > MAX_LINK_SPREAD or best[6] > MAX_SIZE_SPREAD:
        where = "in the first frame" if region == (0, 0, frame.shape[1], frame.shape[0]) \
            else f"in the search region {region}"
        raise RobotNotFound(f"no four markers forming the robot's linkage were "
                            f"found {where} (markers missing, cut by the image's edge, or "
                            "not disc markers)", frame,
                            sorted(seen, key=lambda m: -m.contrast),
                            None if region == (0, 0, frame.shape[1], frame.shape[0])
                            else region)
    _, ordered, pol, radius, contrast, spread, _ = best
    return replace(_detection(ordered, pol, diameter_px / 2 if diameter_px else radius,
                              contrast), candidates=tuple(sorted(seen, key=lambda m:
                                                                 -m.contrast)))


PAIR_TILT_DEG = 45.0
"""A robot of two markers stands with its B–F axis within this of the image's vertical ..."""
PAIR_MIN_RADII = 4.0
"""... its two markers at least this many radii apart."""


def find_pair(frame: np.ndarray, *, noise: float, polarity: int | None = None,
              diameter_px: float | None = None, roi: Roi | None = None,
              bit_depth: int = 8, upright: bool = True) -> RobotDetection:
    """Find B and F of a robot of two markers (a prismatic hopper, a baton) in a static
    frame: of the round disc markers measured (of either polarity, unless given), the pair of
    one size (radii within :data:`MAX_SIZE_SPREAD`) whose axis is within
    :data:`PAIR_TILT_DEG` of the vertical (``upright``; else B at least a radius above F: a
    baton's rod, charged low) and that stands out most (the larger least contrast); B is its
    upper marker.
    Raises :class:`RobotNotFound` (with the blobs measured) when no pair qualifies; a scene
    with other round blobs of the markers' size and contrast needs ``--points``."""
    x0, y0, x1, y1 = _search_region(frame, roi)
    polarities = (LIGHT, DARK) if polarity is None else (polarity,)
    found = find_candidates(frame[y0:y1, x0:x1], polarities=polarities, max_candidates=12)
    best, seen = None, []
    for pol in polarities:
        cands = [Candidate(c.x + x0, c.y + y0, c.sigma, c.response, c.polarity)
                 for c in found[pol]]
        meas = _measured_blobs(frame, cands, pol, noise, diameter_px, bit_depth)
        unique: list[Centre] = []
        for m in meas:                     # one blob per marker (candidates can converge)
            if all(math.hypot(m.x - u.x, m.y - u.y) > u.radius for u in unique):
                unique.append(m)
                seen.append(Blob(m.x, m.y, m.radius, m.contrast, pol))
        for a, b in itertools.combinations(unique, 2):
            mean_r = 0.5 * (a.radius + b.radius)
            dx, dy = b.x - a.x, b.y - a.y
            dist = math.hypot(dx, dy)
            if abs(a.radius - b.radius) / mean_r > MAX_SIZE_SPREAD or \
                    dist < PAIR_MIN_RADII * mean_r or (
                        math.degrees(math.atan2(abs(dx), abs(dy))) > PAIR_TILT_DEG if upright
                        else abs(dy) < mean_r):
                continue
            score = min(a.contrast, b.contrast)
            if best is None or score > best[0]:
                top, bottom = (a, b) if a.y < b.y else (b, a)
                best = (score, pol, top, bottom, mean_r)
    blobs = tuple(sorted(seen, key=lambda m: -m.contrast))
    if best is None:
        whole = (x0, y0, x1, y1) == (0, 0, frame.shape[1], frame.shape[0])
        raise RobotNotFound("no two markers of the robot (B above F, of one size"
                            + (", about upright" if upright else "") + ") were found "
                            + ("in the first frame" if whole else
                               f"in the search region {(x0, y0, x1, y1)}"),
                            frame, list(blobs), None if whole else (x0, y0, x1, y1),
                            ("B", "F"))
    score, pol, top, bottom, radius = best
    pts = np.array([[top.x, top.y], [bottom.x, bottom.y]])
    return RobotDetection(pts, pol, diameter_px / 2 if diameter_px else radius, score,
                          float(np.hypot(*(pts[0] - pts[1]))), 0.0, blobs, ("B", "F"))


MIN_DIAGONAL = 0.15
"""A rhombus closed from three joints has both diagonals at least this fraction of its side
(a knee angle of some 9°; a flatter one is three blobs in a row)."""


def _completed(frame, meas: Sequence[Centre], pol: int, noise: float, bit_depth: int,
               round_px: float):
    """Where no four blobs form the robot, three that do (two links alike meeting at one of
    them) put the fourth joint where the rhombus closes: it is measured there at their size
    (a marker that something touches, a ruler's end or a cable, merges with it into a blob
    of another size and place). The best rhombus so completed, as :func:`_best_rhombus`;
    ``None`` where none is."""
    best = None
    h, w = frame.shape[:2]
    for i, j, k in itertools.combinations(range(len(meas)), 3):
        trio = [meas[i], meas[j], meas[k]]
        radius = float(np.mean([m.radius for m in trio]))
        if max(m.radius for m in trio) > (1 + MAX_SIZE_SPREAD) * min(m.radius for m in trio):
            continue
        for q in range(3):
            p, s = trio[(q + 1) % 3], trio[(q + 2) % 3]
            a = math.hypot(p.x - trio[q].x, p.y - trio[q].y)
            b = math.hypot(s.x - trio[q].x, s.y - trio[q].y)
            if not abs(a - b) <= 2 * MAX_LINK_SPREAD * max(a, b) or min(a, b) < 3 * radius:
                continue
            x, y = p.x + s.x - trio[q].x, p.y + s.y - trio[q].y
            if not (0 <= x < w and 0 <= y < h) or \
                    min(math.hypot(x - trio[q].x, y - trio[q].y),
                        math.hypot(p.x - s.x, p.y - s.y)) < MIN_DIAGONAL * max(a, b):
                continue
            m = edge_centre(frame, x, y, radius=radius, polarity=pol, noise=noise,
                            radius_known=True)
            if m is None or math.hypot(m.x - x, m.y - y) > 0.5 * radius or \
                    m.contrast < min_contrast(noise, bit_depth) or \
                    m.edge_rms_px > round_px + 3.0 * noise / m.contrast:
                continue
            found = _best_rhombus([*trio, m], pol)
            if found is not None and (best is None or found[0] < best[0]):
                best = found
    return best


def _best_rhombus(meas: Sequence[Centre], pol: int):
    """Of every four of the markers ``meas``, the best rhombus (four links alike, markers
    alike in size and contrast): ``(score, ordered positions, pol, radius, contrast, link
    spread, size spread)``, ``None`` where no four form one."""
    if len(meas) < 4:
        return None
    combos = _combinations(len(meas))
    pts = np.array([[m.x, m.y] for m in meas])
    radii = np.array([m.radius for m in meas])[combos]
    contrast = np.array([m.contrast for m in meas])[combos]
    ordered, spread, opposite, link = _rhombi(pts, combos)
    size_spread = radii.std(axis=1) / radii.mean(axis=1)
    score = spread + 0.5 * size_spread - 0.02 * np.log(contrast.min(axis=1) + 1.0)
    similar = contrast.min(axis=1) * 3.0 >= contrast.max(axis=1)
    score[~opposite | ~similar | (link < 3 * radii.mean(axis=1)) | (spread > MAX_LINK_SPREAD)
          | (size_spread > MAX_SIZE_SPREAD)] = np.inf
    j = int(np.argmin(score))
    if not np.isfinite(score[j]):
        return None
    return (float(score[j]), ordered[j], pol, float(radii[j].mean()),
            float(contrast[j].mean()), float(spread[j]), float(size_spread[j]))


QUADRANT_CANDIDATES = 12
"""The strongest saddles measured as quadrant markers."""


def _quadrants_near(frame: np.ndarray, region: Roi, noise: float, diameter_px: float | None,
                    bit_depth: int, most: int = 6) -> list[Centre]:
    """The quadrant markers measured at the ``most`` strongest saddles in ``region``."""
    from .quadrant import quadrant_centre, quadrant_radius, saddle_candidates

    out = []
    for x, y, sigma, _ in saddle_candidates(frame, most=most, region=region):
        r = diameter_px / 2 if diameter_px else quadrant_radius(frame, x, y,
                                                                 most_px=8.0 * sigma)
        c = None if r is None or r < 2.0 else quadrant_centre(frame, x, y, radius=r)
        if c is not None and c.contrast >= min_contrast(noise, bit_depth):
            out.append(c)
    return out


def find_quadrant_robot(frame: np.ndarray, *, noise: float, diameter_px: float | None = None,
                        roi: Roi | None = None, bit_depth: int = 8) -> RobotDetection:
    """B, A, D, F as quadrant markers (:mod:`.quadrant`): the strongest saddles of the frame,
    each measured at its saddle point with its radius (where its quarters end) and
    contrast, and the four that form the robot's rhombus (:func:`find_robot`'s scoring).
    Raises :class:`RobotNotFound` when no four do."""
    h, w = frame.shape[:2]
    x0, y0, x1, y1 = roi if roi is not None else (0, 0, w, h)
    region = (max(x0, 0), max(y0, 0), min(x1, w), min(y1, h))
    meas = _quadrants_near(frame, region, noise, diameter_px, bit_depth, QUADRANT_CANDIDATES)
    best = _best_rhombus(meas, QUADRANT)
    if best is None or best[5] > MAX_LINK_SPREAD or best[6] > MAX_SIZE_SPREAD:
        raise RobotNotFound("no four quadrant markers forming the robot's linkage were found "
                            "in the first frame", frame,
                            [Blob(m.x, m.y, m.radius, m.contrast, QUADRANT) for m in meas],
                            None if region == (0, 0, w, h) else region)
    _, ordered, pol, radius, contrast, _, _ = best
    return _detection(ordered, pol, diameter_px / 2 if diameter_px else radius, contrast)


def _detection(ordered: np.ndarray, pol: int, radius: float, contrast: float
               ) -> RobotDetection:
    links = [np.hypot(*(ordered[i] - ordered[j])) for i, j in ((0, 1), (1, 3), (0, 2), (2, 3))]
    return RobotDetection(ordered, pol, radius, contrast, float(np.mean(links)),
                          float(np.std(links) / np.mean(links)))


POINTS_REACH = 0.25
"""A marker given by hand (``--points``) is looked for within this fraction of the mean link
length (the four points' distances) of the point (at least 1.5 marker diameters, 6 px) ..."""
POINTS_MARGIN_PX = 24
"""... in a crop of the frame this much wider on each side (the blob filter's largest scale
responds to the crop's edges)."""


def _at_point(frame, x: float, y: float, radius: float, pol: int, noise: float,
              bit_depth: int, reach: float) -> Centre | None:
    """The marker of ``radius`` measured at a point given by hand (within ``reach``), where
    no round blob is there: centred on its steepest edges from the click (the edges far off
    the circle left out: something touching it takes rays, not the circle), then from its
    edges at its size."""
    m = edge_centre(frame, x, y, radius=radius, polarity=pol, noise=noise) or \
        edge_centre(frame, x, y, radius=radius, polarity=pol, noise=noise, radius_known=True)
    for _ in range(2):                  # settled from where the first measurement led
        if m is None or math.hypot(m.x - x, m.y - y) > reach:
            return None
        again = edge_centre(frame, m.x, m.y, radius=radius, polarity=pol, noise=noise,
                            radius_known=True)
        if again is None:
            break
        m = again
    if m is None or m.contrast < min_contrast(noise, bit_depth) or \
            m.edge_rms_px > ROUND_PX + 3.0 * noise / m.contrast:
        return None
    return m


def robot_from_points(frame: np.ndarray, points: dict[str, tuple[float, float]], *,
                      noise: float, polarity: int | None = None,
                      diameter_px: float | None = None,
                      bit_depth: int = 8, joints: tuple[str, ...] = ("B", "A", "D", "F"),
                      linkage: bool = True) -> RobotDetection:
    """B, A, D, F from positions given by hand: each marker is measured at the round blob
    nearest its point (within :data:`POINTS_REACH`), of the polarity (unless given) for which
    all four are found with the most contrast. A marker that something touches (a ruler's end,
    a cable), which merges with it into no round blob, is measured at the point itself at the
    others' size. The identities are the user's; the four must still form the linkage (links
    equal within :data:`MAX_LINK_SPREAD`). Any other robot (``joints``: B, F; a marker set's
    names) has no links to check: its reach is a quarter of its markers' least distance
    apart."""
    names = tuple(joints)
    given = np.array([points[k] for k in names], float)
    h, w = frame.shape[:2]
    for k, (x, y) in zip(names, given):
        if not (0 <= x < w and 0 <= y < h):
            raise TrackingError(f"--points {k}={x:g},{y:g} lies outside the "
                                f"{w}x{h} image")
    rhombus = names == ("B", "A", "D", "F") and linkage     # (a marker set: no linkage)
    pairs = ((0, 1), (1, 3), (0, 2), (2, 3)) if rhombus else \
        tuple((i, j) for i in range(len(names)) for j in range(i + 1, len(names)))
    # (a marker set: its markers' least distance apart sets how far to look)
    link = np.mean([np.hypot(*(given[i] - given[j])) for i, j in pairs]) if rhombus else \
        min(np.hypot(*(given[i] - given[j])) for i, j in pairs)
    reach = POINTS_REACH * link
    r = max(reach, 1.5 * (diameter_px or 0.0), 6.0)
    pad = r + POINTS_MARGIN_PX        # the blob filter's response at a crop's edge stays out
    polarities = (LIGHT, DARK, QUADRANT) if polarity is None else (polarity,)
    best, missing = None, (0, None)
    for pol in polarities:
        found: list = []
        for k, (x, y) in zip(names, given):
            x0, y0 = int(max(x - pad, 0)), int(max(y - pad, 0))
            x1, y1 = int(min(x + pad + 1, w)), int(min(y + pad + 1, h))
            if pol == QUADRANT:
                meas = _quadrants_near(frame, (x0, y0, x1, y1), noise, diameter_px, bit_depth)
            else:
                cands = find_candidates(frame[y0:y1, x0:x1], polarities=(pol,),
                                        max_candidates=12)[pol]
                cands = [Candidate(c.x + x0, c.y + y0, c.sigma, c.response, pol)
                         for c in cands if math.hypot(c.x + x0 - x, c.y + y0 - y) <= r]
                meas = _measured_blobs(frame, cands, pol, noise, diameter_px, bit_depth)
            meas = [m for m in meas if math.hypot(m.x - x, m.y - y) <= r]
            found.append(min(meas, key=lambda m: math.hypot(m.x - x, m.y - y))
                         if meas else None)
        if pol != QUADRANT and 0 < sum(m is None for m in found) < len(names):
            size = diameter_px / 2 if diameter_px else \
                float(np.mean([m.radius for m in found if m is not None]))
            found = [m if m is not None else
                     _at_point(frame, x, y, size, pol, noise, bit_depth, r)
                     for m, (x, y) in zip(found, given)]
        if None in found:
            k = names[found.index(None)]
            if len(names) - found.count(None) >= missing[0]:
                missing = (len(names) - found.count(None), (k, *given[names.index(k)]))
            continue
        if len(found) == len(names):
            score = min(m.contrast for m in found)
            if best is None or score > best[0]:
                best = (score, pol, found)
    if best is None:
        k, x, y = missing[1]
        raise TrackingError(f"no round or quadrant marker found within {r:.0f} px of "
                            f"--points {k}={x:g},{y:g}" if polarity is None else
                            f"no {kind_of(polarity)} marker found within {r:.0f} px of "
                            f"--points {k}={x:g},{y:g}")
    _, pol, found = best
    ordered = np.array([[m.x, m.y] for m in found])
    if not rhombus:
        return RobotDetection(ordered, pol, diameter_px / 2 if diameter_px else
                              float(np.mean([m.radius for m in found])),
                              float(np.mean([m.contrast for m in found])), float(link), 0.0,
                              joints=names)
    det = _detection(ordered, pol, diameter_px / 2 if diameter_px else
                     float(np.mean([m.radius for m in found])),
                     float(np.mean([m.contrast for m in found])))
    if det.link_spread > MAX_LINK_SPREAD:
        lengths = ", ".join(f"{np.hypot(*(ordered[i] - ordered[j])):.1f}"
                            for i, j in ((0, 1), (1, 3), (0, 2), (2, 3)))
        raise TrackingError(f"the markers at --points do not form the robot's "
                            f"linkage (links B-A, A-F, B-D, D-F: {lengths} px, not equal within "
                            f"{100 * MAX_LINK_SPREAD:.0f} %): check the names and positions")
    return det

