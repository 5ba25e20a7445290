"""Follow the joint markers B, A, D, F through a clip.

Identities come from the linkage topology in the first (static) frame: B on top, F at the
bottom, A left, D right (:func:`pipeline.markers.detect.find_robot`). There each marker's look is
measured (:func:`pipeline.markers.centre.marker_look`: radius, contrast, backing disc, link widths;
for B and F the straight edge of a body part beside it, kept or dropped by the first smeared
frames, :data:`BODY_EDGE_VOTES`).
Each later frame is searched only near the predicted positions, so the cost does not grow with
the image size: B and F are predicted from their recent motion (constant acceleration); the
knees A and D from the measured B and F and the link lengths (the two intersections of circles
of radius L about B and F: A the left one, D the right one), which also keeps them from
swapping.

Every marker is measured one way (:func:`pipeline.markers.centre.measure_marker`), given what is
around it: the directions of its links (towards the neighbouring joints), the other markers
nearby, and its smear over the exposure (its velocity times the exposure). The exposure is not
known at first: until enough fast markers have been measured, the smear is taken as the velocity
over a whole frame interval (the longest it can be) and its length is fitted; the median of the
fitted lengths over the speeds is the exposure (``Tracks.exposure_frames``).

Missed detections, and knees so close that their markers touch (the legs straighten in flight),
become flagged gaps, never a wrong blob; a marker missing for ``max_gap`` frames, or leaving the
image, is lost for good and reported with the frame where it was lost. When the knees meet in
the straight pose and part again, the images cannot tell a knee stop (the legs bounce back)
from knees that pass each other: A is then the knee left of the B→F axis, or, for a robot
without a knee stop (``knees_pass``), the knee on the side A was heading to.
"""

from __future__ import annotations

import logging
import math
import statistics
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Callable, Iterator, Sequence

import cv2
import numpy as np
import pandas as pd

from . import columns as col
from .columns import A, B, D, F
from .capture import RollingShutter, marker_offsets, retimed
from .errors import TrackingError, VideoError, located
from .frames.video import VideoSource
from .markers.centre import (BODY_EDGE_GAIN, MARKER_FLOOR_PX, Centre, MarkerLook, StillMarker,
                             edge_reach_px, edges_tried, estimate_noise, in_view, marker_look,
                             measure_marker, smear_centre, spatial_noise)
from .markers.colour import (LUMA, fisher_projection, named_colour, sticker_projections,
                             texture_noise)
from .markers.detect import (QUADRANT, RobotDetection, RobotNotFound, Roi, find_pair,
                             find_quadrant_robot, find_robot, robot_from_points)
from .markers.quadrant import quadrant_centre, saddle_candidates

log = logging.getLogger(__name__)

__all__ = ["Tracks", "TrackedFrame", "Tracking", "track", "TRACK_COLUMNS"]

TRACK_COLUMNS = (col.FRAME, col.T, col.MARKER, col.X_PX, col.Y_PX, col.DETECTED, col.QUALITY)
NEIGHBOURS = ((A, D), (B, F), (B, F), (A, D))
"""The joints each marker's links run to (the rhombus; a robot of two markers, B and F, has
the one link between them: :func:`neighbours`)."""


def neighbours(joints: tuple[str, ...], links: tuple[tuple[str, str], ...] | None = None
               ) -> tuple[tuple[int, ...], ...]:
    """The joints each of ``joints``' markers is linked to, by index: the rhombus's, a pair's
    one link, or a marker set's ``links`` (pairs of names)."""
    if links is not None:
        return tuple(tuple(joints.index(b if a == name else a) for a, b in links
                           if name in (a, b)) for name in joints)
    return NEIGHBOURS if tuple(joints) == col.JOINTS else ((1,), (0,))
BODY_EDGE_VOTES = 8
"""A marker's body edge (:func:`pipeline.markers.centre.marker_look`) is kept or dropped by the
median verdict of its first this many smeared measurements that reach it
(:data:`pipeline.markers.centre.BODY_EDGE_GAIN`)."""
EXPOSURE_SAMPLES = 16
"""Smear fits (of markers moving at least :data:`EXPOSURE_MIN_SPEED_PX` per frame) from
which the exposure is measured ..."""
EXPOSURE_MIN_SPEED_PX = 1.0
EXPOSURE_MIN_SAMPLES = 8
"""... and how many it takes before the exposure is used instead of fitted."""
OWN_LOOK_FRAMES = 15
"""A marker's own look is that of its last this many measurements ..."""
OWN_LOOK_MIN = 5
"""... once there are this many; a measurement departs from it with a contrast below ..."""
CONTRAST_DROP = 0.6
"""... this fraction of theirs (mains flicker changes it by a quarter at most), edges off
their circle by more than ..."""
EDGE_RMS_PX = 0.15
"""... this (px) and ..."""
EDGE_RMS_FACTOR = 4.0
"""... this many times their recent median."""
COVERED = ("partly hidden", "off the linkage")
"""The gap reasons of a marker covered in part: coming back, it is measured as before (by its
edges where they measured it) or not at all."""
LINKAGE_JUMP_RADII = 0.5
"""A knee's offset from where B, F and the link lengths put it moves from one frame to the
next by at most this many of its marker's radii (perspective moves it by a few pixels over the
robot's rise, a small part of that in a frame; an occluder's edge over a part of the marker
draws its centre off by more) ..."""
LINKAGE_JUMP_SPEED = 0.3
"""... or this fraction of its motion per frame from one frame to the next (a rolling
shutter, a capture clock's jitter and perspective draw a fast marker off the links' geometry
by a part of its motion) ..."""
LINKAGE_DRIFT_PX = 0.2
"""... and by this many pixels more for each frame since it was last measured (over a gap the
perspective of a camera askew to the robot's plane moves it as the robot opens)."""
ANCHOR_REACH = 0.25
"""An ``anchored`` marker is searched for this fraction of its distance from B beyond its
predicted place (at a few frames per swing, a foot yanked by the linkage's straight-pose stop
moves by up to a fifth of the B–F distance from one frame to the next)."""
ANCHOR_ACROSS = 3.0
"""An ``anchored`` marker's distance across the robot's axis from where it is expected counts
this many times its distance along it."""
ANCHORED_SIMILAR = 0.5
"""... and, ``anchored``, half as much (see :data:`ANCHORED_CONTRAST_RATIO`)."""
ANCHORED_CONTRAST_RATIO = 0.25
"""... and, ``anchored``, this much: a marker of a few pixels smeared by more than its size
(a flight camera's at the take-off) measures at 0.4 of its still contrast; the wall's texture
at under 0.1."""
GREY_LEVELS = 3
"""A pixel whose channels differ by at most this many levels is grey ..."""
COLOURED_FRACTION = 0.01
"""... and a frame with fewer coloured pixels than this fraction is a grey scene."""
CANDIDATES = 6
"""Where a marker is not where it was expected, the nearest this many blobs are measured."""
SIMILAR_CONTRAST = 0.75
"""... of which the nearest that stands out by at least this fraction of the strongest's
contrast is the marker."""
MIN_CONTRAST_RATIO = 0.4
"""A marker is found when it stands out by at least this much of its first frame's contrast."""


