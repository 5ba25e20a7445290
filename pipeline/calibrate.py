"""Calibration: lens distortion from checkerboards, metric scale, gravity axis and ground.

Pixels become metres in the marker plane in three steps: the tracked points (not the images)
are undistorted with the camera file's intrinsics, if one is given; they are then scaled — by
the camera file's ``scale_m_per_px`` if it has one, otherwise by the robot's own link length L
between neighbouring joint markers over the static frames before release — and rotated so that
gravity points down — by the camera file's ``roll_deg`` if given, otherwise by the B–F axis in
the static frames (the robot stands upright on level ground), otherwise image vertical. The
origin is the foot's resting position: the ground.

Camera file (TOML, written by ``analyse calibrate``)::

    image_width_px = 640
    image_height_px = 480
    camera_matrix = [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]
    distortion = [k1, k2, p1, p2, k3]      # OpenCV's order
    lens = "pinhole"                       # or "fisheye": distortion is then cv2.fisheye's
    #                                        [k1, k2, k3, k4] (analyse calibrate --lens fisheye)
    rms_reprojection_px = 0.05
    boards_used = 12
    scale_m_per_px = 0.00222               # optional: marker-plane scale
    roll_deg = 3.0                         # optional: camera roll about its axis
"""

from __future__ import annotations

import math
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from . import columns as col
from .columns import A, B, D, F
from .capture import READOUTS, RollingShutter
from .errors import CalibrationError, check_argument, read_toml
from .frames.video import read_image
from .geometry import link_lengths
from .markers.centre import MARKER_FLOOR_PX
from .pinhole import undistort_points
from .robot import RobotSpec
from .summary import CalibrationInfo, ScaleChange

GRAVITY = ("standing", "flight")
"""Where gravity points (``--gravity``): the standing robot's (the camera file's roll, else its
B–F axis; the default) or the flight's (the CoM's fall, :func:`flight_gravity`)."""

__all__ = ["GRAVITY", "LENSES", "CameraCalibration", "calibrate_camera", "solve_lens",
           "load_camera", "PlaneCalibration",
           "calibrate_plane", "static_frame_count", "BoardResult"]

MIN_BOARDS = 5


@dataclass(frozen=True)
class CameraCalibration:
    """Intrinsics and distortion of a camera, optionally its marker-plane scale and roll, or
    the marker plane's pose (``plane_rvec``, ``plane_tvec``: a board lying in the plane, in the
    camera's frame, OpenCV's convention, metres), from a photo of that board."""

    width_px: int
    height_px: int
    matrix: np.ndarray = field(repr=False)
    distortion: np.ndarray = field(repr=False)
    rms_reprojection_px: float = math.nan
    boards_used: int = 0
    scale_m_per_px: float | None = None
    roll_deg: float | None = None
    source: str = "<memory>"
    plane_rvec: np.ndarray | None = field(default=None, repr=False)
    plane_tvec: np.ndarray | None = field(default=None, repr=False)
    rolling_shutter: RollingShutter | None = None
    """The camera's rolling shutter (``rolling_shutter_ms`` and ``readout`` in the file)."""
    lens: str = "pinhole"
    """:data:`LENSES`: OpenCV's pinhole model, or its fisheye model (``cv2.fisheye``, whose
    ``distortion`` is k1–k4)."""

    def undistort(self, uv_px: np.ndarray) -> np.ndarray:
        """Recorded pixels ``(..., 2)`` to ideal pixels (same camera matrix)."""
        return undistort_points(uv_px, self.matrix, self.distortion, lens=self.lens)

    @property
    def has_plane(self) -> bool:
        return self.plane_rvec is not None

    def to_plane(self, uv_px: np.ndarray) -> np.ndarray:
        """Recorded pixels ``(..., 2)`` to the marker plane (m, in the plane board's frame:
        x along its rows, y along its columns, i.e. image-like, y down), each pixel's ray
        through the lens met with the plane."""
        uv = np.asarray(uv_px, float)
        ideal = self.undistort(uv)
        K = self.matrix
        rays = np.stack([(ideal[..., 0] - K[0, 2]) / K[0, 0],
                         (ideal[..., 1] - K[1, 2]) / K[1, 1], np.ones(ideal.shape[:-1])],
                        axis=-1)
        R, _ = cv2.Rodrigues(np.asarray(self.plane_rvec, float))
        t = np.asarray(self.plane_tvec, float)
        n = R[:, 2]
        s = (n @ t) / (rays @ n)
        points = rays * s[..., None] - t
        return np.stack([points @ R[:, 0], points @ R[:, 1]], axis=-1)

    def to_toml(self) -> str:
        m = self.matrix
        lines = [
            "# camera calibration written by analyse calibrate",
            f"image_width_px = {self.width_px}",
            f"image_height_px = {self.height_px}",
            "camera_matrix = [" + ", ".join(
                "[" + ", ".join(f"{v!r}" for v in map(float, row)) + "]" for row in m) + "]",
            "distortion = [" + ", ".join(f"{float(v)!r}" for v in self.distortion) + "]",
            f"rms_reprojection_px = {float(self.rms_reprojection_px)!r}",
            f"boards_used = {self.boards_used}",
        ]
        if self.lens != "pinhole":
            lines.insert(5, f'lens = "{self.lens}"')
        if self.scale_m_per_px is not None:
            lines.append(f"scale_m_per_px = {float(self.scale_m_per_px)!r}")
        if self.roll_deg is not None:
            lines.append(f"roll_deg = {float(self.roll_deg)!r}")
        if self.rolling_shutter is not None:
            lines += ["# the rolling shutter: the rows' readout time and order",
                      f"rolling_shutter_ms = {self.rolling_shutter.readout_s * 1e3!r}",
                      f'readout = "{self.rolling_shutter.direction}"']
        if self.has_plane:
            lines += ["# the marker plane: a board lying in it, seen from the camera "
                      "(OpenCV rvec, tvec in m)",
                      "plane_rotation = [" + ", ".join(f"{float(v)!r}" for v in
                                                       np.ravel(self.plane_rvec)) + "]",
                      "plane_translation_m = [" + ", ".join(f"{float(v)!r}" for v in
                                                            np.ravel(self.plane_tvec)) + "]"]
        return "\n".join(lines) + "\n"


