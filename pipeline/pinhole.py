"""Pinhole camera with OpenCV's radial distortion, looking at the marker plane.

Image frame: pixels, x right, y down, origin at the top-left pixel's centre. World frame (the
marker plane): metres, x right, y up, origin at the foot's resting ground contact.

Square-on, a world point maps to the *ideal* (undistorted) image as ``origin + s·R(roll)·(x,
−y)`` with ``s`` px/m: the plane lies ``f/s`` in front of the camera. A camera turned about its
centre by ``pitch`` (about the image's x axis, positive: looking down) and ``yaw`` (about its y
axis, positive: looking right) sees that image through the homography ``K·R·K⁻¹`` — the exact
perspective of the plane. Then the recorded image follows OpenCV's model about the principal
point: ``x_n = (u − c_x)/f``, ``r² = x_n² + y_n²``, ``u_d = c_x + f·x_n·(1 + k₁r² + k₂r⁴)``.

A fisheye lens (``fisheye``: OpenCV's ``cv2.fisheye`` model, k₁–k₄) instead bends each ray by
its angle ``θ = atan r`` from the axis: ``θ_d = θ(1 + k₁θ² + k₂θ⁴ + k₃θ⁶ + k₄θ⁸)``,
``u_d = c_x + f·x_n·θ_d/r``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["Camera"]


@dataclass(frozen=True)
class Camera:
    """Intrinsics (focal length, principal point, k1, k2) and the marker plane's placement.

    ``roll_deg`` is the angle by which the world's up direction appears turned anticlockwise in
    the image; ``origin_px`` is where the world origin lands in the ideal image of the square-on
    camera; ``pitch_deg`` and ``yaw_deg`` turn the camera about its centre (see the module
    notes).
    """

    width_px: int
    height_px: int
    scale_px_per_m: float
    origin_px: tuple[float, float]
    focal_px: float = 1500.0
    principal_px: tuple[float, float] | None = None
    k1: float = 0.0
    k2: float = 0.0
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0
    fisheye: tuple[float, float, float, float] | None = None
    """A fisheye lens's k1–k4 (``cv2.fisheye``); then ``k1``, ``k2`` are unused."""

    def __post_init__(self) -> None:
        if self.width_px <= 0 or self.height_px <= 0:
            raise ValueError(f"image size must be positive, got {self.width_px}x{self.height_px}")
        if not self.scale_px_per_m > 0 or not self.focal_px > 0:
            raise ValueError("scale_px_per_m and focal_px must be > 0")
        if self.fisheye is not None and len(self.fisheye) != 4:
            raise ValueError("a fisheye lens has four coefficients, k1-k4")

    @property
    def principal(self) -> tuple[float, float]:
        if self.principal_px is not None:
            return self.principal_px
        return ((self.width_px - 1) / 2.0, (self.height_px - 1) / 2.0)

    @property
    def matrix(self) -> np.ndarray:
        """3×3 camera matrix K."""
        cx, cy = self.principal
        return np.array([[self.focal_px, 0.0, cx], [0.0, self.focal_px, cy], [0.0, 0.0, 1.0]])

    @property
    def distortion(self) -> np.ndarray:
        """OpenCV distortion vector: (k1, k2, p1, p2, k3), or a fisheye's (k1, k2, k3, k4)."""
        if self.fisheye is not None:
            return np.array(self.fisheye, dtype=float)
        return np.array([self.k1, self.k2, 0.0, 0.0, 0.0])

    @property
    def lens(self) -> str:
        """``"fisheye"`` or ``"pinhole"``."""
        return "pinhole" if self.fisheye is None else "fisheye"

    @property
    def distorted(self) -> bool:
        return self.fisheye is not None or self.k1 != 0.0 or self.k2 != 0.0

    @property
    def distance_m(self) -> float:
        """Distance of the marker plane from the camera centre."""
        return self.focal_px / self.scale_px_per_m

    def _rotation(self) -> np.ndarray:
        a = math.radians(self.roll_deg)
        # world up (0, 1) appears at angle `roll` anticlockwise from image up (0, −1)
        return np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])

    @property
    def tilted(self) -> bool:
        return self.pitch_deg != 0.0 or self.yaw_deg != 0.0

    @property
    def turn(self) -> np.ndarray:
        """The camera's rotation from square-on: points in the square-on camera's frame to its
        own (``X₁ = R·X₀``)."""
        p, y = math.radians(self.pitch_deg), math.radians(self.yaw_deg)
        # looking down moves the view's content up in the image; looking right, left
        rx = np.array([[1, 0, 0], [0, math.cos(p), -math.sin(p)], [0, math.sin(p), math.cos(p)]])
        ry = np.array([[math.cos(y), 0, -math.sin(y)], [0, 1, 0], [math.sin(y), 0, math.cos(y)]])
        return rx @ ry

    def _homography(self) -> np.ndarray:
        K = self.matrix
        return K @ self.turn @ np.linalg.inv(K)

    @staticmethod
    def _apply(H: np.ndarray, uv: np.ndarray) -> np.ndarray:
        h = np.concatenate([uv, np.ones(uv.shape[:-1] + (1,))], axis=-1) @ H.T
        return h[..., :2] / h[..., 2:]

    def world_to_ideal(self, xy_m: np.ndarray, depth_m: np.ndarray | None = None
                       ) -> np.ndarray:
        """World points ``(..., 2)`` in metres to ideal (undistorted) pixels; ``depth_m``
        ``(...)``: how far each lies off the marker plane towards the camera (exact
        perspective: nearer points are magnified about the principal point)."""
        xy = np.asarray(xy_m, dtype=float)
        img = np.stack([xy[..., 0], -xy[..., 1]], axis=-1) @ self._rotation().T
        square_on = np.asarray(self.origin_px) + self.scale_px_per_m * img
        if depth_m is not None:
            c = np.asarray(self.principal)
            square_on = c + (square_on - c) * (self.distance_m / (
                self.distance_m - np.asarray(depth_m, dtype=float)))[..., None]
        return self._apply(self._homography(), square_on) if self.tilted else square_on

    def ideal_to_world(self, uv_px: np.ndarray) -> np.ndarray:
        """Ideal pixels ``(..., 2)`` to world metres in the marker plane."""
        uv = np.asarray(uv_px, dtype=float)
        if self.tilted:
            uv = self._apply(np.linalg.inv(self._homography()), uv)
        img = (uv - np.asarray(self.origin_px)) / self.scale_px_per_m
        xy = img @ self._rotation()
        return np.stack([xy[..., 0], -xy[..., 1]], axis=-1)

    def plane_pose(self, origin_m: tuple[float, float] = (0.0, 0.0)
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Where a board lying in the marker plane sits in this camera's frame (OpenCV's
        ``rvec``, ``tvec``, metres): its x axis along world x, its y axis along world −y (the
        image's down), its origin at the world point ``origin_m``."""
        cx, cy = self.principal
        ox, oy = self.origin_px
        s = self.scale_px_per_m
        rot = self._rotation()
        ex = np.r_[rot[:, 0], 0.0]                     # world x in the square-on frame
        ey = np.r_[rot[:, 1], 0.0]                     # world −y
        t0 = np.array([(ox - cx) / s, (oy - cy) / s, self.focal_px / s])
        t0 = t0 + origin_m[0] * ex - origin_m[1] * ey
        R = self.turn @ np.stack([ex, ey, [0.0, 0.0, 1.0]], axis=1)
        return cv2.Rodrigues(R)[0].ravel(), self.turn @ t0

    def distort(self, uv_px: np.ndarray) -> np.ndarray:
        """Ideal pixels to recorded (distorted) pixels."""
        uv = np.asarray(uv_px, dtype=float)
        if not self.distorted:
            return uv.copy()
        c = np.asarray(self.principal)
        n = (uv - c) / self.focal_px
        r2 = (n * n).sum(axis=-1, keepdims=True)
        if self.fisheye is not None:
            return c + self.focal_px * n * fisheye_factor(np.sqrt(r2), self.distortion)
        return c + self.focal_px * n * (1.0 + self.k1 * r2 + self.k2 * r2 * r2)

    def undistort(self, uv_px: np.ndarray) -> np.ndarray:
        """Recorded pixels to ideal pixels (OpenCV's iterative inverse, to 1e-9 px)."""
        uv = np.asarray(uv_px, dtype=float)
        if not self.distorted:
            return uv.copy()
        return undistort_points(uv, self.matrix, self.distortion, lens=self.lens)

    def project(self, points_cam_m: np.ndarray) -> np.ndarray:
        """Points ``(..., 3)`` in the camera's frame (m, z forward) to recorded pixels."""
        p = np.asarray(points_cam_m, dtype=float)
        cx, cy = self.principal
        ideal = np.stack([cx + self.focal_px * p[..., 0] / p[..., 2],
                          cy + self.focal_px * p[..., 1] / p[..., 2]], axis=-1)
        return self.distort(ideal)

    def world_to_image(self, xy_m: np.ndarray) -> np.ndarray:
        """World metres to recorded pixels."""
        return self.distort(self.world_to_ideal(xy_m))

    def as_dict(self) -> dict:
        return {
            "width_px": self.width_px, "height_px": self.height_px,
            "scale_px_per_m": self.scale_px_per_m, "origin_px": list(self.origin_px),
            "focal_px": self.focal_px, "principal_px": list(self.principal),
            "k1": self.k1, "k2": self.k2, "roll_deg": self.roll_deg,
            "pitch_deg": self.pitch_deg, "yaw_deg": self.yaw_deg,
            **({} if self.fisheye is None else {"fisheye": list(self.fisheye)}),
        }


def fisheye_factor(r: np.ndarray, k: np.ndarray) -> np.ndarray:
    """A fisheye lens's radial factor ``θ_d / r`` at normalised ideal radii ``r`` (1 at 0)."""
    r = np.asarray(r, dtype=float)
    th = np.arctan(r)
    t2 = th * th
    theta_d = th * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
    return np.where(r > 1e-12, theta_d / np.maximum(r, 1e-12), 1.0)


def undistort_points(uv_px: np.ndarray, matrix: np.ndarray, distortion: np.ndarray, *,
                     lens: str = "pinhole") -> np.ndarray:
    """Distorted pixels ``(..., 2)`` to ideal pixels with camera matrix ``matrix``, through a
    pinhole lens's distortion or a fisheye's (``lens``)."""
    uv = np.asarray(uv_px, dtype=float)
    flat = uv.reshape(-1, 1, 2)
    ok = np.isfinite(flat).all(axis=-1).ravel()
    out = np.full_like(flat, np.nan)
    if ok.any():
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
        if lens == "fisheye":
            out[ok] = cv2.fisheye.undistortPoints(flat[ok], matrix, distortion, P=matrix,
                                                  criteria=crit)
        elif hasattr(cv2, "undistortPointsIter"):  # OpenCV 4: the iterating variant
            out[ok] = cv2.undistortPointsIter(flat[ok], matrix, distortion, None, matrix, crit)
        else:  # OpenCV 5: undistortPoints takes the criteria
            out[ok] = cv2.undistortPoints(flat[ok], matrix, distortion, P=matrix, criteria=crit)
    return out.reshape(uv.shape)