@dataclass(frozen=True, eq=False)
class Tracks:
    """Tracked marker positions.

    ``table`` is long-format, one row per frame and marker, columns ``frame, t_s, marker, x_px,
    y_px, detected, quality`` (``quality``: marker contrast over noise σ; 0 in gaps, where the
    position is NaN). ``gaps`` lists ``(marker, first_frame, last_frame, reason)``; ``lost``
    maps a marker lost for good to the frame where it was lost.
    """

    table: pd.DataFrame
    fps: float
    width: int
    height: int
    polarity: int
    marker_radius_px: float
    noise_sigma: float
    link_length_px: float
    n_frames: int
    gaps: list = field(default_factory=list)
    lost: dict = field(default_factory=dict)
    video: dict = field(default_factory=dict)
    exposure_frames: float = math.nan   # exposure from motion blur, in frame intervals
    exposure_samples: int = 0
    units: str = "px"                   # the positions' unit: px, or mm, cm, m (imported)
    pixel_size: float = 1.0
    """One image pixel in the positions' unit: what the thresholds set in pixels scale with.
    Imported tracks have a nominal one (:data:`pipeline.importers.NOMINAL_LINK_PX`), so that
    the analysis is the same in whatever unit a file is written."""
    centre_floor: float = MARKER_FLOOR_PX
    """A centre's systematic error in the positions' unit (this tracker's,
    :data:`~pipeline.markers.centre.MARKER_FLOOR_PX`); NaN: measured from the links' rigidity
    (imported tracks, whose tool's error is not known)."""
    frame_offsets_s: np.ndarray | None = field(default=None, repr=False)
    """Where the frames were captured at uneven times: each frame's capture time after its
    place on the even clock (s, ``(n_frames,)``; :mod:`pipeline.capture`); ``None``: even."""
    rolling_shutter: RollingShutter | None = None
    """The camera's rolling shutter, where it has one (each marker imaged at its row's time)."""
    joints: tuple[str, ...] = col.JOINTS
    """The markers tracked, in the order of the position arrays: B, A, D, F (the rhombus) or
    B, F (a robot of two markers, :attr:`pipeline.robot.PrismaticSpec.joints`)."""

    @property
    def needs_retiming(self) -> bool:
        """Whether markers were imaged off their frames' times (a rolling shutter, an uneven
        clock): :meth:`positions_at_frame_times` moves them."""
        return self.frame_offsets_s is not None or self.rolling_shutter is not None

    def positions_at_frame_times(self, breaks: Sequence[int] = ()) -> np.ndarray:
        """:meth:`positions`, each moved from when it was imaged (its row's time in a rolling
        shutter, its frame's on an uneven clock) to its frame's time
        (:func:`pipeline.capture.retimed`, its velocity allowed to jump into the frames
        ``breaks``); as measured where every marker was imaged at its frame's time (an even
        clock, a global shutter)."""
        pos = self.positions()
        if not self.needs_retiming:
            return pos
        return retimed(pos, marker_offsets(pos, height=self.height,
                                           frame_offsets_s=self.frame_offsets_s,
                                           shutter=self.rolling_shutter), self.fps,
                       breaks=breaks)

    @classmethod
    def from_rows(cls, positions: np.ndarray, quality: np.ndarray, **fields) -> "Tracks":
        """Tracks from per-frame rows: ``positions`` ``(n, J, 2)`` px (NaN where a marker was
        not found) and ``quality`` ``(n, J)`` of the ``joints`` (default B, A, D, F); every
        other field by name."""
        joints = fields.get("joints", col.JOINTS)
        return cls(table=_tracks_table(positions, quality, fields["fps"], joints),
                   n_frames=len(positions), **fields)

    def positions(self) -> np.ndarray:
        """Array ``(n_frames, J, 2)`` of pixel positions of the :attr:`joints` (B, A, D, F),
        NaN in gaps."""
        out = np.full((self.n_frames, len(self.joints), 2), np.nan)
        t = self.table
        for k, name in enumerate(self.joints):
            rows = t[t[col.MARKER] == name]
            out[rows[col.FRAME].to_numpy(), k, 0] = rows[col.X_PX].to_numpy()
            out[rows[col.FRAME].to_numpy(), k, 1] = rows[col.Y_PX].to_numpy()
        return out

    def quality(self) -> np.ndarray:
        """Array ``(n_frames, J)`` of the markers' qualities (B, A, D, F; 0 in gaps)."""
        out = np.zeros((self.n_frames, len(self.joints)))
        t = self.table
        for k, name in enumerate(self.joints):
            rows = t[t[col.MARKER] == name]
            out[rows[col.FRAME].to_numpy(), k] = rows[col.QUALITY].to_numpy()
        return out

    def wide(self) -> pd.DataFrame:
        """One row per frame: ``frame, t_s, B_x_px, B_y_px, ..., F_y_px``."""
        pos = self.positions()
        data = {col.FRAME: np.arange(self.n_frames), col.T: np.arange(self.n_frames) / self.fps}
        for k, name in enumerate(self.joints):
            data[f"{name}_x_px"], data[f"{name}_y_px"] = pos[:, k, 0], pos[:, k, 1]
        return pd.DataFrame(data)


def _tracks_table(pos: np.ndarray, quality: np.ndarray, fps: float,
                  joints: tuple[str, ...] = col.JOINTS) -> pd.DataFrame:
    n = pos.shape[0]
    frames = np.repeat(np.arange(n), len(joints))
    return pd.DataFrame({
        col.FRAME: frames,
        col.T: frames / fps,
        col.MARKER: np.tile(np.array(joints), n),
        col.X_PX: pos[:, :, 0].ravel(),
        col.Y_PX: pos[:, :, 1].ravel(),
        col.DETECTED: np.isfinite(pos[:, :, 0]).ravel(),
        col.QUALITY: quality.ravel(),
    })


@dataclass(frozen=True, eq=False)
class TrackedFrame:
    """One frame as :meth:`Tracking.rows` yields it."""

    index: int                  # frames from the first one tracked: the tracks' clock
    number: int                 # the frame's index in the clip
    frame: np.ndarray | None    # its image, valid until the next row (None: missing from
    #                             the clip's numbering, a gap in every track)
    positions: np.ndarray       # (J, 2) px of the joints (B, A, D, F), NaN where not found
    quality: np.ndarray         # (J,) contrast over noise, 0 where not found


def _knees_from(b, f, l_ba: float, l_af: float):
    """Left and right intersections of circles |P−B| = l_ba, |P−F| = l_af (image coords)."""
    ax, ay = f[0] - b[0], f[1] - b[1]
    dist = math.hypot(ax, ay)
    if dist < 1e-9:
        return None
    ux, uy = ax / dist, ay / dist
    along = (l_ba * l_ba - l_af * l_af + dist * dist) / (2 * dist)
    off = math.sqrt(max(l_ba * l_ba - along * along, 0.0))
    bx, by = b[0] + along * ux, b[1] + along * uy
    p, q = (bx + off * uy, by - off * ux), (bx - off * uy, by + off * ux)
    return (p, q) if p[0] <= q[0] else (q, p)