LENSES = ("pinhole", "fisheye")
"""Lens models (``--lens``, a camera file's ``lens``): OpenCV's pinhole camera with radial (and
tangential) distortion, and its fisheye model (``cv2.fisheye``: the ray's angle θ from the axis
recorded at ``θ(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸)``, for lenses of 100–180°)."""

FOCAL_RANGE = (0.1, 100.0)
"""Plausible focal lengths, in image widths (a fisheye to a long telephoto)."""
RADIAL_RANGE = (0.2, 5.0)
"""Plausible radial distortion over the image: the factor by which a point's distance from the
principal point changes."""


def _implausible(matrix: np.ndarray, dist: np.ndarray, w: int, h: int,
                 lens: str = "pinhole") -> str:
    """What makes a camera matrix and distortion implausible for a ``w`` × ``h`` image, or ''.

    The focal lengths lie within :data:`FOCAL_RANGE` image widths and within a factor of 2 of
    each other, the principal point in the image; over the image (to its corners) the radial
    distortion keeps the distance from the principal point growing with the radius and
    changes it by a factor within :data:`RADIAL_RANGE`.
    """
    fx, fy, cx, cy = matrix[0, 0], matrix[1, 1], matrix[0, 2], matrix[1, 2]
    lo, hi = FOCAL_RANGE
    if not (lo * w <= fx <= hi * w and lo * w <= fy <= hi * w and 0.5 <= fx / fy <= 2.0):
        return (f"focal lengths {fx:g}, {fy:g} px are implausible for an image {w} px wide "
                f"({lo:g}–{hi:g} widths, aspect within 2)")
    if not (0.0 <= cx <= w and 0.0 <= cy <= h):
        return f"principal point ({cx:g}, {cy:g}) lies outside the {w}x{h} image"
    corners = np.array([[0.0, 0.0], [w, 0.0], [0.0, h], [w, h]])
    if lens == "fisheye":
        return _implausible_fisheye(dist, float(np.max(np.hypot(
            (corners[:, 0] - cx) / fx, (corners[:, 1] - cy) / fy))))
    k = np.zeros(14)
    k[:dist.size] = dist
    r_max = float(np.max(np.hypot((corners[:, 0] - cx) / fx, (corners[:, 1] - cy) / fy)))
    r2 = np.linspace(0.0, r_max, 200) ** 2
    factor = ((1 + k[0] * r2 + k[1] * r2 ** 2 + k[4] * r2 ** 3)
              / (1 + k[5] * r2 + k[6] * r2 ** 2 + k[7] * r2 ** 3))
    radius = np.sqrt(r2) * factor
    if not (np.all(np.isfinite(factor)) and np.all(np.diff(radius) > 0)
            and RADIAL_RANGE[0] <= factor.min() and factor.max() <= RADIAL_RANGE[1]):
        return (f"the distortion {', '.join(f'{v:g}' for v in dist[:5])} folds or stretches "
                "the image beyond any lens (radial factor "
                f"{np.nanmin(factor):.3g}–{np.nanmax(factor):.3g} to the corners)")
    return ""


def _implausible_fisheye(dist: np.ndarray, reach: float) -> str:
    """What makes a fisheye's k1–k4 implausible, or '': the recorded angle θ_d must grow with
    the ray's angle θ until it reaches the image's corners (``reach``, normalised) at a ray
    within 100° of the axis (a lens of up to 200°)."""
    th = np.linspace(0.0, math.radians(100.0), 2001)
    t2 = th * th
    theta_d = th * (1 + t2 * (dist[0] + t2 * (dist[1] + t2 * (dist[2] + t2 * dist[3]))))
    rising = np.diff(theta_d) > 0
    far = int(np.argmax(theta_d >= reach)) if (theta_d >= reach).any() else len(th)
    if far == len(th) or not rising[:max(far, 1)].all():
        return (f"the fisheye distortion {', '.join(f'{v:g}' for v in dist)} folds the image "
                "or does not reach its corners within 100° of the axis")
    return ""


