"""`analyse` against plain decoding of the same 1000-frame 1280×800 clip.

    python benchmarks/analyse.py [--keep DIR] [--runs N]

Prints, from one run: plain decoding frames/s (the project's fastest reader, frames
discarded), the time of the whole analysis of the clip (tracking, calibration, kinematics,
model fit, figures and report written) and their ratio (target <= 2), best of N alternating
runs; and, for information, the `analyse` command's wall time including interpreter start-up.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _plain import plain_decoding
from _record import record

from pipeline.analysis import analyse_video
from pipeline.frames.video import available_backends
from pipeline.report.trial import write_trial
from pipeline.robot import load_robot
from pipeline.synthetic.clips import render_trial
from pipeline.synthetic.raster import Sensor, default_camera


def make_clip(path: Path, codec: str) -> None:
    if not path.exists():
        render_trial(load_robot(), path, camera=default_camera(1280, 800, scale_px_per_m=420.0),
                     sensor=Sensor(exposure_s=1e-3), n_frames=1000, seed=11, codec=codec)


def analyse_once(clip: Path, out: Path, spec) -> float:
    """The analysis as ``analyse VIDEO`` runs it, figures and report written."""
    start = time.perf_counter()
    result = analyse_video(clip, spec=spec)
    write_trial(result, out)
    return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, default=None, help="folder to keep the clip in")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory()
    folder = args.keep or Path(tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    spec = load_robot()
    print(f"1280x800, 1000 frames, 1 ms blur; reader: {available_backends()[0]}; best of "
          f"{args.runs} alternating runs")
    print(f"{'codec':28}{'decode s':>10}{'frames/s':>10}{'analyse s':>11}{'ratio':>8}"
          f"{'command s':>11}")
    for codec, label in (("mp4v", "MPEG-4 part 2 (mp4v)"), ("x264", "H.264, CRF 10, grain")):
        clip = folder / f"analyse_bench_{codec}.mp4"
        make_clip(clip, codec)
        decode, analyse = [], []
        for _ in range(args.runs):
            n, seconds = plain_decoding(clip)
            decode.append(seconds)
            analyse.append(analyse_once(clip, Path(tmp.name) / "out", spec))
        d, a = min(decode), min(analyse)
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pipeline.cli", str(clip), "--out",
                        str(Path(tmp.name) / "cli")], check=True, capture_output=True)
        cmd = time.perf_counter() - start
        print(f"{label:28}{d:10.3f}{n / d:10.0f}{a:11.3f}{a / d:8.2f}{cmd:11.3f}")
    print("analyse: tracking, calibration, kinematics, model fit, figures and report written; "
          "command: the analyse command with interpreter start-up and imports (target: "
          "ratio <= 2)")


if __name__ == "__main__":
    record(main)