class _Marker:
    """One marker's look, its recent positions (frame, x, y) and its gap state."""

    def __init__(self, name: str, look: MarkerLook, pos) -> None:
        self.name = name
        self.look = look
        self.edge_votes: list[float] | None = [] if look.body_edges else None
        """The smeared measurements' verdicts on the look's body edge, until it is settled."""
        self.history: deque[tuple[int, float, float]] = deque(maxlen=3)
        self.gap_start: int | None = None
        self.gap_reason = ""
        self.lost_at: int | None = None
        self.last = (float(pos[0]), float(pos[1]))
        self.vel = (0.0, 0.0)      # px per frame at the last position
        self.edges_tried = False
        """Whether its last measurement tried its edges first (:func:`edges_tried`)."""
        self.recent: deque[tuple[float, float]] = deque(maxlen=OWN_LOOK_FRAMES)
        """The last measurements' contrast and edges' RMS off their circle (NaN: measured by
        the smear model): the marker's own look, which a part of it covered departs from."""

    def departs(self, c: Centre, i: int) -> bool:
        """Whether measurement ``c`` departs from the marker's own look (a part of it
        covered, an object touching it): its contrast below :data:`CONTRAST_DROP` of its
        recent median or above its inverse (a dark occluder behind a light marker), or,
        measured by its edges, edges further off their circle than :data:`EDGE_RMS_PX` and
        :data:`EDGE_RMS_FACTOR` times their recent median."""
        if len(self.recent) < OWN_LOOK_MIN:
            return False
        # (measured by the edges or by the smear model, a marker's contrast is over its rim or
        # over the scene beyond it: each is weighed against its own kind; its surround is not,
        # as mains flicker moves a light scene's by more than a partly covered marker's. A
        # marker coming back from a gap is weighed against its last looks of either kind
        # where it has too few of its own: it comes out from behind what hid it part by part,
        # and its edges fail while it does)
        alike = [v for v, e in self.recent if math.isfinite(e) == bool(c.edges)]
        if self.gap_start is not None and len(alike) < OWN_LOOK_MIN:
            alike = [v for v, _ in self.recent]
            # (back from behind something, a marker whose edges always measured it and whose
            # edges were tried but failed: a part of it is still covered; for at most
            # OWN_LOOK_FRAMES, after which the smear model may take it, its other checks kept)
            if not c.edges and self.edges_tried and self.gap_reason in COVERED and \
                    i - self.gap_start < OWN_LOOK_FRAMES and \
                    all(math.isfinite(e) for _, e in self.recent):
                return True
        if len(alike) >= OWN_LOOK_MIN:
            contrast = statistics.median(alike)
            if not CONTRAST_DROP < c.contrast / contrast < 1.0 / CONTRAST_DROP:
                return True
        rms = [e for _, e in self.recent if math.isfinite(e)]
        return bool(c.edges and rms and c.edge_rms_px > max(
            EDGE_RMS_PX, EDGE_RMS_FACTOR * statistics.median(rms)))

    def steady(self, i: int) -> bool:
        """Whether its last three frames, up to frame ``i`` − 1, were all measured."""
        h = self.history
        return len(h) == 3 and h[-1][0] == i - 1 and h[0][0] == i - 3

    def predict(self, i: int) -> tuple[float, float]:
        """Expected position in frame ``i``: constant acceleration over the last three
        frames, else constant velocity from the last position."""
        h = self.history
        if not h:
            return self.last
        i1, x1, y1 = h[-1]
        if self.steady(i):
            (_, xa, ya), (_, xb, yb) = h[0], h[1]
            return (3 * x1 - 3 * xb + xa, 3 * y1 - 3 * yb + ya)
        return (x1 + self.vel[0] * (i - i1), y1 + self.vel[1] * (i - i1))

    def velocity(self, i: int) -> tuple[float, float]:
        """Expected velocity in frame ``i`` (px per frame interval)."""
        h = self.history
        if self.steady(i):
            (_, xa, ya), (_, xb, yb), (_, x1, y1) = h
            ax, ay = x1 - 2 * xb + xa, y1 - 2 * yb + ya
            return (x1 - xb + 1.5 * ax, y1 - yb + 1.5 * ay)
        return self.vel

    def weigh_edge(self, ratio: float) -> None:
        """One smeared measurement's verdict on the look's body edge (the layer model's
        residual with it over without it); after :data:`BODY_EDGE_VOTES` the median settles
        it: the edge is kept (and no longer weighed) or dropped from the look."""
        if self.edge_votes is None or not math.isfinite(ratio):
            return
        self.edge_votes.append(ratio)
        if len(self.edge_votes) >= BODY_EDGE_VOTES:
            if float(np.median(self.edge_votes)) > 1.0 - BODY_EDGE_GAIN:
                self.look = replace(self.look, body_edges=())
            self.edge_votes = None

    def accept(self, i: int, x: float, y: float, c: Centre | None = None) -> None:
        h = self.history
        if h:
            i0, x0, y0 = h[-1]
            di = max(i - i0, 1)
            self.vel = ((x - x0) / di, (y - y0) / di)
        h.append((i, x, y))
        self.last = (x, y)
        if c is not None:
            self.recent.append((c.contrast, c.edge_rms_px if c.edges else math.nan))


class _Exposure:
    """The exposure (frame intervals) from the smear lengths the layer model fits to fast
    markers over their speeds: the median of the first :data:`EXPOSURE_SAMPLES`. The blur of
    the optics and the codec reads as a smear too, so an exposure shorter than about a third
    of a frame interval comes out as 0.1–0.3 (which moves the release and take-off fits by a
    few thousandths of a frame: the exposure enters them squared)."""

    def __init__(self) -> None:
        self.samples: list[float] = []
        self.known: float | None = None
        """The exposure once it is measured well enough to be used, else ``None``."""

    @property
    def wanted(self) -> bool:
        return len(self.samples) < EXPOSURE_SAMPLES

    def add(self, smear_px: float, speed_px: float) -> None:
        if self.wanted and math.isfinite(smear_px) and speed_px > 0:
            self.samples.append(min(smear_px / speed_px, 1.0))
            if len(self.samples) >= EXPOSURE_MIN_SAMPLES:
                self.known = float(np.median(self.samples))

    @property
    def estimate(self) -> float:
        return float(np.median(self.samples)) if len(self.samples) >= 5 else math.nan


