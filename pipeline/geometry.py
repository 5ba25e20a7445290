"""The linkage's geometry from its joints' positions: the links' lengths, the knee angles,
the centre of mass, and the per-frame series the kinematics smooth.

Positions are arrays ``(n, 4, 2)`` of B, A, D, F (:data:`pipeline.columns.JOINTS`, indexed by
:data:`~pipeline.columns.B` …), in any unit (world metres for angles and the CoM). Calibration,
the importers and the kinematics use them alike.
"""

from __future__ import annotations

import numpy as np

from . import columns as col
from .columns import A, B, D, F
from .robot import BatonSpec, MarkerSetSpec, PrismaticSpec, RobotSpec, Spec

__all__ = ["LINKS", "link_lengths", "knee_angles", "fill_knees", "fill_ends",
           "centre_of_mass", "raw_series", "hidden_end_variance", "axis_components", "unturned",
           "rod_angles", "rod_side"]

LINKS = ((B, A), (A, F), (B, D), (D, F))
"""The four links, as pairs of joints."""


def link_lengths(positions: np.ndarray) -> np.ndarray:
    """The lengths ``(n, 4)`` of the links :data:`LINKS` from joint positions ``(n, 4, 2)``
    (in their units; NaN where a joint is missing)."""
    return np.stack([np.linalg.norm(positions[:, i] - positions[:, j], axis=-1)
                     for i, j in LINKS], axis=1)


def knee_angles(world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angles BAF and BDF (rad) from world positions ``(n, 4, 2)``."""
    def angle(k):
        u, w = world[:, B] - world[:, k], world[:, F] - world[:, k]
        cross = u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]
        return np.arctan2(np.abs(cross), (u * w).sum(axis=1))
    return angle(A), angle(D)


def fill_knees(world: np.ndarray, length_m: float) -> np.ndarray:
    """Knees missing in a frame placed from B, F and the link length (A left, D right; a
    knee measured in that frame keeps its measurement)."""
    out = world.copy()
    miss = ~np.isfinite(world[:, [A, D]]).all(axis=(1, 2)) & \
        np.isfinite(world[:, [B, F]]).all(axis=(1, 2))
    if not miss.any():
        return out
    b, f = world[miss, B], world[miss, F]
    mid = 0.5 * (b + f)
    axis = b - f
    dist = np.linalg.norm(axis, axis=1)
    half = np.sqrt(np.maximum(length_m**2 - (dist / 2) ** 2, 0.0))
    n = np.stack([axis[:, 1], -axis[:, 0]], axis=1) / np.maximum(dist, 1e-12)[:, None]
    p, q = mid + half[:, None] * n, mid - half[:, None] * n
    left = np.where((p[:, 0] <= q[:, 0])[:, None], p, q)
    right = np.where((p[:, 0] <= q[:, 0])[:, None], q, p)
    for k, placed in ((A, left), (D, right)):     # a knee measured keeps its measurement
        hidden = ~np.isfinite(world[miss, k]).all(axis=1)
        out[np.flatnonzero(miss)[hidden], k] = placed[hidden]
    return out


def fill_ends(world: np.ndarray) -> np.ndarray:
    """B or F missing in a frame where the three other joints are measured, placed where the
    linkage puts it: the rhombus's diagonals bisect each other, so the hidden end is the other
    one reflected through the knees' midpoint (F = A + D − B, B = A + D − F; the mirror
    placement, on the seen end's side, is B itself). Every measured joint keeps its
    measurement."""
    out = world.copy()
    seen = np.isfinite(world).all(axis=2)
    for k, other in ((F, B), (B, F)):
        fill = ~seen[:, k] & seen[:, [A, D, other]].all(axis=1)
        out[fill, k] = world[fill, A] + world[fill, D] - world[fill, other]
    return out


def _knee_angle(world: np.ndarray) -> np.ndarray:
    th_a, th_d = knee_angles(world)
    both = np.isfinite(th_a) & np.isfinite(th_d)
    return np.where(both, 0.5 * (th_a + th_d), np.where(np.isfinite(th_a), th_a, th_d))


def hidden_end_variance(world: np.ndarray, spec: RobotSpec) -> dict[str, np.ndarray]:
    """Where :func:`fill_ends` placed B or F, how many times the variance of a frame with all
    four joints measured the knee angle's and the CoM height's have (1 elsewhere): the squared
    gradient of each with respect to the joints' coordinates (markers of equal, independent
    noise), through the placed end against through the four, by central differences at the
    frame's pose. Keys ``knee_angle`` and ``com_y``."""
    n = len(world)
    out = {"knee_angle": np.ones(n), "com_y": np.ones(n)}
    seen = np.isfinite(world).all(axis=2)
    filled = fill_ends(world)
    rows = np.flatnonzero(~seen[:, [B, F]].all(axis=1) & np.isfinite(filled).all(axis=(1, 2)))
    if not len(rows):
        return out
    pose = filled[rows]
    quantities = {"knee_angle": _knee_angle, "com_y": lambda w: centre_of_mass(w, spec)[:, 1]}
    h = 1e-6 * max(spec.segment_length_m, 1e-9)
    for name, of in quantities.items():
        full, placed = np.zeros(len(rows)), np.zeros(len(rows))
        for k in range(4):
            for c in range(2):
                step = np.zeros_like(pose)
                step[:, k, c] = h
                # through the four joints; through the three seen, the hidden end placed
                full += ((of(pose + step) - of(pose - step)) / (2 * h)) ** 2
                up, down = pose + step, pose - step
                for w in (up, down):
                    w[~seen[rows]] = np.nan
                placed += ((of(fill_ends(up)) - of(fill_ends(down))) / (2 * h)) ** 2 \
                    * np.isfinite(world[rows, k, c])
        out[name][rows] = placed / np.maximum(full, 1e-300)
    return out


