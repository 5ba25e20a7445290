"""Which subpixel centre is best: background-subtracted centroid, 2-D Gaussian fit, or the
centroid of a binary blob (thresholded, connected component)?

    python benchmarks/markers.py

Renders the demonstrator (noise σ = 2, 640×480, 12 px markers) without and with 1 ms exposure
blur, measures every marker from 0.5 px off its true position with each method, and prints
the RMS error against the truth (exposure-averaged for the blurred frames) and the time per
measurement. The centroid runs twice: as the tracker uses it, and with its window moved
whenever the estimate's nearest pixel changes.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from pipeline import columns as col, markers
from pipeline.markers import measure
from pipeline.render import FrameRenderer, Sensor, default_camera, trial_motion
from pipeline.robot import load_robot


def binary_centroid(frame, x, y, radius):
    half = int(radius * 2)
    x0, y0 = int(round(x)) - half, int(round(y)) - half
    patch = frame[y0:y0 + 2 * half + 1, x0:x0 + 2 * half + 1]
    _, mask = cv2.threshold(patch, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    n, labels, stats, cents = cv2.connectedComponentsWithStats(mask)
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return x0 + cents[k][0], y0 + cents[k][1]


def nearest_pixel_window(frame, x, y):
    """The centroid with its window moved whenever the estimate's nearest pixel changes (a
    tolerance of half a pixel instead of ``CENTRE_TOLERANCE_PX``)."""
    kept = markers.CENTRE_TOLERANCE_PX
    markers.CENTRE_TOLERANCE_PX = 0.5
    try:
        return measure(frame, x, y, radius=6.0, polarity=1, noise=2.0, blur_px=3.0)[:2]
    finally:
        markers.CENTRE_TOLERANCE_PX = kept


def main() -> None:
    spec = load_robot()
    motion = trial_motion(spec, charged_angle_rad=math.radians(25), release_time_s=0.03037,
                          end_time_s=0.2)
    cam = default_camera()
    print(f"{'':30}{'static RMS px':>15}{'blurred RMS px':>16}{'µs/marker':>11}")
    methods = {
        "centroid (this project)": lambda f, x, y: measure(f, x, y, radius=6.0, polarity=1,
                                                            noise=2.0, blur_px=3.0)[:2],
        "centroid, window on nearest px": nearest_pixel_window,
        "2-D Gaussian fit": lambda f, x, y: measure(f, x, y, radius=6.0, polarity=1, noise=2.0,
                                                     blur_px=3.0, method="gaussian")[:2],
        "binary blob centroid": lambda f, x, y: binary_centroid(f, x, y, 6.0),
    }
    frames = {}
    for label, exposure, idx in (("static", 0.0, range(0, 30)),
                                 ("blurred", 1e-3, range(31, 78))):
        r = FrameRenderer(motion, cam, sensor=Sensor(noise_sigma=2.0, exposure_s=exposure),
                          seed=2)
        frames[label] = [r.render(i) for i in idx]
    for name, fn in methods.items():
        res, elapsed, count = {}, 0.0, 0
        for label, suffix in (("static", ""), ("blurred", "_exp")):
            err = []
            for img, row in frames[label]:
                for j in col.JOINTS:
                    tx, ty = row[f"{j}_x_px{suffix}"], row[f"{j}_y_px{suffix}"]
                    start = time.perf_counter()
                    x, y = fn(img, tx + 0.4, ty - 0.3)
                    elapsed += time.perf_counter() - start
                    count += 1
                    err.append(math.hypot(x - tx, y - ty))
            res[label] = math.sqrt(np.mean(np.square(err)))
        print(f"{name:30}{res['static']:15.4f}{res['blurred']:16.4f}"
              f"{1e6 * elapsed / count:11.1f}")


if __name__ == "__main__":
    main()