class Tracking:
    """A clip being tracked: made, it finds the robot in the first frame (or raises);
    :meth:`rows` then streams every frame's positions, and :meth:`tracks` gathers those so
    far. Frames in, positions out: what is done with the frames as they pass (an overlay
    video, a progress bar, crops for the report, an early start of the analysis) is the
    caller's, as consumers of the rows (:mod:`pipeline.watchers`).

    Parameters
    ----------
    source
        An opened video (:func:`pipeline.frames.video.open_video`).
    polarity
        ``+1`` light markers, ``-1`` dark markers, ``None``: detected from the first frame.
    marker_diameter_px
        Marker disc diameter; ``None``: measured on the first frame.
    start, stop
        Frame range to track (0-based, stop exclusive).
    max_gap
        A marker missing for more frames than this is lost for good.
    knees_pass
        The robot has no knee stop: knees that meet in flight pass each other (A keeps the
        side it was heading to, judged from its motion just before they met).
    points
        Pixel positions of B, A, D, F in the first frame tracked (read off by the user), used
        instead of the automatic search (:func:`~pipeline.markers.detect.robot_from_points`).
    points_frame
        The clip's frame the ``points`` were read in: a later one than ``start`` tracks from
        ``start`` as usual and starts afresh from the points there (markers lost or in a gap
        come back), to go on after a loss.
    roi
        Search only this region of the first frame (x0, y0, x1, y1 in px).
    marker_colour
        The markers' colour in a colour clip (a name of
        :data:`~pipeline.markers.colour.COLOURS` or ``RRGGBB``); ``None``: found from the
        first frame (:mod:`pipeline.markers.colour`).
    rolling_shutter
        The camera's rolling shutter, where it has one: the knees are put where B and F,
        imaged at their own rows' times, and the links place them at the knees' row's time
        (near the straight pose a fraction of a pixel in B–F moves them by many).
    joints
        The robot's markers: B, A, D, F (the rhombus), or B, F (a robot of two markers,
        found by :func:`~pipeline.markers.detect.find_pair`; quadrant markers are the
        rhombus's only).
    upright
        A robot of two markers stands about upright (a prismatic hopper; a baton's rod lies
        at an angle: :func:`~pipeline.markers.detect.find_pair`).
    links
        A marker set's links (pairs of the ``joints``' names; a marker set is found by its
        ``points`` only: it has no topology to search by).
    foot
        The marker on the ground (a marker set's first ground marker; default F, the
        last joint): where the report's crops are framed and the lift is watched for.
    anchored
        The markers move with the first (B) from frame to frame, each changing its offset
        from it steadily (a flight filmed at a few frames per swing of the linkage, when the
        foot's own motion, yanked off the ground, does not predict it): B is found by its own
        motion, every other marker where its last offset from B, and that offset's rate,
        put it.

    Raises
    ------
    TrackingError
        If the first frame does not show the four markers of the robot
        (:class:`~pipeline.markers.detect.RobotNotFound` from the automatic search), or a marker
        cannot be measured in the first frames.
    VideoError
        If the clip cannot be decoded.
    """

    def __init__(self, source: VideoSource, *, polarity: int | None = None,
                 marker_diameter_px: float | None = None, start: int = 0,
                 stop: int | None = None, max_gap: int = 60, knees_pass: bool = False,
                 points: dict[str, tuple[float, float]] | None = None,
                 roi: Roi | None = None, points_frame: int | None = None,
                 marker_colour: str | None = None,
                 rolling_shutter: RollingShutter | None = None,
                 joints: tuple[str, ...] = col.JOINTS, upright: bool = True,
                 links: tuple[tuple[str, str], ...] | None = None,
                 foot: str | None = None, anchored: bool = False) -> None:
        self.source, self.start = source, start
        self.foot_index = len(joints) - 1 if foot is None else tuple(joints).index(foot)
        if points_frame is not None and (points is None or points_frame < start or (
                stop is not None and points_frame >= stop)):
            need = "needs points and " if points is None else ""
            raise TrackingError(f"video {source.path}: the points' frame {points_frame} {need}"
                                f"must lie in the frames tracked ({start}:"
                                f"{'' if stop is None else stop})")
        self._reseed = None
        if links is not None and points_frame is not None and points_frame > start:
            raise TrackingError(f"video {source.path}: a set of markers is found by its points "
                                "in the first frame tracked: give --points there (without "
                                "--points-frame), or start the frames tracked at the points' "
                                "frame (--frames)")
        if points_frame is not None and points_frame > start:   # a fresh start there
            self._reseed, points = (points_frame - start, points), None
        self.stop = stop
        self._colour: dict = {}       # the projection of colour the markers are read in

        def detect(f0, noise):
            with located(f"video {source.path}"):
                if points is not None:
                    return robot_from_points(f0, points, noise=noise, polarity=polarity,
                                             diameter_px=marker_diameter_px,
                                             bit_depth=source.bit_depth, joints=joints,
                                             linkage=links is None)
                if links is not None:
                    raise TrackingError(f"video {source.path}: a set of markers "
                                        f"({', '.join(joints)}) is found by its points: give "
                                        "--points " + " ".join(f"{j}=x,y" for j in joints)
                                        + " (the markers' pixel positions in the first frame "
                                        "analysed)")
                if tuple(joints) != col.JOINTS:
                    if polarity == QUADRANT:
                        raise TrackingError("quadrant markers are tracked on the rhomboid "
                                            "linkage only (--markers light or dark)")
                    return find_pair(f0, noise=noise, polarity=polarity,
                                     diameter_px=marker_diameter_px, roi=roi,
                                     bit_depth=source.bit_depth, upright=upright)
                quadrants = dict(noise=noise, diameter_px=marker_diameter_px, roi=roi,
                                 bit_depth=source.bit_depth)
                if polarity == QUADRANT:
                    return find_quadrant_robot(f0, **quadrants)
                try:
                    return find_robot(f0, noise=noise, polarity=polarity,
                                      diameter_px=marker_diameter_px, roi=roi,
                                      bit_depth=source.bit_depth,
                                      pixel_step=1 if source.projection is None else
                                      source.chroma_step)
                except RobotNotFound:
                    # black and white checkers show in the luma only (a projection toward a
                    # colour cancels them)
                    if polarity is not None or source.projection is not None:
                        raise
                    try:                    # no discs: quadrant markers, perhaps
                        return find_quadrant_robot(f0, **quadrants)
                    except RobotNotFound:
                        pass
                    raise

        bgr = self._colour_frame() if source.has_colour else None
        if marker_colour is not None and bgr is None:
            raise TrackingError(f"video {source.path}: --marker-colour {marker_colour} needs a "
                                "colour video, and this one is grey")
        def found(f0, noise):
            """The robot found in the first frame."""
            det = detect(f0, noise)
            if marker_diameter_px is None and det.radius < 2.0:
                raise TrackingError(f"video {source.path}: markers of {2 * det.radius:.1f} px "
                                    "are too small to measure (need a diameter of at least "
                                    "4 px)")
            return det

        def begin(f0, noise):
            """The robot found in the first frame, and the tracker set up on it."""
            det = found(f0, noise)
            # codec-frozen still frames hide the sensor's noise from frame differences; the
            # image's own fine structure still shows it (and a projection of colour, the
            # codec's texture in the chroma: the markers' edges are weighed against it)
            floor = spatial_noise(f0) if source.projection is None else texture_noise(f0)
            return det, _Tracker(f0, det, max(noise, floor), source, max_gap, knees_pass,
                                 rolling_shutter,
                                 None if links is None else neighbours(det.joints, links),
                                 anchored)

        (det, self._tracker), f0, noise = self._detected(begin) if bgr is None else \
            self._detect_in_colour(begin, found, bgr, marker_colour)
        self.polarity = det.polarity
        self.detection = det            # what the search found in the first frame
        self.first_frame = f0
        self._results = _Results()
        self.n_frames = 0
        self._meta = {**source.metadata(), **self._colour}

    def _first_frames(self) -> tuple[np.ndarray, float]:
        """Start streaming the frames (made grey by the source's projection): the first one
        and the noise of the first two."""
        source, start, stop = self.source, self.start, self.stop
        self._frames = source.frames(start, stop)
        try:
            i0, f0 = next(self._frames)
            f0 = f0.copy()
        except StopIteration:
            raise VideoError(f"video {source.path}: no frame in the range {start}:{stop}") \
                from None
        if i0 != start:
            raise VideoError(f"video {source.path}: frame {start}, the first of the range, is "
                             f"missing from the clip (the next is {i0}); start at a frame it "
                             "has")
        try:
            i1, f1 = next(self._frames)
        except StopIteration:
            raise TrackingError(f"video {source.path}: a clip of one frame cannot be "
                                "tracked") from None
        self._first = ((i0, f0), (i1, f1))
        return f0, estimate_noise(f0, f1)

    def _detected(self, detect):
        """``detect(first frame, noise)``, the first frame and the noise it took."""
        f0, noise = self._first_frames()
        if self.source.projection is None:
            return detect(f0, noise), f0, noise
        try:
            return detect(f0, noise), f0, noise
        except TrackingError:      # a projection of colour: still frames hide the codec's
            noise = max(noise, texture_noise(f0))   # texture in the chroma, its noise
            return detect(f0, noise), f0, noise

    def _colour_frame(self) -> np.ndarray | None:
        """The first frame in BGR where its pixels have colour (a grey scene stored with
        chroma planes has none: every pixel's channels within :data:`GREY_LEVELS`)."""
        source = self.source
        source.colour_out = True
        try:
            bgr = next(source.frames(self.start, self.start + 1))[1].copy()
        except StopIteration:
            return None
        finally:
            source.colour_out = False
        spread = bgr.max(axis=2).astype(np.int16) - bgr.min(axis=2)
        return bgr if float(np.mean(spread > GREY_LEVELS)) > COLOURED_FRACTION else None

    def _detect_in_colour(self, begin, found, bgr: np.ndarray, marker_colour: str | None):
        """``begin`` (the robot found, the tracker set up on it) in a colour clip's first frame
        (:mod:`pipeline.markers.colour`): in the projection fitted to the markers ``found`` in
        the named colour's projection, else in the luma or, where the luma shows none, in the
        first sticker colour's projection that shows them (in the luma, the tracker set up
        there); where the fitted projection fails, in that colour's own (its error, if that
        fails too)."""
        source = self.source
        if marker_colour is not None:
            tries = [named_colour(marker_colour, bgr)]
        else:
            tries = [LUMA, *sticker_projections(bgr)]
        first_error = None
        for projection in tries:
            source.projection = None if projection.is_luma else projection
            try:
                got, f0, noise = self._detected(begin if projection.is_luma else found)
                break
            except TrackingError as exc:
                first_error = first_error or exc
        else:
            source.projection = None
            if marker_colour is not None and isinstance(first_error, RobotNotFound):
                raise RobotNotFound(f"{first_error} (searched where {marker_colour} stands out: "
                                    "check --marker-colour)", first_error.frame,
                                    first_error.candidates, first_error.region,
                                    first_error.joints) from None
            raise first_error
        if source.projection is None:
            return got, f0, noise
        try:                          # the direction the markers found stand out most in
            source.projection = fisher_projection(bgr, got.positions, got.radius)
            return self._detected(begin)
        except (TrackingError, ValueError):
            source.projection = projection
            return self._detected(begin)
        finally:
            p = source.projection
            self._colour = {"colour": p.name, "colour_weights_bgr": list(p.weights),
                            "colour_offset": p.offset}

    @property
    def start_positions(self) -> np.ndarray:
        """``(J, 2)`` px of the joints (B, A, D, F) measured in the first frame."""
        return self._tracker.start_positions

    @property
    def link_length_px(self) -> float:
        """The links' mean length in the first frame (a two-marker robot's B–F distance)."""
        return self._tracker.link_length_px

    @property
    def joints(self) -> tuple[str, ...]:
        """The markers tracked, in the positions' order (B, A, D, F; or B, F)."""
        return self._tracker.joints

    @property
    def marker_radius_px(self) -> float:
        return self._tracker.radius

    def rows(self) -> Iterator[TrackedFrame]:
        """Track every frame: one :class:`TrackedFrame` each, frames missing from the clip's
        numbering as rows of gaps. At the end, checks that the first frames showed every
        marker and logs the markers lost for good."""
        tracker, start = self._tracker, self.start
        first, second = self._first
        self._first = None
        for i, frame in _chain(first, second, self._frames):
            k = i - start
            for gap in range(self.n_frames, k):   # frames missing from the clip
                pos, quality = tracker.skip(gap)
                self._results.append(pos, quality)
                yield TrackedFrame(gap, gap + start, None, pos, quality)
            reseeding = self._reseed is not None and k == self._reseed[0]
            if reseeding:
                tracker.reseed(k, self._reseed[1])
            pos, quality = tracker.step(frame, k)
            if reseeding and not np.isfinite(pos).all():
                missed = [name for name, p in zip(tracker.joints, pos)
                          if not np.isfinite(p).all()]
                x, y = self._reseed[1][missed[0]]
                raise TrackingError(f"video {self.source.path}: frame {i}: no marker {missed[0]} "
                                    f"found near --points {missed[0]}={x:g},{y:g} (the points of "
                                    "--points-frame must be the markers' positions in that "
                                    "frame)")
            self._results.append(pos, quality)
            self.n_frames = k + 1
            yield TrackedFrame(k, i, frame, pos, quality)
        if self._reseed is not None and self._reseed[0] >= self.n_frames:
            raise TrackingError(f"video {self.source.path}: the points' frame "
                                f"{self._reseed[0] + start} is not in the clip (its last frame "
                                f"tracked is {self.n_frames - 1 + start})")
        tracker.finish(self.n_frames)
        _check_first_frames(self._results, self.source.path, tracker.joints)
        for name, frame in tracker.lost.items():
            log.warning("video %s: marker %s lost for good at frame %d", self.source.path,
                        name, frame + start)
        self._meta = {**self.source.metadata(), **self._colour}   # the frame count is known now

    def tracks(self) -> Tracks:
        """The tracks of the frames so far."""
        t = self._tracker
        pos, quality = self._results.arrays(len(t.joints))
        return Tracks.from_rows(
            pos, quality, fps=self.source.fps, width=self.source.width,
            height=self.source.height, polarity=self.polarity, marker_radius_px=t.radius,
            noise_sigma=t.noise, link_length_px=t.link_length_px, gaps=list(t.gaps),
            lost=dict(t.lost), video=dict(self._meta), exposure_frames=t.exposure.estimate,
            exposure_samples=len(t.exposure.samples), joints=t.joints)


    def run(self, *consumers: Callable[[TrackedFrame], None]) -> Tracks:
        """Track every frame, handing each row to the ``consumers`` in turn; the tracks."""
        for row in self.rows():
            for consume in consumers:
                consume(row)
        return self.tracks()


