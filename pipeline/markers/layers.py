"""The exposure-averaged layer model of a smeared marker, compiled (numba): the inner loops of
:func:`pipeline.markers.centre.smear_centre`.

The marker disc, its backing disc, its links and the body parts beyond straight edges beside
it (half-planes, under the links) translate together by ``b`` along the unit vector ``e``
during the exposure, over a ground (a known background, or a level and slopes).
Each pixel is a box one pixel long along ``e`` (which widens the smear to √(b² + 1)) and four
sub-samples across it; a layer's weight in a pixel is the fraction of the exposure for which
it covers the pixel (a link's part under the marker or its backing disc is not seen; where
two links overlap, each gets half). :func:`fit_levels` solves, for each of ``P`` sets of
centre and smear length, the layers' and the ground's levels by linear least squares and
returns the residuals; :func:`gauss_newton` fits the centre (and the smear's length) from
batches of these. :func:`window_pixels` picks the pixels the model is fitted on.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

ACROSS = np.array([-0.375, -0.125, 0.125, 0.375])
"""Sub-samples of a pixel across the motion."""
_BIG = 1e9


@njit(cache=True, nogil=True)
def _overlap(lo1, hi1, lo2, hi2):
    return max(min(hi1, hi2) - max(lo1, lo2), 0.0)


@njit(cache=True, nogil=True)
def _disc(qpar, qper, r):
    """Shifts ``u`` along the motion for which a disc of radius ``r`` at ``u`` covers the
    point at ``(qpar, qper)`` from the centre (an interval; empty as ``[0, 0]``)."""
    h2 = r * r - qper * qper
    if h2 <= 0.0:
        return 0.0, 0.0
    h = math.sqrt(h2)
    return qpar - h, qpar + h


@njit(cache=True, nogil=True)
def _strip(qpar, qper, ed, ex, nd, nx, width):
    """Shifts ``u`` for which the band of ``width`` from the centre along ``d`` covers the
    point (the band ends at the joint; its part under the marker is taken off by the caller).
    ``ed, ex`` are ``e·d`` and ``e×d``; ``nd, nx`` the same for the normal ``n``."""
    qd = qpar * ed + qper * nd
    qx = qpar * ex + qper * nx
    if abs(ed) < 1e-9:                     # moving across the band: its end does not move
        lo1 = -_BIG if qd >= 0 else _BIG
        hi1 = _BIG
    elif ed > 0:
        lo1, hi1 = -_BIG, qd / ed
    else:
        lo1, hi1 = qd / ed, _BIG
    if abs(ex) < 1e-9:                     # moving along the band
        lo2 = -_BIG if abs(qx) <= 0.5 * width else _BIG
        hi2 = _BIG
    else:
        mid, hw = qx / ex, 0.5 * width / abs(ex)
        lo2, hi2 = mid - hw, mid + hw
    return max(lo1, lo2), min(hi1, hi2)


@njit(cache=True, nogil=True)
def _half_plane(qpar, qper, em, nm, dist):
    """Shifts ``u`` for which the half-plane ``q·m ≥ dist`` (``m`` a unit normal pointing away
    from the centre; ``em, nm`` are ``e·m`` and ``n·m``) covers the point."""
    reach = qpar * em + qper * nm - dist
    if abs(em) < 1e-9:                     # moving along the edge: it covers or it does not
        return (-_BIG, _BIG) if reach >= 0.0 else (0.0, 0.0)
    if em > 0:
        return -_BIG, reach / em
    return reach / em, _BIG


@njit(cache=True, nogil=True)
def _weights(px, py, cx, cy, e0, e1, b, radius, backing, dirs, widths, edges, out):
    """The layers' weights in each pixel for one centre and smear length: ``out[:, 0]`` the
    disc, then the backing disc (if ``backing > 0``), then each link, then each body edge
    (``edges`` rows ``(m_x, m_y, distance)``: a part of the body beyond a straight edge,
    under the links and the marker)."""
    n0, n1 = -e1, e0
    half = 0.5 * math.sqrt(b * b + 1.0)
    scale = 0.5 / half
    n_links = len(widths)
    has_backing = backing > 0.0
    first_link = 2 if has_backing else 1
    ed = np.empty(n_links)
    ex = np.empty(n_links)
    nd = np.empty(n_links)
    nx = np.empty(n_links)
    for j in range(n_links):
        d0, d1 = dirs[j, 0], dirs[j, 1]
        ed[j], ex[j] = e0 * d0 + e1 * d1, e0 * d1 - e1 * d0
        nd[j], nx[j] = n0 * d0 + n1 * d1, n0 * d1 - n1 * d0
    slo = np.empty(n_links)
    shi = np.empty(n_links)
    n_edges = len(edges)
    first_edge = first_link + n_links
    em = np.empty(n_edges)
    nm = np.empty(n_edges)
    for j in range(n_edges):
        em[j] = e0 * edges[j, 0] + e1 * edges[j, 1]
        nm[j] = n0 * edges[j, 0] + n1 * edges[j, 1]
    k = len(ACROSS)
    for q in range(len(px)):
        dx, dy = px[q] - cx, py[q] - cy
        qpar = dx * e0 + dy * e1
        qper0 = dx * n0 + dy * n1
        for c in range(out.shape[1]):
            out[q, c] = 0.0
        for s in range(k):
            qper = qper0 + ACROSS[s]
            lo, hi = _disc(qpar, qper, radius)
            disc = _overlap(lo, hi, -half, half)
            out[q, 0] += disc
            olo, ohi = lo, hi
            if has_backing:
                blo, bhi = _disc(qpar, qper, backing)
                out[q, 1] += _overlap(blo, bhi, -half, half) - disc
                olo, ohi = blo, bhi
            for j in range(n_links):
                a, z = _strip(qpar, qper, ed[j], ex[j], nd[j], nx[j], widths[j])
                a = max(a, -half)
                z = max(min(z, half), a)
                slo[j], shi[j] = a, z
            for j in range(n_links):
                out[q, first_link + j] += shi[j] - slo[j] - _overlap(slo[j], shi[j], olo, ohi)
            # where links overlap each other (near the joint, or legs folded together), each
            # gets half
            for i in range(n_links):
                for j in range(i + 1, n_links):
                    lo2 = max(slo[i], slo[j])
                    hi2 = max(min(shi[i], shi[j]), lo2)
                    both = 0.5 * (hi2 - lo2 - _overlap(lo2, hi2, olo, ohi))
                    out[q, first_link + i] -= both
                    out[q, first_link + j] -= both
            for j in range(n_edges):      # under the marker (or its backing) and the links
                a, z = _half_plane(qpar, qper, em[j], nm[j], edges[j, 2])
                a = max(a, -half)
                z = max(min(z, half), a)
                seen = z - a - _overlap(a, z, olo, ohi)
                for i in range(n_links):
                    seen -= _overlap(a, z, slo[i], shi[i]) - \
                        _overlap(max(a, slo[i]), min(z, shi[i]), olo, ohi)
                out[q, first_edge + j] += max(seen, 0.0)
        for c in range(out.shape[1]):
            out[q, c] *= scale / k


@njit(cache=True, nogil=True)
def window_pixels(img, ox, oy, x, y, e0, e1, b, reach, others):
    """The pixels of the crop ``img`` (``(x, y)`` at ``(ox, oy)`` in it) within ``reach`` of
    the smear segment (``b`` long along ``(e0, e1)``, centred on ``(x, y)``) and not within
    the clearance of any of ``others`` (rows ``(x, y, clearance)``): their frame coordinates
    and values ``(px, py, z)``, row by row."""
    h, w = img.shape
    px, py, z = np.empty(h * w), np.empty(h * w), np.empty(h * w)
    n = 0
    for row in range(h):
        for col in range(w):
            qx, qy = (col - ox) + x, (row - oy) + y
            t = min(max((qx - x) * e0 + (qy - y) * e1, -0.5 * b), 0.5 * b)
            keep = np.hypot(qx - x - t * e0, qy - y - t * e1) <= reach
            for k in range(others.shape[0]):
                keep = keep and np.hypot(qx - others[k, 0], qy - others[k, 1]) > others[k, 2]
            if keep:
                px[n], py[n], z[n] = qx, qy, img[row, col]
                n += 1
    return px[:n].copy(), py[:n].copy(), z[:n].copy()


@njit(cache=True, nogil=True)
def fit_levels(px, py, z, ground, cx, cy, b, e0, e1, radius, backing, dirs, widths, edges):
    """For each of the ``P`` sets ``(cx[p], cy[p], b[p])``: the levels of the ground columns
    (``ground``, ``(m, N)``: each multiplied by the ground's uncovered fraction) and of the
    layers, by linear least squares over the ``N`` pixels ``(px, py)`` with values ``z``.
    Returns the residuals ``(P, N)`` and the levels ``(P, m + layers)``."""
    n_pix = len(px)
    m = ground.shape[0]
    n_layers = 1 + (1 if backing > 0.0 else 0) + len(widths) + len(edges)
    k = m + n_layers
    n_sets = len(cx)
    res = np.empty((n_sets, n_pix))
    levels = np.empty((n_sets, k))
    w = np.empty((n_pix, n_layers))
    A = np.empty((n_pix, k))
    for p in range(n_sets):
        _weights(px, py, cx[p], cy[p], e0, e1, b[p], radius, backing, dirs, widths, edges, w)
        for q in range(n_pix):
            covered = 0.0
            for c in range(n_layers):
                covered += w[q, c]
                A[q, m + c] = w[q, c]
            for g in range(m):
                A[q, g] = (1.0 - covered) * ground[g, q]
        normal = A.T @ A
        trace = 0.0
        for c in range(k):
            trace += normal[c, c]
        for c in range(k):   # a layer that misses every pixel (a link out of the window)
            normal[c, c] += 1e-9 * trace
        lv = np.linalg.solve(normal, A.T @ z)
        levels[p] = lv
        res[p] = z - A @ lv
    return res, levels


STEPS = np.array([0.05, 0.05, 0.1])
"""The forward-difference steps of :func:`gauss_newton`: the centre's x and y, the smear's
length (px)."""
SETTLED_PX = 5e-3
""":func:`gauss_newton` stops once a step moves the centre by less than this (px)."""
MOVING_PX = 0.05
"""After its iterations :func:`gauss_newton` goes on while each step moves the centre by at
least this (px) and less than the step before (a fit still converging from a start far off:
a marker whose velocity jumped, so its prediction and its smear were short), ..."""
LONGER = 3
"""... for up to this many times its iterations."""


@njit(cache=True, nogil=True)
def gauss_newton(px, py, z, ground, p, free, iterations, x, y, wander, e0, e1, radius,
                 backing, dirs, widths, edges):
    """Gauss–Newton on the centre ``p[:2]`` and, with ``free == 3``, the smear length
    ``p[2]`` (``p`` is updated in place; the length stays at least 0), from ``(x, y)``: each
    step's Jacobian by forward differences of :data:`STEPS`, the unnudged set and the nudged
    ones evaluated as one batch of :func:`fit_levels`; ``iterations`` steps (at least one),
    and more while the steps still shrink and are large (:data:`MOVING_PX`, at most
    :data:`LONGER` times as many), until one moves the centre by less than
    :data:`SETTLED_PX`. Returns ``(ok,
    residuals, levels)`` of the last unnudged evaluation (made before the last step); ``ok``
    is false if the centre wandered more than ``wander`` px from ``(x, y)``."""
    n_sets = free + 1
    n_pix = len(z)
    cx, cy, b = np.empty(n_sets), np.empty(n_sets), np.empty(n_sets)
    jac = np.empty((n_pix, free))
    rcond = np.finfo(np.float64).eps * max(n_pix, free)     # as numpy's rcond=None
    res, levels = np.empty((n_sets, n_pix)), np.empty((n_sets, 1))
    last = math.inf
    for it in range(1, LONGER * max(iterations, 1) + 1):   # (res, levels above type them)
        cx[:], cy[:], b[:] = p[0], p[1], p[2]
        cx[1] += STEPS[0]
        cy[2] += STEPS[1]
        if free == 3:
            b[3] += STEPS[2]
        res, levels = fit_levels(px, py, z, ground, cx, cy, b, e0, e1, radius, backing, dirs,
                                 widths, edges)
        for j in range(free):
            jac[:, j] = (res[j + 1] - res[0]) / STEPS[j]
        delta = np.linalg.lstsq(jac, -res[0], rcond)[0]
        for j in range(free):
            p[j] += delta[j]
        p[2] = max(p[2], 0.0)
        if math.hypot(p[0] - x, p[1] - y) > wander:
            return False, res[0], levels[0]
        step = math.hypot(delta[0], delta[1])
        if step < SETTLED_PX:
            break
        if it >= iterations and not (MOVING_PX <= step < last):
            break
        last = step
    return True, res[0], levels[0]