def centre_of_mass(world: np.ndarray, spec: RobotSpec) -> np.ndarray:
    """CoM ``(n, 2)`` from the mass budget: joints at the joints, links at their midpoints."""
    m = spec.masses_kg
    b, a, d, f = (world[:, k] for k in range(4))
    total = (spec.body_mass_kg * b + spec.knee_mass_kg / 2 * (a + d)
             + m.upper_links / 2 * ((b + a) / 2 + (b + d) / 2)
             + m.lower_links / 2 * ((a + f) / 2 + (d + f) / 2) + spec.foot_mass_kg * f)
    return total / spec.total_mass_kg


def raw_series(world: np.ndarray, spec: Spec) -> dict[str, np.ndarray]:
    """The unsmoothed per-frame columns of :attr:`Kinematics.timeseries`: the kind's stroke
    coordinate (:attr:`~pipeline.robot.Stroke.raw_column`), the CoM, the foot's height and
    the stroke ``|BF|/d``. Positions are of the kind's joints (:attr:`RobotSpec.joints`)."""
    if spec.kind == "markers":
        return _marker_set_series(world, spec)
    if spec.kind != "rhomboid":
        return _two_marker_series(world, spec)
    L = spec.segment_length_m
    # B or F hidden: placed by the linkage for the angle and the CoM (the foot's height, from
    # which the take-off is timed, stays as measured: the lift from its frames before and
    # after)
    placed = fill_ends(world)
    th_a, th_d = knee_angles(placed)
    com = centre_of_mass(fill_knees(placed, L), spec)
    # the triangles BAF and BDF have the same sides, so the same angle at the knee: one knee
    # hidden, the other gives it
    return {"knee_angle_A_rad": th_a, "knee_angle_D_rad": th_d,
            "knee_angle_raw_rad": _knee_angle(placed), "com_y_raw_m": com[:, 1],
            "foot_y_raw_m": world[:, F, 1],
            "stroke_raw": np.linalg.norm(placed[:, B] - placed[:, F], axis=1) / (2 * L),
            col.COM_X: com[:, 0]}