def track(source: VideoSource, **options) -> Tracks:
    """Track B, A, D, F through ``source`` (streamed: frames are not kept); ``options`` are
    :class:`Tracking`'s."""
    return Tracking(source, **options).run()


def _background(frame: np.ndarray, pts: np.ndarray, looks: list[MarkerLook],
                links: tuple[tuple[int, ...], ...] = NEIGHBOURS) -> np.ndarray:
    """The first frame without the robot's markers and links (filled in from around them,
    ``cv2.inpaint``): what a marker moving away uncovers (the ground, its line, texture)."""
    mask = np.zeros(frame.shape[:2], np.uint8)
    for k, look in enumerate(looks):
        outer = (look.backing_radius_px or look.radius_px) + 2.0
        cv2.circle(mask, (int(round(pts[k][0] * 16)), int(round(pts[k][1] * 16))),
                   int(round(outer * 16)), 255, -1, cv2.LINE_8, 4)
        for j, width in zip(links[k], look.link_widths_px):
            p, q = pts[k], pts[j]
            cv2.line(mask, (int(round(p[0] * 16)), int(round(p[1] * 16))),
                     (int(round(q[0] * 16)), int(round(q[1] * 16))), 255,
                     max(int(math.ceil(width + 3.0)), 1), cv2.LINE_8, 4)
    # 8- or 16-bit grey levels, inpainted at their own depth
    return cv2.inpaint(frame, mask, 3, cv2.INPAINT_TELEA).astype(np.float32)


def _axis_offset(b: Centre, f: Centre, p: Centre) -> float:
    """Distance (px) of ``p`` from the B→F axis, positive on its left (image coordinates)."""
    ax, ay = f.x - b.x, f.y - b.y
    return (ax * (p.y - b.y) - ay * (p.x - b.x)) / max(math.hypot(ax, ay), 1e-9)


FIRST_FRAMES = 5
"""Every marker must be found in most of this many first frames (it is the robot at rest)."""


def _check_first_frames(results: "_Results", path, joints: tuple[str, ...] = col.JOINTS
                        ) -> None:
    """A joint the first frames do not show is not one of the robot's markers (or is at the
    image's edge, or hidden): an error, not a track with holes."""
    pos, _ = results.arrays(len(joints))
    head = np.isfinite(pos[:FIRST_FRAMES, :, 0])
    for k, name in enumerate(joints):
        if len(head) and head[:, k].sum() < 0.5 * len(head) + 0.5:
            raise TrackingError(f"video {path}: marker {name} is not found in the first "
                                f"{len(head)} frames (at the image's edge, or hidden): is this "
                                "the robot's linkage?")


def _chain(first, second, rest):
    yield first
    yield second
    yield from rest


