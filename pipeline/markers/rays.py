"""The edge of a disc marker along rays, compiled (numba): the inner loops of
:func:`pipeline.markers.centre.edge_centre`.

:func:`ray_edges` samples the rays on a (smoothed) crop and finds each ray's edge and the
surround beyond it; :func:`fit_edges` keeps the rays whose surround is uniform and fits the
circle through their edges. Plain loops over the rays and their samples: each marker costs
microseconds, where the same steps as array operations cost a few hundred (their overhead on
arrays of 32 rays, not their arithmetic). See :func:`pipeline.markers.centre.edge_centre` for what
each step means.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

OUTLIER_SIGMAS = 4.0
"""An edge further off the fitted circle than this many robust σ of the edges' distances
from it ..."""
OUTLIER_MIN_PX = 0.1
"""... and than this (px) is left out, and the circle fitted again."""
SETTLED_PX = 0.25
"""Rays about a point ``d`` off the centre see edges ``r + d cos φ − d² sin² φ / 2r + …``:
the circle fitted to them takes the first term exactly and the second (no first harmonic)
not at all, so a fit that moved the estimate by less than this is not repeated (what it
misses is of order d³/r², or d²/2r times how lopsided the rays used are)."""


@njit(cache=True, nogil=True)
def _profiles(img, ox, oy, cos, sin, step, n_samples):
    """The rays' profiles ``(n, n_samples)``, sample ``k`` at ``k·step`` px from ``(ox, oy)``
    (pixel centres at integers), bilinear; NaN where a neighbour is outside ``img``."""
    h, w = img.shape
    n = len(cos)
    prof = np.empty((n, n_samples))
    for i in range(n):
        for k in range(n_samples):
            x, y = ox + cos[i] * k * step, oy + sin[i] * k * step
            if not (0.0 <= x < w - 1 and 0.0 <= y < h - 1):
                prof[i, k] = math.nan
                continue
            x0, y0 = int(x), int(y)
            fx, fy = x - x0, y - y0
            top = img[y0, x0] + (img[y0, x0 + 1] - img[y0, x0]) * fx
            bottom = img[y0 + 1, x0] + (img[y0 + 1, x0 + 1] - img[y0 + 1, x0]) * fx
            prof[i, k] = top + (bottom - top) * fy
    return prof


@njit(cache=True, nogil=True)
def _edges(prof, inside, at, first, further, step, edge, found, out1, out2):
    """Each ray's half-level edge (px from the centre) with its surround read at sample
    ``at[i]`` and ``further`` samples beyond; the edge from the area under the profile,
    scaled from the surround (0) to the marker's level (1), from as far inside the crossing
    as the surround is read outside it (this does not depend on where the edge falls between
    pixels, as the crossing does)."""
    n, s = prof.shape
    for i in range(n):
        a = min(max(at[i], 0.0), s - 2.0 - further)
        j = int(a)
        w = a - j
        o1 = prof[i, j] + (prof[i, j + 1] - prof[i, j]) * w
        o2 = prof[i, j + further] + (prof[i, j + further + 1] - prof[i, j + further]) * w
        out1[i], out2[i] = o1, o2
        level = 0.5 * (inside + o1)
        k = -1
        for q in range(first, s):
            if prof[i, q] < level:
                k = q
                break
        found[i] = False
        edge[i] = math.nan
        if k < 1:
            continue
        p0, p1 = prof[i, k - 1], prof[i, k]
        drop = p0 - p1
        if not drop > 0:
            continue
        cross = k - 1 + (p0 - level) / drop
        rise = inside - o1
        if not rise > 0:
            continue
        lo = min(max(math.ceil(2.0 * cross - a), float(first)), a)
        area = 0.0
        q0 = int(math.ceil(lo))
        for q in range(q0, s):
            if not q < a:
                break
            nxt = prof[i, q + 1] if q + 1 < s else prof[i, 0]
            area += 0.5 * ((prof[i, q] - o1) + (nxt - o1)) / rise
        e = (lo + area) * step
        if math.isfinite(e):
            edge[i] = e
            found[i] = True


@njit(cache=True, nogil=True)
def ray_edges(img, ox, oy, cos, sin, sx, sy, radius, halo, first, further, step, n_samples):
    """Sample the rays about ``(ox, oy)`` of ``img`` and find their edges: ``(ok, edge, found,
    out1, out2, inside)``, ``ok`` false when no ray has an edge. Each ray's surround is read
    ``halo`` px beyond the marker smeared by ``(sx, sy)`` (its edge moved out by half the
    smear along the ray); where an edge lies more than 0.3 px off ``radius`` (a poor guess),
    its ray's surround is read again beyond the edge found on it."""
    n = len(cos)
    b = math.hypot(sx, sy)
    beyond = np.empty(n)
    far = np.empty(n)
    for i in range(n):
        along = abs(cos[i] * sx + sin[i] * sy) / b if b > 0 else 0.0
        beyond[i] = (0.5 * b * along + halo) / step
        far[i] = radius / step + beyond[i]
    prof = _profiles(img, ox, oy, cos, sin, step, n_samples)
    inside = 0.0
    for i in range(n):
        inside += prof[i, 0] + prof[i, 1] + prof[i, 2]
    inside /= 3 * n
    edge, out1, out2 = np.empty(n), np.empty(n), np.empty(n)
    found = np.zeros(n, np.bool_)
    _edges(prof, inside, far, first, further, step, edge, found, out1, out2)
    if not found.any():
        return False, edge, found, out1, out2, inside
    off = False
    for i in range(n):
        if found[i] and abs(edge[i] - radius) > 0.3:
            off = True
    if off:
        at = far.copy()
        for i in range(n):
            if found[i]:
                at[i] = edge[i] / step + beyond[i]
        _edges(prof, inside, at, first, further, step, edge, found, out1, out2)
    return found.any(), edge, found, out1, out2, inside