def load_camera(path: str | Path) -> CameraCalibration:
    """Read and check a camera TOML file."""
    check_argument("load_camera", "path", path, "path", optional=False)
    path = Path(path)
    data = read_toml(path, "camera file", CalibrationError)
    known = {"image_width_px", "image_height_px", "camera_matrix", "distortion",
             "rms_reprojection_px", "boards_used", "scale_m_per_px", "roll_deg",
             "plane_rotation", "plane_translation_m", "rolling_shutter_ms", "readout", "lens"}
    for key in data:
        if key not in known:
            raise CalibrationError(f"camera file {path}: {key} is not a known key")
    for key in ("image_width_px", "image_height_px", "camera_matrix"):
        if key not in data:
            raise CalibrationError(f"camera file {path}: {key} is missing")
    try:
        w, h = int(data["image_width_px"]), int(data["image_height_px"])
        matrix = np.asarray(data["camera_matrix"], dtype=float)
        dist = np.asarray(data.get("distortion", [0.0] * 5), dtype=float).ravel()
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"camera file {path}: bad value ({exc})") from None
    if w <= 0 or h <= 0:
        raise CalibrationError(f"camera file {path}: image size must be positive")
    if matrix.shape != (3, 3) or not np.isfinite(matrix).all() or matrix[0, 0] <= 0 \
            or matrix[1, 1] <= 0:
        raise CalibrationError(f"camera file {path}: camera_matrix must be a 3x3 matrix with "
                               "positive focal lengths")
    lens = data.get("lens", "pinhole")
    if lens not in LENSES:
        raise CalibrationError(f"camera file {path}: lens must be {' or '.join(LENSES)}, not "
                               f"{lens!r}")
    if lens == "fisheye" and (dist.size != 4 or not np.isfinite(dist).all()):
        raise CalibrationError(f"camera file {path}: a fisheye's distortion is four finite "
                               "coefficients, k1-k4")
    if dist.size not in (4, 5, 8, 12, 14) or not np.isfinite(dist).all():
        raise CalibrationError(f"camera file {path}: distortion must have 4, 5, 8, 12 or 14 "
                               "finite coefficients")
    problem = _implausible(matrix, dist, w, h, lens)
    if problem:
        raise CalibrationError(f"camera file {path}: {problem}: not a calibration of a real "
                               "camera (recalibrate with analyse calibrate)")
    scale = data.get("scale_m_per_px")
    if scale is not None and not (isinstance(scale, (int, float)) and scale > 0):
        raise CalibrationError(f"camera file {path}: scale_m_per_px must be > 0")
    roll = data.get("roll_deg")
    if roll is not None and not isinstance(roll, (int, float)):
        raise CalibrationError(f"camera file {path}: roll_deg must be a number")
    pose = [data.get("plane_rotation"), data.get("plane_translation_m")]
    if (pose[0] is None) != (pose[1] is None):
        raise CalibrationError(f"camera file {path}: plane_rotation and plane_translation_m "
                               "come together")
    if pose[0] is not None:
        try:
            pose = [np.asarray(v, dtype=float).ravel() for v in pose]
        except (TypeError, ValueError):
            pose = [np.zeros(0), np.zeros(0)]
        if any(v.shape != (3,) or not np.isfinite(v).all() for v in pose) or pose[1][2] <= 0:
            raise CalibrationError(f"camera file {path}: plane_rotation and "
                                   "plane_translation_m must be three numbers each (the plane "
                                   "in front of the camera)")
        if scale is not None:
            raise CalibrationError(f"camera file {path}: scale_m_per_px and the plane's pose "
                                   "both give the scale; keep one")
    return CameraCalibration(w, h, matrix, dist, float(data.get("rms_reprojection_px", math.nan)),
                             int(data.get("boards_used", 0)),
                             None if scale is None else float(scale),
                             None if roll is None else float(roll), str(path), pose[0],
                             pose[1], _rolling_shutter(data, path), lens)


def _rolling_shutter(data: dict, path: Path) -> RollingShutter | None:
    """A camera file's rolling shutter: ``rolling_shutter_ms`` (the rows' readout time) and
    ``readout`` (``top-down``, the default, or ``bottom-up``)."""
    ms, readout = data.get("rolling_shutter_ms"), data.get("readout")
    if ms is None:
        if readout is not None:
            raise CalibrationError(f"camera file {path}: readout needs rolling_shutter_ms")
        return None
    if isinstance(ms, bool) or not isinstance(ms, (int, float)) or not 0 <= ms < 1e3:
        raise CalibrationError(f"camera file {path}: rolling_shutter_ms must be the rows' "
                               f"readout time in milliseconds, from 0 to below 1000, not {ms!r}")
    if readout is not None and readout not in READOUTS:
        raise CalibrationError(f"camera file {path}: readout must be {' or '.join(READOUTS)}, "
                               f"not {readout!r}")
    return RollingShutter(float(ms) * 1e-3, readout or READOUTS[0])


# ------------------------------------------------------------------------------------------
# checkerboards
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BoardResult:
    """One calibration photo: whether the target was found, its points (px) and, once
    calibrated, the view's RMS reprojection error (px)."""

    path: Path
    found: bool
    corners: np.ndarray | None = None
    rms_px: float = math.nan
    dropped: bool = False           # left out by ``drop_worst``


CORNER_WINDOW = 0.25
"""Each checkerboard corner is refined (``cv2.cornerSubPix``) in a window whose half-size is
this fraction of the distance to its nearest neighbouring corner: it holds the corner's own
four edges and, however foreshortened the board, none of the neighbouring corners. On
OpenCV's real photos of boards at a slant, 0.15–0.35 give the same calibration (RMS 0.18–0.20
px) and 0.4 already reaches the neighbours (RMS 0.39, 0.45: 1.6 px); on rendered boards,
blurred and JPEG-compressed, larger windows are better by at most 0.015 px
(``benchmarks/accuracy.py --only windows``)."""
OUTLIER_VIEW = 3.0
"""A view whose RMS reprojection error exceeds this many times the median view's is named."""


