"""A batch of trials with 1 job against 2 jobs (parallel processes) on this machine.

    python benchmarks/batch.py [--keep DIR] [--trials N] [--runs R]

Renders N trials (640×480, 1 ms blur, about 200 frames each; kept in DIR), then analyses the
whole batch with ``--jobs 1`` and ``--jobs 2`` alternately, R times each (results discarded,
``force``: nothing reused), and prints the best wall times and their ratio (target: 2 jobs at
least 1.7× faster on a 2-core machine).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

from _record import record

from pipeline.batch import run_trials
from pipeline.manifest import trials_from_videos
from pipeline.robot import load_robot
from pipeline.synthetic.clips import render_trial
from pipeline.synthetic.raster import Sensor, default_camera


def make_clips(folder: Path, n: int) -> list[Path]:
    spec = load_robot()
    cam = default_camera(640, 480, scale_px_per_m=500.0)
    clips = []
    for k in range(n):
        path = folder / f"trial{k:02d}.mp4"
        if not path.exists():
            render_trial(spec, path, camera=cam, sensor=Sensor(exposure_s=1e-3), seed=k,
                         charged_angle_rad=math.radians(24.0 + 0.4 * k), flight_frames=120,
                         codec="mp4v")
        clips.append(path)
    return clips


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, default=None, help="folder to keep the clips in")
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--runs", type=int, default=2)
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory()
    folder = args.keep or Path(tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    trials = trials_from_videos(make_clips(folder, args.trials), fps=1000.0)
    times: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(args.runs):
        for jobs in (1, 2):
            out = Path(tmp.name) / f"out{jobs}"
            start = time.perf_counter()
            outcomes = run_trials(trials, out, jobs=jobs, force=True)
            times[jobs].append(time.perf_counter() - start)
            assert all(o.status == "ok" for o in outcomes), [o.error for o in outcomes]
    one, two = min(times[1]), min(times[2])
    print(f"{args.trials} trials (640x480, ~200 frames each), {os.cpu_count()} cores, best of "
          f"{args.runs} alternating runs")
    print(f"1 job : {one:7.2f} s  ({one / args.trials:.2f} s per trial)")
    print(f"2 jobs: {two:7.2f} s")
    print(f"speed-up 2 jobs / 1 job: {one / two:.2f}x (target >= 1.7)")


if __name__ == "__main__":
    record(main)
