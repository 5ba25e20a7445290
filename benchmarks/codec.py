"""How much of a lossy scene's marker error its codec made: scenes of the matrix through their
lossy codecs against the same frames written losslessly.

    python benchmarks/codec.py [--seeds 0 1 2 3 4] [--kinds KIND ...]

For each scene of the kinds named (default: "colour, hue only" and "tiny markers, high CRF",
the matrix's looks made to stress a codec) of each seed whose codec is lossy, the scene is
rendered twice from the same frames: through its codec and losslessly (FFV1). Both are
analysed as ``analyse`` does, and for each the tracker's marker errors are printed (RMS over
the still frames and the moving ones, against the exposure-averaged truth, as
``benchmarks/accuracy.py``). Beside them, how far the codec itself moved each marker's image:
the shift that best registers the lossy frame's window about the marker (its radius and 3 px
more) on the lossless frame's, both made grey as the tracker reads the lossy clip (its luma,
or the projection of colour it chose), least squares with a gain and an offset (the lossless
window shifted by cubic splines). A tracker reads only the lossy
frame, so the codec's shift is an error no measurement of it can take back: where it is as
large as the tracker's error through the codec, the codec made that error.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import ndimage, optimize

from _record import record

from pipeline.frames.video import open_video
from pipeline.synthetic.scenes import FLIGHT_FRAMES_JUDGED, SceneCase, evaluate, scene_matrix
from pipeline.tracking import Tracking

STRESSED = ("colour, hue only", "tiny markers, high CRF")
MARGIN_PX = 3.0           # the window's reach beyond the marker's radius


def tracked_projection(path: Path):
    """The projection of colour the tracker reads ``path`` in (``None``: its luma)."""
    with open_video(path) as source:
        Tracking(source)
        return source.projection


def grey_frames(path: Path, projection):
    """Each frame of ``path`` as float, made grey by ``projection`` (the tracker's)."""
    with open_video(path) as source:
        if source.has_colour:
            source.projection = projection
        for _, frame in source.frames():
            yield np.asarray(frame, np.float64)


def registration_shift(lossy: np.ndarray, lossless: np.ndarray, x: float, y: float,
                       radius: float) -> float:
    """How far (px) the lossy frame's image of the marker at ``(x, y)`` lies from the lossless
    frame's (grey both): the shift of the lossless window that, with a gain and an offset,
    best fits the lossy one (least squares)."""
    half = int(math.ceil(radius + MARGIN_PX))
    ix, iy = int(round(x)), int(round(y))
    pad = half + 3
    h, w = lossless.shape[:2]
    if not (pad <= ix < w - pad and pad <= iy < h - pad):
        return math.nan
    big = lossless[iy - pad:iy + pad + 1, ix - pad:ix + pad + 1]
    target = lossy[iy - half:iy + half + 1, ix - half:ix + half + 1]
    inner = slice(pad - half, pad + half + 1)

    want = target.ravel()

    def residual(shift):
        moved = ndimage.shift(big, (shift[1], shift[0]), order=3,
                              mode="nearest")[inner, inner].ravel()
        design = np.stack([moved, np.ones_like(moved)], axis=1)
        return design @ np.linalg.lstsq(design, want, rcond=None)[0] - want

    fit = optimize.least_squares(residual, np.zeros(2), diff_step=1e-3, x_scale=0.1)
    return float(math.hypot(*fit.x))


def codec_shifts(case: SceneCase, lossy: Path, lossless: Path, folder: Path):
    """The codec's shifts of the markers' images (px), over the still frames and the moving
    ones."""
    rows = pd.read_csv(folder / f"{case.name}.truth.csv")
    phase = rows["phase"].to_numpy()
    moving = phase == "acceleration"
    moving[np.flatnonzero(phase == "flight")[:FLIGHT_FRAMES_JUDGED]] = True
    radius = 0.5 * case.scene.marker_diameter_px
    projection = tracked_projection(lossy)
    still, moved = [], []
    for i, (a, b) in enumerate(zip(grey_frames(lossy, projection),
                                   grey_frames(lossless, projection))):
        if i >= len(rows) or not (phase[i] == "hold" or moving[i]):
            continue
        for j in "BADF":
            d = registration_shift(a, b, rows[f"{j}_x_px_exp"][i], rows[f"{j}_y_px_exp"][i],
                                   radius)
            (still if phase[i] == "hold" else moved).append(d)
    return rms(still), rms(moved)


def rms(values) -> float:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v * v))) if len(v) else math.nan


def measure(args):
    """The lossy scene and its lossless twin analysed, and the codec's shifts."""
    seed, case, folder = args
    folder = Path(folder) / f"seed{seed}" / case.name
    folder.mkdir(parents=True, exist_ok=True)
    twin = replace(case, name=f"{case.name}_lossless", codec="FFV1")
    lossy, lossless = evaluate(case, folder), evaluate(twin, folder)
    shifts = codec_shifts(case, folder / f"{case.name}{case.suffix}",
                          folder / f"{twin.name}{twin.suffix}", folder)
    return lossy, lossless, shifts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--kinds", nargs="+", default=list(STRESSED))
    args = ap.parse_args()
    cases = [(seed, c) for seed in args.seeds for c in scene_matrix(seed=seed)
             if c.kind in args.kinds and c.codec != "FFV1"]
    print("marker errors (px RMS, still / moving): the tracker through the codec, the tracker "
          "on the same frames lossless, and the codec's own shift of the markers' images "
          "(lossy registered on lossless); targets 0.05 / 0.15")
    print(f"{'seed':>4} {'scene':32}{'codec':>12}{'markers':>9}{'through codec':>16}"
          f"{'lossless':>16}{'codec shift':>16}")
    with tempfile.TemporaryDirectory() as folder, ProcessPoolExecutor(2) as pool:
        done = pool.map(measure, [(seed, c, folder) for seed, c in cases])
        for (seed, case), (lossy, lossless, shifts) in zip(cases, done):
            codec = case.codec if case.codec == "mp4v" else f"{case.codec} {case.crf}"
            size = f"{case.scene.marker_diameter_px:.0f} px"
            cells = [f"{lossy.still_rms_px:.3f} / {lossy.moving_rms_px:.3f}",
                     f"{lossless.still_rms_px:.3f} / {lossless.moving_rms_px:.3f}",
                     f"{shifts[0]:.3f} / {shifts[1]:.3f}"]
            print(f"{seed:>4} {case.name + ' ' + case.kind:32}{codec:>12}{size:>9}"
                  + "".join(f"{c:>16}" for c in cells))


if __name__ == "__main__":
    record(main)