def corner_spacing(corners: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    """Each corner's distance (px) to its nearest neighbour along the board's rows and
    columns."""
    cols, rows = pattern
    g = np.asarray(corners, float).reshape(rows, cols, 2)
    d = np.full((rows, cols), np.inf)
    along = np.linalg.norm(np.diff(g, axis=1), axis=2)
    across = np.linalg.norm(np.diff(g, axis=0), axis=2)
    d[:, :-1] = np.minimum(d[:, :-1], along)
    d[:, 1:] = np.minimum(d[:, 1:], along)
    d[:-1, :] = np.minimum(d[:-1, :], across)
    d[1:, :] = np.minimum(d[1:, :], across)
    return d.ravel()


BOARD_KINDS = ("checkerboard", "circles", "acircles")
"""Calibration targets: a checkerboard (inner corners), a symmetric and an asymmetric circle
grid (circle centres, OpenCV's ``findCirclesGrid``)."""


def board_points(kind: str, pattern: tuple[int, int], spacing_m: float) -> np.ndarray:
    """The target's points in its own frame (m), in the order OpenCV finds them: a
    checkerboard's inner corners and a symmetric grid's centres ``spacing_m`` apart; an
    asymmetric grid's centres at ``((2j + i mod 2) s/2, i s/2)`` for row i, column j (its
    rows ``spacing_m / 2`` apart, every other one shifted by that: ``spacing_m`` is the
    distance between neighbouring centres in a row)."""
    cols, rows = pattern
    if kind == "acircles":
        ii, jj = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        xy = np.stack([(2 * jj + ii % 2).ravel(), ii.ravel()], axis=1) * (spacing_m / 2)
    else:
        gx, gy = np.meshgrid(np.arange(cols), np.arange(rows))
        xy = np.stack([gx.ravel(), gy.ravel()], axis=1) * spacing_m
    return np.concatenate([xy, np.zeros((len(xy), 1))], axis=1).astype(np.float32)


def find_circle_grid(path: Path, pattern: tuple[int, int], asymmetric: bool
                     ) -> tuple[BoardResult, tuple[int, int]]:
    """The centres of a circle grid's circles (dark on light, or light on dark)."""
    img = read_image(path, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise CalibrationError(f"circle grid {path}: not a readable image")
    flags = cv2.CALIB_CB_ASYMMETRIC_GRID if asymmetric else cv2.CALIB_CB_SYMMETRIC_GRID
    for view in (img, 255 - img):                 # OpenCV's blob finder wants dark circles
        found, centres = cv2.findCirclesGrid(view, pattern, flags=flags)
        if found:
            return BoardResult(path, True, centres.reshape(-1, 2)), img.shape[::-1]
    return BoardResult(path, False), img.shape[::-1]


def find_board(path: Path, pattern: tuple[int, int]) -> tuple[BoardResult, tuple[int, int]]:
    img = read_image(path, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise CalibrationError(f"checkerboard {path}: not a readable image")
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(img, pattern, flags=flags)
    if not found:
        return BoardResult(path, False), img.shape[::-1]
    corners = np.asarray(corners, np.float32).reshape(-1, 2)     # (N, 2) or (N, 1, 2)
    half = np.maximum(np.rint(CORNER_WINDOW * corner_spacing(corners, pattern)), 2).astype(int)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-5)
    refined = corners.copy()
    for w in np.unique(half):                   # the corners of one window size together
        sel = half == w
        refined[sel] = cv2.cornerSubPix(img, corners[sel].reshape(-1, 1, 2).copy(),
                                        (int(w), int(w)), (-1, -1), crit).reshape(-1, 2)
    return BoardResult(path, True, refined), img.shape[::-1]


def calibrate_camera(images: Sequence[str | Path], *, pattern: tuple[int, int],
                     square_m: float, full_distortion: bool = False,
                     kind: str = "checkerboard", drop_worst: int = 0,
                     lens: str = "pinhole") -> tuple[CameraCalibration, list[BoardResult]]:
    """Intrinsics and distortion from photos of a calibration target (OpenCV).

    ``kind`` is one of :data:`BOARD_KINDS`; ``pattern`` counts a checkerboard's inner corners
    or a grid's circles (columns, rows); ``square_m`` is the square size or the circles'
    spacing (:func:`board_points`). The radial model (k1, k2) is fitted by default;
    ``full_distortion`` adds the tangential terms and k3. Each view's RMS reprojection error
    is in its :class:`BoardResult`; ``drop_worst`` leaves out that many of the worst views and
    calibrates again (their results keep their error, ``found`` stays true). ``lens`` is one of
    :data:`LENSES`: a fisheye is fitted with ``cv2.fisheye.calibrate`` (k1–k4, no skew).
    Raises :class:`CalibrationError` if fewer than five targets are usable or image sizes
    differ.
    """
    if lens not in LENSES:
        raise CalibrationError(f"unknown lens {lens!r} (one of {', '.join(LENSES)})")
    if lens == "fisheye" and full_distortion:
        raise CalibrationError("a fisheye lens always has its four coefficients k1-k4: leave "
                               "out full distortion")
    if kind not in BOARD_KINDS:
        raise CalibrationError(f"unknown calibration target {kind!r} (one of "
                               f"{', '.join(BOARD_KINDS)})")
    if square_m <= 0:
        raise CalibrationError(f"square size must be > 0, got {square_m}")
    target = "checkerboard" if kind == "checkerboard" else "circle grid"
    results, size = [], None
    for p in map(Path, images):
        if not p.exists():
            raise CalibrationError(f"{target} {p}: file not found")
        res, shape = find_board(p, pattern) if kind == "checkerboard" else \
            find_circle_grid(p, pattern, asymmetric=kind == "acircles")
        if size is None:
            size = shape
        elif shape != size:
            raise CalibrationError(f"{target} {p}: size {shape[0]}x{shape[1]} differs "
                                   f"from {size[0]}x{size[1]}")
        results.append(res)
    used = [r for r in results if r.found]
    if len(used) < MIN_BOARDS:
        missing = ", ".join(r.path.name for r in results if not r.found) or "none"
        what = {"checkerboard": "checkerboard", "circles": "symmetric circle grid",
                "acircles": "asymmetric circle grid"}[kind]
        raise CalibrationError(f"only {len(used)} of {len(results)} images show a "
                               f"{pattern[0]}x{pattern[1]} {what} (need {MIN_BOARDS}); "
                               f"not found in: {missing}")
    obj = board_points(kind, pattern, square_m)

    def solve(views):
        rms, K, dist, rvecs, tvecs = solve_lens(obj, [r.corners for r in views], size,
                                                lens=lens, full_distortion=full_distortion)
        errors = {}
        for r, rv, tv in zip(views, rvecs, tvecs):
            proj = _project(obj, rv, tv, K, dist, lens)
            errors[r.path] = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - r.corners)
                                                          ** 2, axis=1))))
        return float(rms), K, dist, errors

    rms, K, dist, errors = solve(used)
    if drop_worst:
        if len(used) - drop_worst < MIN_BOARDS:
            raise CalibrationError(f"--drop-worst {drop_worst} would leave "
                                   f"{len(used) - drop_worst} of {len(used)} targets (need "
                                   f"{MIN_BOARDS})")
        keep = sorted(used, key=lambda r: errors[r.path])[:len(used) - drop_worst]
        rms, K, dist, kept = solve(keep)
        errors.update(kept)
        used = keep
    problem = _implausible(K, dist.ravel(), *size, lens)
    if problem:
        raise CalibrationError(f"calibration from {len(used)} {target} images: {problem} "
                               "(targets too few, too alike or too small in the view)")
    kept = {r.path for r in used}
    results = [dataclasses.replace(r, rms_px=errors.get(r.path, math.nan),
                                   dropped=r.found and r.path not in kept) for r in results]
    return (CameraCalibration(size[0], size[1], K, dist.ravel(), rms, len(used), lens=lens),
            results)