def _two_marker_series(world: np.ndarray, spec: PrismaticSpec | BatonSpec
                       ) -> dict[str, np.ndarray]:
    """:func:`raw_series` of a robot with markers B and F only (``world`` ``(n, 2, 2)``): the
    CoM of the body's mass at B and the foot's at F, and the stroke: a prismatic hopper's
    spring length B–F, a baton's rod angle from the ground (:func:`rod_angles`)."""
    b, f = world[:, 0], world[:, 1]
    com = (spec.body_mass_kg * b + spec.foot_mass_kg * f) / spec.total_mass_kg
    length = np.linalg.norm(b - f, axis=1)
    stroke = rod_angles(world) if spec.kind == "baton" else length
    return {spec.stroke.raw_column: stroke, "com_y_raw_m": com[:, 1], "foot_y_raw_m": f[:, 1],
            "stroke_raw": length / spec.characteristic_length_m, col.COM_X: com[:, 0]}


def marker_set_com(world: np.ndarray, spec: MarkerSetSpec) -> np.ndarray:
    """The CoM ``(n, 2)`` of a marker set: a point mass at each marker, each link's at its
    middle."""
    names = spec.joints
    total = sum(m * world[:, names.index(n)] for n, m in spec.masses_kg)
    for link in spec.links:
        a, b = (world[:, names.index(n)] for n in link.between)
        total = total + link.mass_kg * 0.5 * (a + b)
    return total / spec.total_mass_kg


def _marker_set_series(world: np.ndarray, spec: MarkerSetSpec) -> dict[str, np.ndarray]:
    """:func:`raw_series` of a marker set: its CoM (:func:`marker_set_com`, whose height is
    its stroke: the coordinate the release is the onset of) and the ground markers' mean
    height as the foot's."""
    com = marker_set_com(world, spec)
    ground = [spec.joints.index(n) for n in spec.ground]
    foot = np.mean(world[:, ground, 1], axis=1)
    return {spec.stroke.raw_column: com[:, 1], "com_y_raw_m": com[:, 1], "foot_y_raw_m": foot,
            "stroke_raw": com[:, 1] / spec.characteristic_length_m, col.COM_X: com[:, 0]}


def rod_side(world: np.ndarray) -> float:
    """The side a baton's rod lies towards standing (+1: B right of F, world +x), from the
    first frames of B and F ``(n, 2, 2)``."""
    dx = world[:10, 0, 0] - world[:10, 1, 0]
    side = float(np.sign(np.nanmedian(dx))) if np.isfinite(dx).any() else 1.0
    return side or 1.0


def rod_angles(world: np.ndarray) -> np.ndarray:
    """A baton's rod angle from the ground (rad) per frame: B–F from the horizontal on the side
    it lies towards standing (:func:`rod_side`), 90° upright."""
    d = world[:, 0] - world[:, 1]
    return np.arctan2(d[:, 1], rod_side(world) * d[:, 0])


def axis_components(world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each link's components across and along its frame's B–F axis: ``(across, along)``,
    each ``(n, 4)`` (absolute values, in the positions' unit; NaN where a joint is missing).
    A robot turned about that axis out of the camera's plane by ψ shows its links'
    across-components foreshortened by cos ψ and their along-components whole."""
    axis = world[:, B] - world[:, F]
    e = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    n = np.stack([-e[:, 1], e[:, 0]], axis=-1)
    links = np.stack([world[:, i] - world[:, j] for i, j in LINKS], axis=1)
    return (np.abs(np.einsum("nkc,nc->nk", links, n)),
            np.abs(np.einsum("nkc,nc->nk", links, e)))


def unturned(world: np.ndarray, cos_turn: np.ndarray) -> np.ndarray:
    """The joints as the robot would show square-on: each joint's offset across its frame's
    B–F axis divided by that frame's ``cos_turn`` (B and F, on the axis, stay)."""
    axis = world[:, B] - world[:, F]
    e = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    rel = world - world[:, F:F + 1]
    along = np.einsum("nkc,nc->nk", rel, e)[..., None] * e[:, None, :]
    across = rel - along
    return world[:, F:F + 1] + along + across / np.asarray(cos_turn, float)[:, None, None]