@njit(cache=True, nogil=True)
def _low_eigenvalue(a, b, c):
    """The smaller eigenvalue of the symmetric 2×2 matrix ``[[a, b], [b, c]]``."""
    return 0.5 * (a + c) - math.sqrt(0.25 * (a - c) ** 2 + b * b)


@njit(cache=True, nogil=True)
def _fit_circle(cos, sin, edge, ok, n_min, radius, radius_known):
    """The circle through the edges of the rays ``ok`` (linearised about the rays' centre):
    ``(fitted, radius, dx, dy)``; with a known ``radius``, the centre alone where the edges
    lie on one side only. Not fitted when too few rays are usable or they do not pin the
    centre."""
    used = 0
    sc = ss = scc = scs = sss = e0 = ec = es = 0.0
    for i in range(len(cos)):
        if ok[i]:
            used += 1
            c, s, e = cos[i], sin[i], edge[i]
            sc += c
            ss += s
            scc += c * c
            scs += c * s
            sss += s * s
            e0 += e
            ec += e * c
            es += e * s
    if used < n_min:
        return False, 0.0, 0.0, 0.0
    mc, ms = sc / used, ss / used
    if _low_eigenvalue(scc - used * mc * mc, scs - used * mc * ms, sss - used * ms * ms) \
            >= 0.15 * used:
        m = np.array([[used, sc, ss], [sc, scc, scs], [ss, scs, sss]], np.float64)
        a0, dx, dy = np.linalg.solve(m, np.array([e0, ec, es]))
        return True, a0, dx, dy
    if radius_known and _low_eigenvalue(scc, scs, sss) >= 0.15 * used:
        # edges on one side only (a marker on the ground line, in its links): the known
        # radius pins the centre
        det = scc * sss - scs * scs
        bx, by = ec - radius * sc, es - radius * ss
        return True, radius, (sss * bx - scs * by) / det, (scc * by - scs * bx) / det
    return False, 0.0, 0.0, 0.0