def _project(obj: np.ndarray, rvec, tvec, K: np.ndarray, dist: np.ndarray, lens: str
             ) -> np.ndarray:
    """Board points ``(N, 3)`` seen in a pose, in recorded pixels ``(N, 2)``."""
    if lens == "fisheye":
        proj, _ = cv2.fisheye.projectPoints(obj.reshape(-1, 1, 3).astype(np.float64),
                                            np.asarray(rvec, float), np.asarray(tvec, float),
                                            K, dist)
    else:
        proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    return proj.reshape(-1, 2)


def solve_lens(obj: np.ndarray, corners: Sequence[np.ndarray], size: tuple[int, int], *,
               lens: str = "pinhole", full_distortion: bool = False):
    """The lens from a target's points ``obj`` ``(N, 3)`` (m) found at ``corners`` (one
    ``(N, 2)`` array of pixels per view) in images of ``size``: RMS reprojection error (px),
    camera matrix, distortion (a pinhole's k1, k2, or with ``full_distortion`` k1, k2, p1, p2,
    k3; a fisheye's k1–k4, no skew), and each view's pose (rvecs, tvecs)."""
    if lens != "fisheye":
        flags = 0 if full_distortion else (cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3)
        return cv2.calibrateCamera([obj.astype(np.float32)] * len(corners),
                                   [np.asarray(c, np.float32) for c in corners], size, None,
                                   None, flags=flags)
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    try:
        return cv2.fisheye.calibrate(
            [obj.reshape(-1, 1, 3).astype(np.float64)] * len(corners),
            [np.asarray(c, np.float64).reshape(-1, 1, 2) for c in corners], size, None, None,
            flags=flags, criteria=crit)
    except cv2.error as exc:
        reason = str(exc).strip().splitlines()[-1] if str(exc).strip() else "no solution"
        raise CalibrationError(f"fisheye calibration from {len(corners)} images failed "
                               f"({reason}); use more, and more varied, views") from None


def outlier_views(results: Sequence[BoardResult]) -> list[BoardResult]:
    """The views whose RMS reprojection error exceeds :data:`OUTLIER_VIEW` times the median
    view's, worst first."""
    rms = [r.rms_px for r in results if math.isfinite(r.rms_px)]
    if len(rms) < 3:
        return []
    limit = OUTLIER_VIEW * float(np.median(rms))
    return sorted((r for r in results if math.isfinite(r.rms_px) and r.rms_px > limit),
                  key=lambda r: -r.rms_px)