class _Results:
    """Positions ``(J, 2)`` and qualities ``(J,)`` of each frame, gathered into arrays in
    blocks (bounded overhead per frame)."""

    BLOCK = 256

    def __init__(self) -> None:
        self.blocks: list[np.ndarray] = []
        self.rows: list[np.ndarray] = []

    def append(self, pos: np.ndarray, quality: np.ndarray) -> None:
        self.rows.append(np.concatenate([pos.ravel(), quality]))
        if len(self.rows) == self.BLOCK:
            self.blocks.append(np.array(self.rows))
            self.rows = []

    def arrays(self, n_joints: int = 4) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(n, J, 2)`` and qualities ``(n, J)`` of the frames so far."""
        table = np.concatenate(self.blocks + [np.array(self.rows).reshape(-1, 3 * n_joints)])
        return table[:, :2 * n_joints].reshape(-1, n_joints, 2), table[:, 2 * n_joints:]


class _Tracker:
    """The markers' state from frame to frame."""

    def __init__(self, frame: np.ndarray, det: RobotDetection, noise: float,
                 source: VideoSource, max_gap: int, knees_pass: bool = False,
                 shutter: RollingShutter | None = None,
                 links: tuple[tuple[int, ...], ...] | None = None,
                 anchored: bool = False) -> None:
        self.noise, self.pol = noise, det.polarity
        self.anchored = anchored
        self.knees_pass = knees_pass
        self.shutter, self.fps = shutter, (source.fps if shutter is not None else 0.0)
        self.a_side = 1.0           # A left of the B→F axis (+1) or right of it (-1)
        self.a_offsets: deque[tuple[int, float]] = deque(maxlen=2)   # A's distance from it
        self.linkage_offsets: dict[int, tuple[int, float, float] | None] = {
            A: None, D: None, B: None, F: None}
        """Each knee's last offset from where B, F and the links put it, and each end's from
        where the other three joints put it: (frame, dx, dy)."""
        self.knee_places: dict[int, tuple[int, float, tuple[float, float]]] = {}
        """Each knee's last place from B, F and the links: (frame, A's side, (x, y))."""
        self.knee_steps: dict[int, tuple[float, float]] = {}
        """This frame's step of the place of each knee whose own track is not steady."""
        self.width, self.height, self.max_gap = source.width, source.height, max_gap
        self.joints = det.joints
        self.links = links if links is not None else neighbours(self.joints)
        self.ib, self.if_ = 0, len(self.joints) - 1      # B and F: the first and the last
        self.has_knees = tuple(self.joints) == col.JOINTS and links is None
        # the markers each frame's own motion predicts: the rhombus's B and F (its knees
        # follow from them), every marker of any other robot
        self.own = (self.ib, self.if_) if self.has_knees else tuple(range(len(self.joints)))
        if anchored:
            self.own = (self.ib,)
        known = tuple(self.joints) in (col.JOINTS, ("B", "F"))   # B's and F's body parts
        pts = det.positions
        looks, centres = [], []
        for k, name in enumerate(self.joints):
            links = [pts[j] - pts[k] for j in self.links[k]]
            if det.polarity == QUADRANT:       # measured at its saddle: no layer model
                c = quadrant_centre(frame, *pts[k], radius=det.radius)
                got = None if c is None else StillMarker(c, MarkerLook(det.radius, QUADRANT,
                                                                       c.contrast))
            else:
                got = marker_look(frame, *pts[k], polarity=det.polarity, noise=noise,
                                  radius_px=det.radius, links=links,
                                  body_edge=known and name in ("B", "F"))
            if got is None:
                raise TrackingError(f"video {source.path}: marker {name} cannot be measured in "
                                    "the first frame")
            centres.append((got.centre.x, got.centre.y))
            looks.append(got.look)
        self.start_positions = np.array(centres)
        pts = self.start_positions
        if self.has_knees:
            self.l_ba = float(np.mean([np.hypot(*(pts[B] - pts[A])),
                                       np.hypot(*(pts[B] - pts[D]))]))
            self.l_af = float(np.mean([np.hypot(*(pts[A] - pts[F])),
                                       np.hypot(*(pts[D] - pts[F]))]))
            self.link_length_px = 0.5 * (self.l_ba + self.l_af)
        else:                   # the markers' largest distance apart standing (a pair's B-F)
            self.l_ba = self.l_af = math.nan
            self.link_length_px = max(float(np.hypot(*(p - q))) for k, p in enumerate(pts)
                                      for q in pts[k + 1:])
        self.radius = float(np.mean([lk.radius_px for lk in looks]))
        self.markers = [_Marker(n, lk, p) for n, lk, p in zip(self.joints, looks, pts)]
        self.background = _background(frame, pts, looks, self.links)
        self.exposure = _Exposure()
        self.gaps: list = []
        self.lost: dict = {}

    # -- one frame --------------------------------------------------------------------------
    def step(self, frame: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Track frame ``i``: positions ``(J, 2)`` (px, NaN in gaps) and qualities ``(J,)``
        (contrast in noise σ, 0 in gaps)."""
        mk = self.markers
        expected = [m.predict(i) for m in mk]
        found: dict[int, Centre] = {}
        reasons: dict[int, str] = {}
        for k in self.own:                # B and F first: their own motion predicts them
            # (the rhombus's end in a gap, the other seen: where the knees and the other end
            # put it, after)
            other = mk[F if k == B else B] if self.has_knees else None
            deferred = other is not None and mk[k].gap_start is not None and \
                other.gap_start is None and other.lost_at is None
            if mk[k].lost_at is None and not deferred:
                self._find(frame, i, k, expected, found, reasons)
        if self.has_knees:
            self._step_knees(frame, i, expected, found, reasons)
            self._step_ends(frame, i, expected, found, reasons)
        if self.anchored:
            self._step_anchored(frame, i, expected, found, reasons)
        pos = np.full((len(mk), 2), np.nan)
        quality = np.zeros(len(mk))
        for k, m in enumerate(mk):
            if m.lost_at is not None:
                continue
            c = found.get(k)
            if c is None:
                self._open_gap(m, i, reasons.get(k, "missed"))
                continue
            pos[k] = c.x, c.y
            quality[k] = c.contrast / self.noise
            self._close_gap(m, i)
            m.accept(i, c.x, c.y, c)
        return pos, quality

    def _step_anchored(self, frame: np.ndarray, i: int, expected: list, found: dict,
                       reasons: dict) -> None:
        """Every marker but B, where B found in frame ``i`` and its last offset from B, and
        that offset's rate, put it (``anchored``)."""
        mk = self.markers
        if self.ib not in found:
            return
        b, mb = found[self.ib], mk[self.ib]
        for k, m in enumerate(mk):
            if k == self.ib or m.lost_at is not None:
                continue
            dv = self._offset_rate(k, i)
            steps = 1 if m.gap_start is None else i - m.history[-1][0] if m.history else 1
            expected[k] = (b.x + m.last[0] - mb.last[0] + dv[0] * steps,
                           b.y + m.last[1] - mb.last[1] + dv[1] * steps)
            self._find(frame, i, k, expected, found, reasons, trusted=True)

    def _off_axis(self, k: int, p, b: Centre) -> tuple[Callable[[Centre], float], float]:
        """How far a measurement of marker ``k`` lies from where its offset from B (found at
        ``b``) is expected, ``p``, its part across the offset's direction weighed
        :data:`ANCHOR_ACROSS` times, and the most it may be: :data:`ANCHOR_REACH` of the
        offset's length (``anchored``: the robot's axis from B turns slowly, the distance along
        it changes fast; a knee lies off it, or half-way along it)."""
        ax, ay = p[0] - b.x, p[1] - b.y
        length = math.hypot(ax, ay) or 1.0
        ux, uy = ax / length, ay / length

        def cost(c: Centre) -> float:
            vx, vy = c.x - b.x, c.y - b.y
            along, across = vx * ux + vy * uy - length, vx * uy - vy * ux
            return along * along + (ANCHOR_ACROSS * across) ** 2
        return cost, (ANCHOR_REACH * length + self.markers[k].look.radius_px) ** 2

    def _offset_rate(self, k: int, i: int) -> tuple[float, float]:
        """Marker ``k``'s offset from B, its change per frame (``anchored``)."""
        vb, vk = self.markers[self.ib].vel, self.markers[k].vel
        return (vk[0] - vb[0], vk[1] - vb[1])

    def _velocity(self, k: int, i: int, p) -> tuple[float, float]:
        """Marker ``k``'s expected velocity in frame ``i`` (px per frame interval) measured at
        ``p``: its own (a knee whose own track is not steady: its place's step,
        :meth:`_step_places`); ``anchored``, the step from its last place to ``p`` (a foot
        yanked by the linkage, and B jerked by it, move as their own past does not
        foretell)."""
        m = self.markers[k]
        if not self.anchored or not m.history:
            step = self.knee_steps.get(k)
            return m.velocity(i) if step is None else step
        i0, x0, y0 = m.history[-1]
        return ((p[0] - x0) / max(i - i0, 1), (p[1] - y0) / max(i - i0, 1))

    def _step_knees(self, frame: np.ndarray, i: int, expected: list, found: dict,
                    reasons: dict) -> None:
        """The knees A and D of frame ``i``, from B and F found there."""
        mk = self.markers
        # the knees: from B and F by the link lengths when both were measured
        knees = None
        self.knee_steps = {}
        if B in found and F in found:
            b, f = self._at_knee_row(i, found[B], found[F])
            knees = _knees_from(b, f, self.l_ba, self.l_af)
        if knees is not None:
            if self.knees_pass and mk[A].gap_reason == "merged" and mk[A].gap_start is not None:
                self._side_after_meeting(i)
            left, right = knees
            places = dict(zip((A, D), (left, right) if self.a_side > 0 else (right, left)))
            self._step_places(i, places)
            for k, place in places.items():
                # a knee followed without a gap: where its last offset from the linkage's
                # place puts it (a camera askew to the robot's plane moves it a few pixels;
                # in the first frame, where it was found); after a gap, at that place
                last = self.linkage_offsets[k]
                if mk[k].gap_start is not None:
                    expected[k] = place
                elif last is not None:
                    expected[k] = (place[0] + last[1], place[1] + last[2])
        va, vd = mk[A].velocity(i), mk[D].velocity(i)
        apart = math.hypot(expected[A][0] - expected[D][0], expected[A][1] - expected[D][1])
        if apart < 3.0 * self.radius + 0.5 * math.hypot(va[0] - vd[0], va[1] - vd[1]):
            for k in (A, D):              # the knees' markers touch: both become gaps
                reasons[k] = "merged"
        else:
            for k in (A, D):
                if mk[k].lost_at is None:
                    self._find(frame, i, k, expected, found, reasons, trusted=knees is not None)
            self._check_knees(found, reasons, expected)
            if knees is not None:
                self._check_linkage(i, found, reasons, places)
        if A in found and B in found and F in found:
            self.a_offsets.append((i, _axis_offset(found[B], found[F], found[A])))

    def _step_places(self, i: int, places: dict) -> None:
        """The knees' places in frame ``i``, and the step each made from the frame before,
        the velocity of a knee whose own track foretells nothing (just back from a gap, or
        in one: the knees turn back at the legs' stop, and its smear along its last motion
        is not the one imaged)."""
        for k, place in places.items():
            before = self.knee_places.get(k)
            if before is not None and before[0] == i - 1 and before[1] == self.a_side and \
                    not self.markers[k].steady(i):
                self.knee_steps[k] = (place[0] - before[2][0], place[1] - before[2][1])
            self.knee_places[k] = (i, self.a_side, place)

    def _step_ends(self, frame: np.ndarray, i: int, expected: list, found: dict,
                   reasons: dict) -> None:
        """B and F of frame ``i`` against where the three other joints found there put each
        (the rhombus's diagonals bisect each other: F at A + D − B, B at A + D − F, each
        moved by its last offset from there, which the perspective of a camera askew to the
        robot's plane changes slowly): one not found by its own motion (covered, or
        reappearing after a gap) is looked for there, and one found is no measurement of its
        marker where it departs from its own look or from the linkage
        (:meth:`_check_linkage`)."""
        places = {}
        for k, other in ((F, B), (B, F)):
            m = self.markers[k]
            if m.lost_at is not None:
                continue
            if not all(j in found for j in (A, D, other)):
                if k not in found and m.gap_start is not None:      # by its own motion
                    self._find(frame, i, k, expected, found, reasons)
                if k in found and m.gap_start is not None and m.departs(found[k], i):
                    del found[k]
                    reasons[k] = "partly hidden"
                continue
            a, d, o = found[A], found[D], found[other]
            place = (a.x + d.x - o.x, a.y + d.y - o.y)
            last = self.linkage_offsets[k]
            if k not in found:
                expected[k] = place if last is None else (place[0] + last[1],
                                                          place[1] + last[2])
                self._find(frame, i, k, expected, found, reasons, trusted=True)
            if k in found:
                places[k] = place
        if len(places) == 2:
            # F's offset from A + D − B is B's from A + D − F turned round: a jump in it is
            # one end's, the one further from where its own motion put it (an end just found
            # again after a gap, whose motion foretells little, before one followed)
            blame = max(places, key=lambda k: self._predicted_miss(k, found[k], i))
            rest = B if blame == F else F
            self._check_linkage(i, found, reasons, {blame: places[blame]}, joints=(blame,))
            c = found[rest]
            if self.markers[rest].departs(c, i):
                del found[rest]
                reasons[rest] = "partly hidden"
            elif blame in found:               # (its offset, where the other end's holds)
                self.linkage_offsets[rest] = (i, c.x - places[rest][0], c.y - places[rest][1])
        else:
            for k, place in places.items():
                self._check_linkage(i, found, reasons, {k: place}, joints=(k,))

    def _predicted_miss(self, k: int, c: Centre, i: int) -> float:
        """How far (px) measurement ``c`` of marker ``k`` lies from where the marker's own
        motion puts it in frame ``i``."""
        p = self.markers[k].predict(i)
        return math.hypot(c.x - p[0], c.y - p[1])

    def _at_knee_row(self, i: int, b: Centre, f: Centre
                     ) -> tuple[tuple[float, float], tuple[float, float]]:
        """B and F where they were when the knees' row (half-way between them) was imaged:
        each moved along its motion by its row's readout time from there (a global shutter:
        as measured)."""
        if self.shutter is None:
            return (b.x, b.y), (f.x, f.y)
        row = 0.5 * (b.y + f.y)
        out = []
        for k, c in ((B, b), (F, f)):
            lag = float(self.shutter.row_offsets_s(row, self.height)
                        - self.shutter.row_offsets_s(c.y, self.height)) * self.fps
            vx, vy = self.markers[k].velocity(i)
            out.append((c.x + vx * lag, c.y + vy * lag))
        return out[0], out[1]

    def skip(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``i`` is missing from the clip: every marker has a gap there."""
        for m in self.markers:
            if m.lost_at is None:
                self._open_gap(m, i, "no frame")
        return np.full((len(self.markers), 2), np.nan), np.zeros(len(self.markers))

    def _find(self, frame, i: int, k: int, expected, found: dict, reasons: dict, *,
              trusted: bool = False) -> None:
        """Measure marker ``k`` near its expected position (after a gap, or where the
        prediction misses, at the best blob of a search window around it)."""
        m = self.markers[k]
        gap = 0 if m.gap_start is None else i - m.gap_start
        p = expected[k]
        reach = m.look.radius_px + 3.0 + math.hypot(*m.vel) + 2.0 * min(gap, 10)
        if self.anchored and k != self.ib:    # the linkage's swing changes its offset from B
            b = self.markers[self.ib].last
            reach += ANCHOR_REACH * math.hypot(m.last[0] - b[0], m.last[1] - b[1])
        if not in_view(frame.shape, p[0], p[1], edge_reach_px(m.look.radius_px, m.vel,
                                                            m.look.halo_px)):
            reasons[k] = "outside"       # at the image's edge: it cannot be measured there
            return
        if (gap == 0 or trusted) and not self.anchored:
            c = self._measure(frame, i, k, p, expected, found)
            if c is not None:
                found[k] = c
                return
        # every blob near enough that measures as a marker: the nearest of those that stand
        # out about as much as the strongest (a patch of background framed by the links
        # passes as a weak marker, not as a strong one). Anchored (a few frames per swing of
        # the linkage, no prediction good to a radius), the strongest blobs, each measured
        # with its smear from its step and kept only where the measurement stays on its blob
        r = m.look.radius_px
        measured = [c for q in self._candidates(frame, p, reach, strongest=self.anchored)
                    if (c := self._measure(frame, i, k, q, expected, found,
                                           gate=(q, r) if self.anchored else (p, reach)))
                    is not None]
        if measured:
            # (anchored, of those standing out half as much: a knee's marker close by may
            # stand out more than a smeared foot)
            alike = ANCHORED_SIMILAR if self.anchored else SIMILAR_CONTRAST
            strongest = max(c.contrast for c in measured)
            if self.anchored and k != self.ib and self.ib in found:
                cost, limit = self._off_axis(k, p, found[self.ib])
                measured = sorted((c for c in measured if cost(c) <= limit), key=cost)
            chosen = next((c for c in measured if c.contrast >= alike * strongest), None)
            if chosen is not None:
                found[k] = chosen
                return
        reasons[k] = "missed"

    def _measure(self, frame, i: int, k: int, p, expected, found: dict,
                 gate=None) -> Centre | None:
        """Marker ``k`` measured at ``p``, given its links, its neighbours and its smear, if it
        passes: it stands out (:data:`MIN_CONTRAST_RATIO`), lies within half a radius of
        ``p`` (or inside ``gate``: centre and radius) and is no other marker."""
        m = self.markers[k]
        look = m.look
        if look.polarity == QUADRANT:      # at its saddle point (:mod:`.markers.quadrant`)
            c = quadrant_centre(frame, p[0], p[1], radius=look.radius_px)
            return c if c is not None and self._passes(c, k, p, found, gate) else None
        v = self._velocity(k, i, p)
        exposure = self.exposure.known
        smear = (v[0] * (exposure or 1.0), v[1] * (exposure or 1.0))
        n = len(self.markers)
        near = [(found[j].x, found[j].y) if j in found else expected[j] for j in range(n)]
        links = [(near[j][0] - p[0], near[j][1] - p[1]) for j in self.links[k]]
        others = []
        for j in range(n):
            if j != k:
                vj = self.markers[j].vel
                clear = self.markers[j].look.radius_px + 2.0 + 0.5 * math.hypot(*vj)
                others.append((near[j][0], near[j][1], clear))
        weigh = m.edge_votes is not None
        c = measure_marker(frame, p[0], p[1], look=look, noise=self.noise, smear=smear,
                           links=links, others=others, background=self.background,
                           fit_smear=exposure is None, compare_edges=weigh)
        m.edges_tried = edges_tried(look, smear)
        if c is None or not self._passes(c, k, p, found, gate):
            return None
        speed = math.hypot(*v)
        if self.exposure.wanted and speed >= EXPOSURE_MIN_SPEED_PX:
            if c.edges or exposure is not None:
                # measured by its edges, or with the smear's length given: the layer model
                # with the length free measures it
                fitted = smear_centre(frame, c.x, c.y, look=look, smear=smear, links=links,
                                      others=others, background=self.background,
                                      compare_edges=weigh)
                if fitted is not None:
                    self.exposure.add(fitted.smear_px, speed)
            else:
                self.exposure.add(c.smear_px, speed)
        m.weigh_edge(c.edge_ratio)
        return c

    def _passes(self, c: Centre, k: int, p, found: dict, gate) -> bool:
        """Whether marker ``k``'s measurement ``c`` at ``p`` stands out
        (:data:`MIN_CONTRAST_RATIO`), has this marker's size where its edges measured it, lies
        within half a radius of ``p`` (or inside ``gate``: centre and radius) and is no other
        marker."""
        look = self.markers[k].look
        least = ANCHORED_CONTRAST_RATIO if self.anchored else MIN_CONTRAST_RATIO
        if c.contrast < least * look.contrast:
            return False
        if c.edges and not 0.7 * look.radius_px <= c.radius <= 1.4 * look.radius_px:
            return False                  # not this marker's edge (two discs merged)
        centre, limit = gate if gate is not None else (p, 0.5 * look.radius_px)
        if math.hypot(c.x - centre[0], c.y - centre[1]) > limit:
            return False
        return all(j == k or math.hypot(c.x - q.x, c.y - q.y) >= 2.0 * look.radius_px
                   for j, q in found.items())

    def _candidates(self, frame: np.ndarray, p, reach: float, *, strongest: bool = False
                    ) -> list[tuple[float, float]]:
        """Blobs of about a marker's size within ``reach`` of ``p``, nearest first: the
        nearest :data:`CANDIDATES`, with ``strongest`` and the strongest as many (a wide
        search over a textured wall)."""
        r = self.radius
        half = int(math.ceil(reach))
        x0, y0 = int(round(p[0])) - half, int(round(p[1])) - half
        cx0, cy0 = max(x0, 0), max(y0, 0)
        roi = frame[cy0:min(y0 + 2 * half + 1, self.height), cx0:min(x0 + 2 * half + 1,
                                                                      self.width)]
        if roi.shape[0] < 3 or roi.shape[1] < 3:
            return []
        if self.pol == QUADRANT:           # quadrant markers: the strongest saddles there
            cands = [(x, y) for x, y, _, _ in saddle_candidates(
                frame, most=CANDIDATES, region=(cx0, cy0, cx0 + roi.shape[1],
                                                cy0 + roi.shape[0]))]
        else:
            k = max(3, int(round(r)) | 1)
            sm = cv2.blur(roi.astype(np.float32) * self.pol, (k, k))
            peaks = (sm == cv2.dilate(sm, np.ones((3, 3), np.uint8))) & \
                (sm > np.percentile(sm, 75))
            ys, xs = np.nonzero(peaks)
            cands = [(float(x + cx0), float(y + cy0)) for x, y in zip(xs, ys)]
            if strongest:
                best = [cands[j] for j in np.argsort(-sm[ys, xs])[:CANDIDATES]]
        cands.sort(key=lambda q: (q[0] - p[0]) ** 2 + (q[1] - p[1]) ** 2)
        if strongest and self.pol != QUADRANT:         # the nearest and the strongest
            near = cands[:CANDIDATES]
            return sorted(set(near) | set(best), key=lambda q: (q[0] - p[0]) ** 2
                          + (q[1] - p[1]) ** 2)
        return cands[:CANDIDATES]

    def _check_knees(self, found: dict, reasons: dict, expected) -> None:
        """Keep the knees only as a pair of distinct markers, each nearer its own expected
        position, A left of the B→F axis and D right of it: never a swapped pair."""
        if A in found and D in found:
            a, d = found[A], found[D]
            if math.hypot(a.x - d.x, a.y - d.y) < 2.0 * self.radius:   # one disc twice
                for k in (A, D):
                    del found[k]
                    reasons[k] = "merged"
                return
            pa, pd_ = expected[A], expected[D]
            if not (math.hypot(pa[0] - a.x, pa[1] - a.y) < math.hypot(pa[0] - d.x, pa[1] - d.y)
                    and math.hypot(pd_[0] - d.x, pd_[1] - d.y)
                    < math.hypot(pd_[0] - a.x, pd_[1] - a.y)):
                for k in (A, D):
                    del found[k]
                    reasons[k] = "ambiguous"
                return
        if B in found and F in found:
            for k, want in ((A, self.a_side), (D, -self.a_side)):
                if k in found and _axis_offset(found[B], found[F], found[k]) * want < 0:
                    del found[k]
                    reasons[k] = "wrong side"

    def _check_linkage(self, i: int, found: dict, reasons: dict, expected,
                       joints: tuple[int, ...] = (A, D)) -> None:
        """A knee (or an end, ``joints``) is no measurement of its marker (a part of it
        covered, an occluder's edge beside it) where its look departs from its own
        (:meth:`_Marker.departs`), or where its offset from the place the linkage puts it
        (``expected``; a knee's from B, F and the link lengths: a camera askew to the robot's
        plane makes it a few pixels that change as the robot opens) jumps from the last one by
        more than :data:`LINKAGE_JUMP_RADII` and :data:`LINKAGE_JUMP_SPEED` of its motion per
        frame: a gap, which the linkage bridges until it shows whole again. Across a gap the
        offset may have drifted by :data:`LINKAGE_DRIFT_PX` a frame."""
        for k in joints:
            if k not in found:
                continue
            c, p = found[k], expected[k]
            offset = (i, c.x - p[0], c.y - p[1])
            last = self.linkage_offsets[k]
            jump = 0.0 if last is None else \
                math.hypot(offset[1] - last[1], offset[2] - last[2])
            limit = max(LINKAGE_JUMP_RADII * self.markers[k].look.radius_px,
                        LINKAGE_JUMP_SPEED * math.hypot(*self.markers[k].vel)) + \
                (0.0 if last is None else LINKAGE_DRIFT_PX * max(i - last[0] - 1, 0))
            if jump > limit:
                del found[k]
                reasons[k] = "off the linkage"
            elif self.markers[k].departs(c, i):
                del found[k]
                reasons[k] = "partly hidden"
            else:
                self.linkage_offsets[k] = offset

    def _side_after_meeting(self, i: int) -> None:
        """Knees that pass each other: A is on the side its distance from the B→F axis,
        carried on at the rate of the last two frames before the knees met, has reached."""
        if len(self.a_offsets) < 2:
            return
        (i0, s0), (i1, s1) = self.a_offsets
        ahead = s1 + (s1 - s0) / (i1 - i0) * (i - i1)
        if ahead != 0.0:
            self.a_side = math.copysign(1.0, ahead)

    # -- gaps -------------------------------------------------------------------------------
    def _open_gap(self, m: _Marker, i: int, reason: str) -> None:
        if m.gap_start is None:
            m.gap_start, m.gap_reason = i, reason
        if reason == "outside" or i - m.gap_start >= self.max_gap:
            m.lost_at = m.gap_start
            self.lost[m.name] = m.gap_start
            why = "left the image" if reason == "outside" else f"not found ({m.gap_reason})"
            self.gaps.append((m.name, m.gap_start, None, f"lost: {why}"))

    def _close_gap(self, m: _Marker, i: int) -> None:
        if m.gap_start is not None:
            self.gaps.append((m.name, m.gap_start, i - 1, m.gap_reason))
            m.gap_start = None

    def reseed(self, i: int, points: dict[str, tuple[float, float]]) -> None:
        """Start afresh at frame ``i`` from the markers' positions given there (``--points``
        with ``--points-frame``): each marker is looked for at its point, a marker lost or in a
        gap comes back, and the knees' sides follow the points."""
        for m in self.markers:
            x, y = points[m.name]
            if m.lost_at is not None:
                self.gaps = [(n, a, i - 1 if b is None and n == m.name else b,
                              why.replace("lost: ", "") if b is None and n == m.name else why)
                             for n, a, b, why in self.gaps]
                self.lost.pop(m.name, None)
                m.lost_at, m.gap_start = None, None
            m.history.clear()
            m.last, m.vel = (float(x), float(y)), (0.0, 0.0)
        knees = _knees_from(points["B"], points["F"], self.l_ba, self.l_af) \
            if self.has_knees else None
        if knees is not None:
            left, right = knees
            a = points["A"]
            self.a_side = 1.0 if math.hypot(a[0] - left[0], a[1] - left[1]) <= math.hypot(
                a[0] - right[0], a[1] - right[1]) else -1.0
        self.a_offsets.clear()

    def finish(self, n: int) -> None:
        for m in self.markers:
            if m.gap_start is not None and m.lost_at is None:
                self.gaps.append((m.name, m.gap_start, n - 1, m.gap_reason + " (to the end)"))