@njit(cache=True, nogil=True)
def fit_edges(cos, sin, edge, found, out1, out2, inside, noise, contrast, radius,
              radius_known):
    """Keep the rays whose marker stands out of a uniform surround and fit the circle through
    their edges, leaving out edges far off it and fitting again: ``(fitted, dx, dy, radius,
    used, surround, rms)``, ``rms`` the used edges' RMS distance from the circle (px)."""
    n = len(cos)
    rise = inside - out1
    if contrast > 0:
        ref = contrast
    else:
        ref = np.median(rise[found])
    if not ref > 0:
        return False, 0.0, 0.0, 0.0, 0, 0.0, 0.0
    # a surround that changes by more than a tenth of the step from the marker moves the
    # half-level edge by more than ~0.05 px: such rays are not used; a change the same all
    # round (the outer edge of a narrow backing disc, concentric) moves no centre
    change = out1 - out2
    common = np.median(change[found])
    ok = np.zeros(n, np.bool_)
    for i in range(n):
        tol = max(4.0 * noise, 0.1 * rise[i])
        nxt, prv = (i + 1) % n, (i - 1) % n
        flat = abs(change[i] - common) <= tol
        step_next = abs(out1[i] - out1[nxt]) <= tol
        tol_prv = max(4.0 * noise, 0.1 * rise[prv])
        step_prev = abs(out1[prv] - out1[i]) <= tol_prv
        ok[i] = found[i] and flat and step_next and step_prev and rise[i] >= 0.4 * ref
    n_min = max(6, n // 4)
    fitted, a0, dx, dy = _fit_circle(cos, sin, edge, ok, n_min, radius, radius_known)
    if not fitted:
        return False, 0.0, 0.0, 0.0, 0, 0.0, 0.0
    miss = edge - (a0 + dx * cos + dy * sin)
    # an edge off the circle by more than the others' scatter allows was moved by what the
    # surround tests could not see (a ground line or a link edge just beyond the marker's)
    spread = 1.4826 * np.median(np.abs(miss[ok]))
    limit = max(OUTLIER_SIGMAS * spread, OUTLIER_MIN_PX)
    odd = False
    for i in range(n):
        if ok[i] and abs(miss[i]) > limit:
            ok[i] = False
            odd = True
    if odd:
        fitted, a0, dx, dy = _fit_circle(cos, sin, edge, ok, n_min, radius, radius_known)
        if not fitted:
            return False, 0.0, 0.0, 0.0, 0, 0.0, 0.0
        miss = edge - (a0 + dx * cos + dy * sin)
    used = 0
    surround = sq = 0.0
    for i in range(n):
        if ok[i]:
            used += 1
            surround += out1[i]
            sq += miss[i] * miss[i]
    return True, dx, dy, a0, used, surround / used, math.sqrt(sq / used)


@njit(cache=True, nogil=True)
def steepest_edges(img, ox, oy, cos, sin, step, n_samples, skip):
    """Each ray's steepest descent (the largest fall over one pixel, refined by a parabola
    through its neighbours), in px from ``(ox, oy)``, for a first guess of a marker's edge:
    ``(edge, ok)``, ``ok`` where the fall is a quarter of the largest at least and not at the
    ends of the ray (the first ``skip`` samples are not searched)."""
    n = len(cos)
    prof = _profiles(img, ox, oy, cos, sin, step, n_samples)
    span = 2                                 # samples per pixel at the half-pixel step
    m = n_samples - span
    edge = np.zeros(n)
    peak = np.full(n, -1e9)
    at = np.zeros(n, np.int64)
    drops = np.full((n, m), -1e9)
    for i in range(n):
        for q in range(max(skip - 1, 0), m):
            d = prof[i, q] - prof[i, q + span]
            if math.isfinite(d):
                drops[i, q] = d
        best = 0
        for q in range(m):
            if drops[i, q] > drops[i, best]:
                best = q
        at[i], peak[i] = best, drops[i, best]
    top = peak.max()
    ok = np.zeros(n, np.bool_)
    for i in range(n):
        k = at[i]
        ok[i] = peak[i] > 0.25 * top and 0 < k < m - 1
        shift = 0.0
        if ok[i]:
            a, b, c = drops[i, k - 1], peak[i], drops[i, k + 1]
            curve = a - 2.0 * b + c
            if curve < 0:
                shift = min(max(0.5 * (a - c) / curve, -0.5), 0.5)
        edge[i] = (k + 1 + shift) * step
    return edge, ok


ROUGH_OUTLIER_PX = 1.0
"""An edge of :func:`robust_circle` further than this (px), and than 3 robust sds of the
edges' scatter, from the circle fitted to all of them is not the marker's ..."""
ROUGH_SETTLED_PX = 1e-3
"""... that circle's reweighting stops once it moves less than this (px): a thousandth of
the distance that decides which edges are kept."""
_MAX_CONDITION = 1e6
"""Rays whose normal equations are worse conditioned than this do not surround the centre."""


@njit(cache=True, nogil=True)
def _weighted_circle(cos, sin, edge, weight):
    """Radius and centre offset ``(a0, dx, dy)`` of the circle through ``edge`` along the
    rays (weighted linear least squares in ``1, cos, sin``); ``ok`` False where the normal
    equations do not pin them (:data:`_MAX_CONDITION`)."""
    normal = np.zeros((3, 3))
    rhs = np.zeros(3)
    row = np.empty(3)
    for i in range(len(edge)):
        row[0], row[1], row[2] = 1.0, cos[i], sin[i]
        for a in range(3):
            rhs[a] += weight[i] * row[a] * edge[i]
            for b in range(3):
                normal[a, b] += weight[i] * row[a] * row[b]
    eig = np.linalg.eigvalsh(normal)
    if eig[0] <= 0.0 or eig[2] > _MAX_CONDITION * eig[0]:
        return False, np.zeros(3)
    return True, np.linalg.solve(normal, rhs)


@njit(cache=True, nogil=True)
def _circle_misses(cos, sin, edge, step):
    return np.abs(edge - (step[0] + step[1] * cos + step[2] * sin))


@njit(cache=True, nogil=True)
def _far_off(miss):
    """The distance beyond which an edge is far off its circle."""
    return max(ROUGH_OUTLIER_PX, 3.0 * 1.4826 * np.median(miss))


@njit(cache=True, nogil=True)
def robust_circle(cos, sin, edge):
    """Radius and centre offset ``(ok, a0, dx, dy)`` of the circle through the edges along
    the rays, without the edges far off it: least squares where no edge is further off than
    :data:`ROUGH_OUTLIER_PX` (and 3 robust sds); else the circle of least absolute deviations
    (reweighted least squares, which edges found on an object touching the marker do not
    pull as they pull squares), then least squares on the edges within that distance of it,
    where at least 6 and half of them are (else on all). ``ok`` False where fewer than 6
    rays or rays that do not surround the centre."""
    n = len(edge)
    if n < 6:
        return False, 0.0, 0.0, 0.0
    ok, step = _weighted_circle(cos, sin, edge, np.ones(n))
    if not ok:
        return False, 0.0, 0.0, 0.0
    miss = _circle_misses(cos, sin, edge, step)
    if miss.max() <= _far_off(miss):
        return True, step[0], step[1], step[2]
    for _ in range(10):
        weight = 1.0 / np.maximum(_circle_misses(cos, sin, edge, step), 0.05)
        ok, moved = _weighted_circle(cos, sin, edge, weight)
        if not ok:
            return True, step[0], step[1], step[2]
        settled = np.max(np.abs(moved - step)) < ROUGH_SETTLED_PX
        step = moved
        if settled:
            break
    miss = _circle_misses(cos, sin, edge, step)
    keep = miss <= _far_off(miss)
    if keep.sum() < max(6, n // 2):
        keep[:] = True
    ok, again = _weighted_circle(cos[keep], sin[keep], edge[keep], np.ones(int(keep.sum())))
    if ok:
        step = again
    return True, step[0], step[1], step[2]


@njit(cache=True, nogil=True)
def edge_centre(img, x, y, reach, cos, sin, sx, sy, radius, halo, first, further, step,
                n_samples, noise, contrast, radius_known, iterations):
    """The marker's centre from ``(x, y)`` (in ``img``'s pixels) by :func:`ray_edges` and
    :func:`fit_edges`, the rays moved onto each new estimate, up to ``iterations`` times or
    until it moves by less than :data:`SETTLED_PX`. ``img`` must hold the rays and the
    surround (``reach`` px about every estimate). Returns ``(fitted, x, y, radius, used,
    surround, rms, inside)``."""
    h, w = img.shape
    fitted = False
    out = (False, x, y, 0.0, 0, 0.0, 0.0, 0.0)
    for _ in range(max(iterations, 1)):
        if not (reach <= x <= w - 1 - reach and reach <= y <= h - 1 - reach):
            return (False, x, y, 0.0, 0, 0.0, 0.0, 0.0)
        found_any, edge, found, out1, out2, inside = ray_edges(
            img, x, y, cos, sin, sx, sy, radius, halo, first, further, step, n_samples)
        if not found_any:
            return (False, x, y, 0.0, 0, 0.0, 0.0, 0.0)
        fitted, dx, dy, a0, used, surround, rms = fit_edges(
            cos, sin, edge, found, out1, out2, inside, noise, contrast, radius, radius_known)
        if not fitted:
            return (False, x, y, 0.0, 0, 0.0, 0.0, 0.0)
        x, y = x + dx, y + dy
        out = (True, x, y, a0, used, surround, rms, inside)
        if dx * dx + dy * dy < SETTLED_PX * SETTLED_PX:
            break
    return out
