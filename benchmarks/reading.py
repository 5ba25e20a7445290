"""Reading speed of each file format against the time to read its bytes.

    python benchmarks/reading.py [--frames N] [--repeats R]

One rendered trial (640×480, 12 significant bits, noise σ = 2 of 255) written as: a folder of
16-bit TIFFs, FFV1 (gray12le) in .mkv, Photron MRAW 12-bit packed and 16-bit (with a .cihx),
and, at 8 bits, H.264 (.mp4) and a folder of PNGs; and the shipped real Phantom recording
(tests/data/phantom/cine_781.cine, 15 frames of 256×256). For each: the file's size, the time
to stream every frame through ``open_video`` (the analysis' reader) and the time to read the
same bytes from the page cache (both warm, the best of R runs, side by side in one run), and
their ratio.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from _record import record

from pipeline.frames.video import open_video
from pipeline.robot import load_robot
from pipeline.synthetic.clips import render_trial
from pipeline.synthetic.footage import CIHX, write_mraw
from pipeline.synthetic.raster import Sensor

REPO = Path(__file__).resolve().parents[1]


def files_of(path: Path) -> list[Path]:
    if path.is_dir():
        return sorted(p for p in path.iterdir() if p.is_file())
    if path.suffix == ".cihx":
        return [path, path.with_suffix(".mraw")]
    return [path]


def best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def read_bytes(files: list[Path]) -> None:
    for f in files:
        with open(f, "rb") as fh:
            while fh.read(1 << 22):
                pass


def stream(path: Path, backend: str) -> int:
    with open_video(path, fps=1000 if path.suffix not in (".cihx", ".cine") else None,
                    backend=backend) as v:
        n = 0
        for _, frame in v.frames():
            n += 1
        return n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    spec = load_robot()
    tmp = Path(tempfile.mkdtemp(prefix="reading-"))
    try:
        deep = Sensor(bit_depth=12, exposure_s=1e-3)
        render_trial(spec, tmp / "tiff", sensor=deep, n_frames=args.frames, seed=1)
        render_trial(spec, tmp / "ffv1.mkv", sensor=deep, n_frames=args.frames, seed=1)
        render_trial(spec, tmp / "h264.mp4", sensor=Sensor(exposure_s=1e-3),
                     n_frames=args.frames, seed=1)
        render_trial(spec, tmp / "png", sensor=Sensor(exposure_s=1e-3), n_frames=args.frames,
                     seed=1)
        with open_video(tmp / "tiff") as v:
            frames = np.stack([f.copy() for _, f in v.frames()])
        n, h, w = frames.shape
        for name, bits in (("mraw12", 12), ("mraw16", 16)):
            header = CIHX.format(w=w, h=h, n=n, fps=1000, reciprocal=1000, ns=1000000)
            header = header.replace("<bit>12</bit>", f"<bit>{bits}</bit>")
            (tmp / f"{name}.cihx").write_text(header)
            write_mraw(frames, tmp / f"{name}.mraw", bits)
        cases = [("16-bit TIFF folder (tifffile)", tmp / "tiff", "auto"),
                 ("FFV1 gray12le .mkv (PyAV)", tmp / "ffv1.mkv", "pyav"),
                 ("MRAW 12-bit packed (pyMRAW)", tmp / "mraw12.cihx", "auto"),
                 ("MRAW 16-bit (pyMRAW header)", tmp / "mraw16.cihx", "auto"),
                 ("Phantom cine, real, 15 frames (pims)",
                  REPO / "tests" / "data" / "phantom" / "cine_781.cine", "auto"),
                 ("8-bit H.264 .mp4 (PyAV)", tmp / "h264.mp4", "pyav"),
                 ("8-bit H.264 .mp4 (OpenCV)", tmp / "h264.mp4", "opencv"),
                 ("8-bit PNG folder (OpenCV)", tmp / "png", "auto")]
        print(f"{'format':<38} {'MB':>7} {'frames':>6} {'frames/s':>9} {'bytes ms':>9} "
              f"{'frames ms':>10} {'ratio':>7}")
        for label, path, backend in cases:
            files = files_of(path)
            size = sum(f.stat().st_size for f in files) / 1e6
            read_bytes(files)                                   # into the page cache
            count = stream(path, backend)
            t_bytes = best(lambda: read_bytes(files), args.repeats)
            t_frames = best(lambda: stream(path, backend), args.repeats)
            print(f"{label:<38} {size:7.1f} {count:6d} {count / t_frames:9.0f} "
                  f"{t_bytes * 1e3:9.1f} {t_frames * 1e3:10.1f} {t_frames / t_bytes:7.1f}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    record(main)
