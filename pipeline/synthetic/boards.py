"""Calibration targets photographed through a known lens: checkerboards and circle grids
rendered exactly per pixel, with their corners' or centres' true positions."""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from ..output import staged_files
from ..pinhole import Camera

__all__ = ["CheckerboardSet", "render_checkerboards", "render_circle_grids"]


# ------------------------------------------------------------------------------------------
# checkerboards
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CheckerboardSet:
    paths: list[Path]
    object_points: np.ndarray          # (n_corners, 3) in metres, board frame
    image_points: list[np.ndarray]     # per image (n_corners, 2) recorded px (exact)
    pattern: tuple[int, int]
    square_m: float
    rvecs: list[np.ndarray] = field(default_factory=list)
    tvecs: list[np.ndarray] = field(default_factory=list)


def _board_poses(n: int, rng: np.random.Generator, camera: Camera, size_m: tuple[float, float]
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random board poses whose projections fill a good part of the image."""
    poses = []
    f = camera.focal_px
    w_m, h_m = size_m
    while len(poses) < n:
        # distance so the board spans 45–80 % of the image width (a fisheye's 30–60 %: its
        # boards reach into the corners)
        frac = rng.uniform(0.3, 0.6) if camera.fisheye is not None else rng.uniform(0.45, 0.8)
        z = f * w_m / (frac * camera.width_px)
        rx, ry = np.radians(rng.uniform(-35, 35, size=2))
        rz = np.radians(rng.uniform(-20, 20))
        R, _ = cv2.Rodrigues(np.array([rx, ry, rz]))
        # centre the board somewhere in the middle 60 % of the image (a fisheye's: 80 %, its
        # rim is where its lens bends most: 90 %)
        cx, cy = camera.principal
        lo, hi = (0.05, 0.95) if camera.fisheye is not None else (0.3, 0.7)
        u = rng.uniform(lo, hi) * camera.width_px
        v = rng.uniform(lo, hi) * camera.height_px
        if camera.fisheye is not None:
            u, v = camera.undistort(np.array([u, v]))
        centre = np.array([(u - cx) / f * z, (v - cy) / f * z, z])
        t = centre - R @ np.array([w_m / 2, h_m / 2, 0.0])
        corners = np.array([[0, 0, 0], [w_m, 0, 0], [w_m, h_m, 0], [0, h_m, 0]], float)
        edges = np.linspace(0.0, 1.0, 9)[:, None]      # along the board's rim: a fisheye
        rim = np.concatenate([corners[i] + edges * (corners[(i + 1) % 4] - corners[i])
                              for i in range(4)])      # bends its edges
        cam_pts = rim @ R.T + t
        if (cam_pts[:, 2] <= 0.05).any():
            continue
        uv = camera.project(cam_pts)
        margin = 0.03 * camera.width_px
        if ((uv[:, 0] < margin) | (uv[:, 0] > camera.width_px - margin)
                | (uv[:, 1] < margin) | (uv[:, 1] > camera.height_px - margin)).any():
            continue
        poses.append((cv2.Rodrigues(R)[0].ravel(), t))
    return poses


def render_checkerboards(camera: Camera, out_dir: str | Path, *, n_images: int = 12,
                         pattern: tuple[int, int] = (9, 6), square_m: float = 0.025,
                         noise_sigma: float = 2.0, seed: int = 0, prefix: str = "board",
                         poses: list[tuple[np.ndarray, np.ndarray]] | None = None
                         ) -> CheckerboardSet:
    """Render checkerboard photos through ``camera`` (distortion included), exactly per pixel.

    ``pattern`` is the number of inner corners (columns, rows). Each pixel is traced back through
    the lens onto the board plane and 4×4 sub-sampled. The boards lie in random poses, or in
    ``poses`` (``rvec, tvec`` of the board's outer corner, e.g. :meth:`Camera.plane_pose`: a
    board lying in the marker plane). Returns the files and exact corners.
    """
    cols, rows = pattern
    size = ((cols + 1) * square_m, (rows + 1) * square_m)
    # inner corners in the board frame; the board's origin is its outer corner
    gx, gy = np.meshgrid(np.arange(1, cols + 1), np.arange(1, rows + 1))
    obj = np.stack([gx.ravel() * square_m, gy.ravel() * square_m, np.zeros(gx.size)], axis=1)
    margin = 0.6 * square_m  # white border around the squares

    def paint(bx, by):
        i, j = np.floor(bx / square_m), np.floor(by / square_m)
        inside = (bx > -margin) & (bx < size[0] + margin) & (by > -margin) \
            & (by < size[1] + margin)
        squares = (i >= 0) & (i <= cols) & (j >= 0) & (j <= rows)
        black = squares & ((i + j) % 2 == 0)
        return np.where(inside, np.where(black, 30.0, 225.0), 110.0)

    return _render_boards(camera, Path(out_dir), n_images=n_images, size_m=size, obj=obj,
                          paint=paint, pattern=pattern, spacing_m=square_m, kind="checkerboard",
                          noise_sigma=noise_sigma, seed=seed, prefix=prefix, poses=poses)


CIRCLE_RADIUS = 0.3
"""The rendered circle grids' discs: this fraction of the centre spacing in a row."""


def render_circle_grids(camera: Camera, out_dir: str | Path, *, n_images: int = 12,
                        pattern: tuple[int, int] = (7, 5), spacing_m: float = 0.03,
                        asymmetric: bool = False, noise_sigma: float = 2.0, seed: int = 0,
                        prefix: str = "grid") -> CheckerboardSet:
    """Render circle-grid photos through ``camera``, as :func:`render_checkerboards` does.

    ``pattern`` counts circles (columns, rows) as OpenCV's ``findCirclesGrid`` does; dark discs
    on white, ``spacing_m`` between neighbouring centres in a row. An asymmetric grid's rows
    are ``spacing_m / 2`` apart and every other row is shifted by ``spacing_m / 2`` (OpenCV's
    layout: centre (i, j) at ``((2j + i mod 2) s/2, i s/2)``). Returns the files and the exact
    projected centres."""
    cols, rows = pattern
    r = CIRCLE_RADIUS * spacing_m
    if asymmetric:
        h = spacing_m / 2
        ii, jj = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        centres = np.stack([((2 * jj + ii % 2) * h).ravel(), (ii * h).ravel()], axis=1)
    else:
        gx, gy = np.meshgrid(np.arange(cols), np.arange(rows))
        centres = np.stack([gx.ravel() * spacing_m, gy.ravel() * spacing_m], axis=1)
    centres = centres + 2 * r                                # a white border
    size = tuple(float(v) for v in centres.max(axis=0) + 2 * r)
    obj = np.concatenate([centres, np.zeros((len(centres), 1))], axis=1)

    pitch = spacing_m / 2 if asymmetric else spacing_m       # between rows

    def paint(bx, by):
        # the nearest centre: in the nearest row and the rows beside it, the nearest column
        x, y = bx - 2 * r, by - 2 * r
        row = np.rint(y / pitch)
        d2 = np.full(bx.shape, np.inf)
        for i in (row - 1, row, row + 1):
            i = np.clip(i, 0, rows - 1)
            shift = (i % 2) * pitch if asymmetric else 0.0
            j = np.clip(np.rint((x - shift) / spacing_m), 0, cols - 1)
            d2 = np.minimum(d2, (x - shift - j * spacing_m) ** 2 + (y - i * pitch) ** 2)
        inside = (bx > 0) & (bx < size[0]) & (by > 0) & (by < size[1])
        return np.where(inside, np.where(d2 < r * r, 30.0, 225.0), 110.0)

    return _render_boards(camera, Path(out_dir), n_images=n_images, size_m=size, obj=obj,
                          paint=paint, pattern=pattern, spacing_m=spacing_m,
                          kind="acircles" if asymmetric else "circles",
                          noise_sigma=noise_sigma, seed=seed, prefix=prefix)


def _render_boards(camera: Camera, out_dir: Path, *, n_images: int, size_m, obj, paint,
                   pattern, spacing_m: float, kind: str, noise_sigma: float, seed: int,
                   prefix: str, poses=None) -> CheckerboardSet:
    """Boards of ``size_m`` in random poses: each pixel traced back through the lens onto the
    board plane, painted by ``paint(bx, by)`` (board-frame metres), 4×4 sub-sampled, with
    noise; ``obj``, the board points whose projections are the truth. Written into
    ``out_dir`` when all are done, never over a file the program did not write."""
    rng = np.random.default_rng(seed)
    h, w = camera.height_px, camera.width_px
    ss = 4
    off = (np.arange(ss) + 0.5) / ss - 0.5
    us = (np.arange(w)[:, None] + off).ravel()
    vs = (np.arange(h)[:, None] + off).ravel()
    U, V = np.meshgrid(us, vs)
    ideal = camera.undistort(np.stack([U, V], axis=-1).reshape(-1, 2))
    cx, cy = camera.principal
    rays = np.stack([(ideal[:, 0] - cx) / camera.focal_px, (ideal[:, 1] - cy) / camera.focal_px,
                     np.ones(len(ideal))], axis=1)
    chosen = _board_poses(n_images, rng, camera, size_m) if poses is None else poses
    names = [f"{prefix}_{k:02d}.png" for k in range(len(chosen))] + [f"{prefix}s.truth.json"]
    with staged_files(out_dir, names) as tmp:
        boards = _paint_boards(camera, tmp, chosen, rays, (h, w, ss), obj, paint, pattern,
                               spacing_m, kind, noise_sigma, rng, prefix)
    return replace(boards, paths=[out_dir / p.name for p in boards.paths])


def _paint_boards(camera: Camera, out_dir: Path, chosen, rays, shape, obj, paint, pattern,
                  spacing_m: float, kind: str, noise_sigma: float, rng,
                  prefix: str) -> CheckerboardSet:
    """The boards of :func:`_render_boards` in the poses ``chosen``, written into
    ``out_dir``."""
    h, w, ss = shape
    paths, image_points, rvecs, tvecs = [], [], [], []
    for k, (rvec, tvec) in enumerate(chosen):
        R, _ = cv2.Rodrigues(rvec)
        n = R[:, 2]
        s = (n @ tvec) / (rays @ n)                  # ray parameter hitting the plane
        p = rays * s[:, None] - tvec                 # camera frame → board frame
        bx, by = p @ R[:, 0], p @ R[:, 1]
        val = paint(bx, by)
        img = val.reshape(h, ss, w, ss).mean(axis=(1, 3))
        img += rng.normal(0.0, noise_sigma, size=img.shape)
        img8 = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        path = out_dir / f"{prefix}_{k:02d}.png"
        cv2.imwrite(str(path), img8)
        paths.append(path)
        image_points.append(camera.project(obj @ R.T + tvec))
        rvecs.append(rvec)
        tvecs.append(tvec)
    boards = CheckerboardSet(paths, obj, image_points, pattern, spacing_m, rvecs, tvecs)
    truth = {"pattern": list(pattern), "square_m": spacing_m, "camera": camera.as_dict(),
             "images": [{"path": p.name, "corners_px": ip.tolist(), "rvec": r.tolist(),
                         "tvec": t.tolist()} for p, ip, r, t in zip(paths, image_points, rvecs,
                                                                    tvecs)]}
    if kind != "checkerboard":
        truth = {"kind": kind, **truth}
    (out_dir / f"{prefix}s.truth.json").write_text(json.dumps(truth, indent=1) + "\n")
    return boards