def plane_pose(camera: CameraCalibration, image: str | Path, *, kind: str,
               pattern: tuple[int, int], square_m: float) -> CameraCalibration:
    """``camera`` with the marker plane's pose, from one photo of the target lying flat in
    the robot's plane of motion (``cv2.solvePnP`` from its points and the lens calibration)."""
    image = Path(image)
    if not image.exists():
        raise CalibrationError(f"plane image {image}: file not found")
    res, size = find_board(image, pattern) if kind == "checkerboard" else \
        find_circle_grid(image, pattern, asymmetric=kind == "acircles")
    if size != (camera.width_px, camera.height_px):
        raise CalibrationError(f"plane image {image}: size {size[0]}x{size[1]} differs from "
                               f"the calibration's {camera.width_px}x{camera.height_px}")
    if not res.found:
        raise CalibrationError(f"plane image {image}: no {pattern[0]}x{pattern[1]} "
                               f"{'checkerboard' if kind == 'checkerboard' else 'circle grid'} "
                               "found")
    obj = board_points(kind, pattern, square_m)
    if camera.lens == "fisheye":      # solved on the rays: the fisheye's points undistorted
        rays = cv2.fisheye.undistortPoints(res.corners.reshape(-1, 1, 2).astype(np.float64),
                                           camera.matrix, camera.distortion)
        ok, rvec, tvec = cv2.solvePnP(obj, rays.reshape(-1, 2), np.eye(3), None,
                                      flags=cv2.SOLVEPNP_ITERATIVE)
    else:
        ok, rvec, tvec = cv2.solvePnP(obj, res.corners.astype(np.float64), camera.matrix,
                                      camera.distortion, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok or tvec[2, 0] <= 0:
        raise CalibrationError(f"plane image {image}: the target's pose cannot be solved")
    R, _ = cv2.Rodrigues(rvec)
    if R[2, 2] < 0:      # the target's z towards the camera: turn its y so that x, y run as
        R = R @ np.diag([1.0, -1.0, -1.0])      # the image's do (not mirrored)
    return dataclasses.replace(camera, plane_rvec=cv2.Rodrigues(R)[0].ravel(),
                               plane_tvec=tvec.ravel(), scale_m_per_px=None)


# ------------------------------------------------------------------------------------------
# the marker plane
# ------------------------------------------------------------------------------------------
STILL_PX = 0.3
"""A marker has moved once it is at least this far from where it stood (and 8 times its
frame-to-frame jitter)."""


def static_frame_count(positions: np.ndarray, *, noise_px: float | None = None,
                       min_frames: int = 3, still_px: float = STILL_PX,
                       joints: tuple[str, ...] = col.JOINTS) -> int:
    """Number of frames at the start in which no marker has moved (the hold before release).

    A marker has moved once it is more than ``max(still_px, 8 × jitter)`` from its median
    over the first frames, where the jitter is the frame-to-frame RMS over those frames
    (``still_px`` in the positions' unit: :data:`STILL_PX` image pixels).
    """
    pos = np.asarray(positions, float)
    n = pos.shape[0]
    head = pos[: max(min_frames, min(10, n))]
    missing = [joints[k] for k in range(pos.shape[1])
               if not np.isfinite(head[:, k]).all(axis=-1).any()]
    if missing:
        raise CalibrationError(f"marker {missing[0]} is not tracked in the first frames (at the "
                               "image edge, or hidden)")
    if noise_px is None:
        d = np.diff(head, axis=0)
        noise_px = float(np.sqrt(np.nanmean(d**2) / 2.0)) if len(d) else 0.0
    ref = np.nanmedian(head, axis=0)
    limit = max(still_px, 8.0 * noise_px)
    dev = np.linalg.norm(pos - ref, axis=-1)               # (n, 4)
    moved = np.nanmax(np.where(np.isfinite(dev), dev, 0.0), axis=1) > limit
    if not moved.any():
        return n
    first = int(np.argmax(moved))
    return max(first, 1)


@dataclass(frozen=True)
class PlaneCalibration:
    """Pixel → world mapping in the marker plane, with where each part came from."""

    scale_m_per_px: float
    roll_rad: float
    origin_px: np.ndarray            # ideal (undistorted) pixel of the world origin
    camera: CameraCalibration | None
    scale_source: str                # "camera file" | "link length" | "plane photo"
    roll_source: str                 # "camera file" | "B-F axis" | "image vertical" | "flight"
    link_length_px: float = math.nan
    link_spread: float = math.nan    # relative sd of the link lengths (static frames)
    axis_check_deg: float = math.nan  # B–F axis against the normal of the A–D line
    static_frames: int = 0
    scale_sd_rel: float = 0.0        # relative sd of the scale (0 when taken as given)
    metres_per_px: float = math.nan  # one image pixel at the robot, in the plane (m)
    roll_sd_rad: float = 0.0         # the roll's sd where it was measured (the flight's)

    def to_world(self, uv_px: np.ndarray) -> np.ndarray:
        """Recorded pixels ``(..., 2)`` to world metres (x right, y up, origin at the foot)."""
        d = (ideal_points(np.asarray(uv_px, float), self.camera) - self.origin_px) \
            * self.scale_m_per_px
        c, s = math.cos(self.roll_rad), math.sin(self.roll_rad)
        # undo the roll: image up rotated by roll is world up
        x = c * d[..., 0] - s * d[..., 1]
        y = -(s * d[..., 0] + c * d[..., 1])
        return np.stack([x, y], axis=-1)

    def info(self, *, centre_floor_m: float, scale_change: ScaleChange) -> CalibrationInfo:
        """``summary.json``'s ``calibration``, with the centres' systematic error and the
        scale's change over the clip."""
        return CalibrationInfo(
            scale_m_per_px=self.scale_m_per_px, scale_source=self.scale_source,
            roll_deg=math.degrees(self.roll_rad), roll_source=self.roll_source,
            roll_sd_deg=math.degrees(self.roll_sd_rad),
            origin_px=[float(v) for v in self.origin_px], link_length_px=self.link_length_px,
            link_spread=self.link_spread, axis_check_deg=self.axis_check_deg,
            static_frames=self.static_frames, scale_sd_rel=self.scale_sd_rel,
            metres_per_px=self.metres_per_px,
            camera_file=None if self.camera is None else self.camera.source,
            centre_floor_m=centre_floor_m, scale_change=scale_change)


def ideal_points(uv_px: np.ndarray, camera: CameraCalibration | None) -> np.ndarray:
    """Recorded pixels to the image-like frame the plane's scale and roll apply to: the ideal
    (undistorted) pixels, or, with the plane's pose, metres in the plane (ray–plane
    intersection: exact for a camera not square to the plane)."""
    if camera is None:
        return uv_px
    return camera.to_plane(uv_px) if camera.has_plane else camera.undistort(uv_px)


def _check_image_size(camera: CameraCalibration | None,
                      image_size: tuple[int, int] | None) -> None:
    """A camera file made for another image size is an error naming it."""
    if camera is not None and image_size is not None and \
            (camera.width_px, camera.height_px) != tuple(image_size):
        raise CalibrationError(f"camera file {camera.source}: made for "
                               f"{camera.width_px}x{camera.height_px} images, not "
                               f"{image_size[0]}x{image_size[1]}")


def calibrate_plane(positions: np.ndarray, spec: RobotSpec, *,
                    camera: CameraCalibration | None = None,
                    image_size: tuple[int, int] | None = None,
                    static_frames: int | None = None,
                    use_axis: bool = True, pixel_size: float = 1.0,
                    centre_floor: float = MARKER_FLOOR_PX) -> PlaneCalibration:
    """Scale, gravity axis and ground from the tracked markers of the static frames.

    Parameters
    ----------
    positions
        ``(n_frames, 4, 2)`` recorded pixel positions of B, A, D, F (NaN in gaps).
    spec
        The robot: its link length L is the scale reference.
    camera
        Optional camera file; it must be for this image size.
    image_size
        ``(width, height)`` of the video, checked against the camera file.
    static_frames
        Frames before release (default: :func:`static_frame_count`).
    use_axis
        Take the gravity axis from the B–F axis when the camera file gives no roll.
    pixel_size, centre_floor
        One image pixel, and a centre's systematic error, in the positions' unit
        (:class:`~pipeline.tracking.Tracks`).
    """
    pos = np.asarray(positions, float)
    _check_image_size(camera, image_size)
    if static_frames is None:
        n_static = static_frame_count(pos, still_px=STILL_PX * pixel_size)
    else:
        n_static = int(static_frames)
    if n_static < 1:
        raise CalibrationError("no static frames before the release")
    ideal = ideal_points(pos[:n_static], camera)
    ref = np.nanmedian(ideal, axis=0)                             # (4, 2)
    if not np.isfinite(ref).all():
        raise CalibrationError("a joint marker is missing in the static frames")
    pixels = camera.undistort(pos[:n_static]) if camera is not None else pos[:n_static]
    link_px = float(np.nanmean(link_lengths(pixels)))
    per_link = np.nanmean(link_lengths(ideal), axis=0)            # (4,)
    spread = float(per_link.std() / per_link.mean())
    local = None                                                  # m per image pixel
    if camera is not None and camera.has_plane:       # plane metres already
        scale, scale_src, scale_sd = 1.0, "plane photo", 0.0
        local = float(per_link.mean()) / link_px
    elif camera is not None and camera.scale_m_per_px is not None:
        scale, scale_src, scale_sd = camera.scale_m_per_px, "camera file", 0.0
    else:
        scale, scale_src = spec.segment_length_m / link_px, "link length"
        # the four links disagree by `spread`; each centre has a systematic floor, so a link
        # length one of √2 times that
        scale_sd = math.hypot(spread / 2.0, math.sqrt(2.0) * centre_floor / link_px)
    up = ref[B] - ref[F]                      # image vector from the foot to the body
    axis_roll = math.atan2(-up[0], -up[1])    # anticlockwise angle of world up in the image
    knees = ref[D] - ref[A]
    knee_roll = math.atan2(-knees[1], knees[0])
    check = math.degrees((axis_roll - knee_roll + math.pi) % (2 * math.pi) - math.pi)
    if camera is not None and camera.roll_deg is not None:
        roll, roll_src = math.radians(camera.roll_deg), "camera file"
    elif use_axis:
        roll, roll_src = axis_roll, "B-F axis"
    else:
        roll, roll_src = 0.0, "image vertical"
    return PlaneCalibration(scale, roll, ref[F].copy(), camera, scale_src, roll_src, link_px,
                            spread, check, n_static, scale_sd, local or scale)


def _scale_reference(spec) -> tuple[tuple[int, int] | None, float | None, str, str]:
    """What a robot other than the rhombus is scaled by without a camera file: the markers
    (indices) whose distance apart standing is known, that distance (m; ``None``: the spec
    gives none), the source's name, and the error where it gives none."""
    names = spec.joints
    if spec.kind == "baton":                     # a rigid rod
        return (0, 1), spec.rod_length_m, "rod length", ""
    if spec.kind == "prismatic":                 # the latch's length
        return (0, 1), spec.charged_length_m, "charged length", (
            f"the {spec.kind} robot's B-F distance changes as it pushes, so it cannot set the "
            "scale by itself: give a camera file with scale_m_per_px (or a plane photo's pose: "
            "--camera), or the charged length the clip starts latched at "
            "(spring.charged_length_m in the spec)")
    rigid = next((link for link in spec.links if link.length_m is not None), None)
    return (None if rigid is None else tuple(names.index(n) for n in rigid.between),
            None if rigid is None else rigid.length_m, "link length",
            "a marker set has no length to set the scale by: give a camera file with "
            "scale_m_per_px (or a plane photo's pose: --camera), or a rigid link's length_m "
            "in the spec's [[links]]")


def calibrate_markers(positions: np.ndarray, spec, *, camera: CameraCalibration | None = None,
                      image_size: tuple[int, int] | None = None, pixel_size: float = 1.0,
                      centre_floor: float = MARKER_FLOOR_PX) -> PlaneCalibration:
    """Scale, gravity axis and ground of a robot other than the rhombus (a prismatic hopper,
    a baton, a marker set) from the static frames ``positions`` ``(n, J, 2)`` (recorded
    pixels).

    The scale is the camera file's (its plane's pose, or ``scale_m_per_px``), else a known
    distance between two markers standing (:func:`_scale_reference`) over the pixels they
    stand apart, whose sd is two centres' systematic error over it: a baton's rigid rod, a
    hopper's charged length (``spring.charged_length_m``: the clip starts latched at it; its
    B–F distance changes as it pushes, so it is no scale by itself), a marker set's rigid
    link. Neither is a :class:`CalibrationError` naming both ways. The roll is the camera
    file's, else a hopper's standing B–F axis, else the image's vertical (a baton's rod lies
    at an angle, a marker set has no axis). The origin is the ground markers' middle (F's)."""
    pos = np.asarray(positions, float)
    _check_image_size(camera, image_size)
    names = spec.joints
    n_static = static_frame_count(pos, still_px=STILL_PX * pixel_size, joints=names)
    ideal = ideal_points(pos[:n_static], camera)
    ref = np.nanmedian(ideal, axis=0)                             # (J, 2)
    if not np.isfinite(ref).all():
        raise CalibrationError("a marker is missing in the static frames")
    pixels = camera.undistort(pos[:n_static]) if camera is not None else pos[:n_static]
    pair, length_m, reference, missing = _scale_reference(spec)
    length_px = math.nan
    if pair is not None:
        i, j = pair
        length_px = float(np.nanmedian(np.linalg.norm(pixels[:, i] - pixels[:, j], axis=-1)))
    ground = [names.index(n) for n in spec.ground] if spec.kind == "markers" else [1]
    local = None
    if camera is not None and camera.has_plane:
        scale, source, scale_sd = 1.0, "plane photo", 0.0
        # one image pixel at the ground, met with the plane
        at = np.nanmedian(pos[:n_static, ground], axis=(0, 1))
        local = float(np.linalg.norm(np.diff(camera.to_plane(np.array([at, at + (1.0, 0.0)])),
                                             axis=0)))
    elif camera is not None and camera.scale_m_per_px is not None:
        scale, source, scale_sd = camera.scale_m_per_px, "camera file", 0.0
    elif length_m is not None:
        scale, source = length_m / length_px, reference
        scale_sd = math.sqrt(2.0) * centre_floor / length_px
    else:
        raise CalibrationError(f"robot spec {spec.source}: {missing}")
    if camera is not None and camera.roll_deg is not None:
        roll, roll_src = math.radians(camera.roll_deg), "camera file"
    elif spec.kind == "prismatic":                 # it stands on its B-F axis
        up = ref[0] - ref[1]
        roll, roll_src = math.atan2(-up[0], -up[1]), "B-F axis"
    else:
        roll, roll_src = 0.0, "image vertical"
    return PlaneCalibration(scale, roll, ref[ground].mean(axis=0), camera, source, roll_src,
                            length_px, 0.0, math.nan, n_static, scale_sd, local or scale)


def opencv_sample_corners(images: list[np.ndarray], half: int) -> list[np.ndarray]:
    """The corners as OpenCV's calibration sample refines them: ``findChessboardCorners``,
    then one ``half``-size ``cornerSubPix`` window for every corner, 30 iterations or 0.1 px
    (the recipe of ``left_intrinsics.yml``, with ``half`` 11)."""
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.1)
    found = [cv2.findChessboardCorners(img, (9, 6), flags=cv2.CALIB_CB_ADAPTIVE_THRESH
                                       | cv2.CALIB_CB_NORMALIZE_IMAGE)[1] for img in images]
    return [cv2.cornerSubPix(img, c.reshape(-1, 1, 2).copy(), (half, half), (-1, -1), crit)
            for img, c in zip(images, found)]


def recipe_without_moved_corners(images: list[np.ndarray]):
    """The published recipe (23 px windows) without the corners its window moves by more than
    0.5 px from where a 15 px window puts them: the per-view masks of those corners, each
    moved corner's shift (px) and ``cv2.calibrateCamera``'s RMS and camera matrix without
    them."""
    wide, narrow = opencv_sample_corners(images, 11), opencv_sample_corners(images, 7)
    shift = [np.linalg.norm((a - b).reshape(-1, 2), axis=1) for a, b in zip(wide, narrow)]
    moved = [d > 0.5 for d in shift]
    obj = board_points("checkerboard", (9, 6), 0.025)
    rms, K, *_ = cv2.calibrateCamera([obj[~m] for m in moved],
                                     [c[~m] for c, m in zip(wide, moved)], (640, 480),
                                     None, None, flags=cv2.CALIB_FIX_ASPECT_RATIO)
    return moved, np.concatenate([d[m] for d, m in zip(shift, moved)]), rms, K
