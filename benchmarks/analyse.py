"""Seconds to a result: `analyse` on the demonstrator sample, split by stage, and against
plain decoding of the same 1000-frame 1280×800 clip.

    python benchmarks/analyse.py [--keep DIR] [--runs N]

Prints, from one run: the command `analyse sample_videos/demonstrator.mp4` warm (the median
of N runs; target <= 3 s), its first run with no compiled kernels cached, as after a fresh
install (target <= 15 s), and `analyse --help` (target <= 0.3 s); the warm run's split by
stage (interpreter and imports, then each stage of :mod:`pipeline.progress`); then plain
decoding frames/s of the big clip (the project's fastest reader, frames discarded), the time
of the whole analysis of it (tracking, calibration, kinematics, model fit, figures and report
written) and their ratio (target <= 2), best of N alternating runs, and the command's wall
time on it.
"""

from __future__ import annotations

import argparse
import os
import statistics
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


ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_videos" / "demonstrator.mp4"
COMMAND = [sys.executable, "-m", "pipeline.cli"]

STAGE_PROBE = """
import sys, time
t0 = time.perf_counter()
from pathlib import Path
import pipeline.cli
from pipeline import progress
from pipeline.trial import Trial, TrialOptions, analyse_trial
marks = [("imports", t0)]
with progress.listening(lambda name: marks.append((name, time.perf_counter()))):
    analyse_trial(Trial(Path(sys.argv[1]), "demonstrator"), TrialOptions(), Path(sys.argv[2]))
marks.append(("end", time.perf_counter()))
print(";".join(f"{name}={end - begin:.2f}" for (name, begin), (_, end) in zip(marks,
                                                                           marks[1:])))
"""


def wall(args: list[str], env: dict | None = None) -> float:
    start = time.perf_counter()
    subprocess.run(args, check=True, capture_output=True, env=env, cwd=ROOT)
    return time.perf_counter() - start


def sample_seconds(runs: int, out: Path) -> None:
    """The demonstrator sample: warm, first run, help, and the warm split by stage."""
    warm = [wall(COMMAND + [str(SAMPLE), "--out", str(out / f"w{i}")]) for i in range(runs)]
    with tempfile.TemporaryDirectory() as cache:
        first = wall(COMMAND + [str(SAMPLE), "--out", str(out / "first")],
                     env={**os.environ, "NUMBA_CACHE_DIR": cache})
    helps = [wall(COMMAND + ["--help"]) for _ in range(runs)]
    split = subprocess.run([sys.executable, "-c", STAGE_PROBE, str(SAMPLE), str(out / "s")],
                           check=True, capture_output=True, text=True,
                           cwd=ROOT).stdout.strip().split(";")
    print(f"analyse sample_videos/demonstrator.mp4 (114 frames, 400x480), median of {runs}:")
    print(f"  warm {statistics.median(warm):.2f} s (target <= 3 s); first run, no compiled "
          f"kernels cached {first:.2f} s (target <= 15 s); analyse --help "
          f"{statistics.median(helps):.2f} s (target <= 0.3 s)")
    print("  the warm run by stage (s): " + ", ".join(p.replace("=", " ") for p in split)
          + " (and the interpreter's start)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, default=None, help="folder to keep the clip in")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory()
    folder = args.keep or Path(tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    spec = load_robot()
    sample_seconds(args.runs, Path(tmp.name) / "sample")
    print()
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
