"""How the tracker's marker centre compares with the plain centres of the same patches.

    python benchmarks/markers.py [--patches N]

Draws N patches (default 40) of each scene of ``tests/test_markers.py`` — a 6 px marker at a
random sub-pixel position with a pair of knee-like links running into it (darker than the
background, or bright), on a bright ground line, and smeared by 1.5 radii into bright links —
with noise σ = 2, and measures each from 0.4 px off its true position with:

* ``pipeline.markers.centre.measure_marker`` (this project: the edges, or the layer model for a
  long smear);
* a grey-weighted centroid (weights above the surround's mean + 2.5 σ, in a disc 2 px wider
  than the marker);
* the centroid of the Otsu-thresholded blob (the largest connected component).

Prints the RMS and largest error against the (exposure-averaged) truth per scene and the mean
time per measurement.
"""

from __future__ import annotations

import argparse
import math
import time

import cv2
import numpy as np

from _record import record

from pipeline.markers import centre as mk
from pipeline.synthetic.footage import PATCH_SIZE as SIZE, marker_patch as patch

R = 6.0
NOISE = 2.0
SCENES = {
    "dark links": dict(link=60.0, link_width=R),
    "bright links": dict(link=166.0, link_width=R),
    "ground line": dict(link=60.0, link_width=R, line=(170.0, 4.0)),
    "smear 1.5 r, bright links": dict(link=166.0, link_width=R, smear=1.5 * R),
}


def grey_centroid(img, x, y):
    yy, xx = np.mgrid[:img.shape[0], :img.shape[1]]
    d = np.hypot(xx - x, yy - y)
    ring = img[(d > R + 3) & (d <= R + 6)].astype(float)
    w = np.clip(img - (ring.mean() + 2.5 * NOISE), 0, None) * (d <= R + 2)
    return float((w * xx).sum() / w.sum()), float((w * yy).sum() / w.sum())


def otsu_centroid(img, x, y):
    _, mask = cv2.threshold(img, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    _, _, stats, cents = cv2.connectedComponentsWithStats(mask)
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return float(cents[k][0]), float(cents[k][1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patches", type=int, default=40, help="patches per scene")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    cases = {}
    for name, kw in SCENES.items():
        kw = dict(kw)
        b = kw.pop("smear", 0.0)
        rows = []
        for _ in range(args.patches):
            cx, cy = (SIZE / 2 + rng.uniform(-0.5, 0.5) for _ in "xy")
            a = rng.uniform(0, 2 * math.pi)
            smear = (b * math.cos(a), b * math.sin(a))
            img, dirs = patch(cx, cy, r=R, rng=rng, smear=smear, noise=NOISE, **kw)
            rows.append((img, dirs, smear, cx, cy))
        cases[name] = rows

    def this_project(img, dirs, smear, x, y):
        look = mk.MarkerLook(R, 1, 133.0, (R, R), None)
        c = mk.measure_marker(img, x, y, look=look, noise=NOISE, smear=smear, links=dirs)
        return (math.nan, math.nan) if c is None else (c.x, c.y)

    methods = {
        "markers.centre.measure_marker (this project)": this_project,
        "grey-weighted centroid": lambda img, dirs, smear, x, y: grey_centroid(img, x, y),
        "Otsu blob centroid": lambda img, dirs, smear, x, y: otsu_centroid(img, x, y),
    }
    this_project(*cases["dark links"][0][:3], 48.0, 48.0)   # compile the kernels first
    print(f"{'RMS / largest error (px)':40}" + "".join(f"{n:>28}" for n in SCENES)
          + f"{'µs/marker':>11}")
    for label, fn in methods.items():
        cells, elapsed, count = [], 0.0, 0
        for rows in cases.values():
            err = []
            for img, dirs, smear, cx, cy in rows:
                start = time.perf_counter()
                x, y = fn(img, dirs, smear, cx + 0.4, cy - 0.3)
                elapsed += time.perf_counter() - start
                count += 1
                err.append(math.hypot(x - cx, y - cy))
            err = np.array(err)
            cells.append(f"{np.sqrt(np.mean(err ** 2)):.3f} / {err.max():.3f}")
        print(f"{label:40}" + "".join(f"{c:>28}" for c in cells)
              + f"{1e6 * elapsed / count:11.0f}")


if __name__ == "__main__":
    record(main)
