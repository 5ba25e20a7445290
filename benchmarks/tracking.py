"""Tracking speed and accuracy on a rendered 1280×800, 1000-frame clip.

    python benchmarks/tracking.py [--frames N] [--runs N] [--memory] [--keep DIR]

Prints, from one run, for the clip encoded as MPEG-4 part 2 (cheap to decode: the hard case
for the ratio) and as H.264 at CRF 10 (what ``analyse render`` writes; costly to decode):
plain decoding frames/s (the project's fastest reader, frames discarded), tracking frames/s
(decoding included), their ratio (of the best runs), and the median and range of each run's
own ratio; the median and range of the same ratio for the tracker's reader alone (its
read-ahead thread, frames discarded: how far the machine's load moves the ratio with no
tracking at all); the tracking time per frame of a clip of bare markers in colour (standing
out in hue only, read through a projection of their colour) against the same scene's in grey
(their best runs' ratio, and the median and range of each run's); the same for a clip of
quadrant markers against its twin with discs;
then trackpy.locate's frames/s and RMS error on the same frames beside ours (if
trackpy is installed); then the tracker's own cost per frame on frames decoded beforehand (up
to 1000 held in memory: wall and CPU time, best runs) and how much of it is its setup, and the
best ratio the CPU allows:
plain decoding's CPU time per frame (every thread's) and the tracker's, shared perfectly over
the machine's cores, against plain decoding's wall time; the tracker's CPU time per frame over
plain decoding's (both CPU times: another process's load moves wall times far more); then the
CPU time per frame the
fastest tracking run took, every thread's (decoder, read-ahead, tracker: more than the two
alone where they slow each other down), and how busy it kept the cores. With ``--memory`` it
also tracks a 1,000-frame and a 10,000-frame clip in fresh processes and prints their peak
resident memory.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from _plain import plain_decoding
from _record import record

from pipeline.frames.source import VideoSource
from pipeline.frames.video import available_backends, open_video
from pipeline.robot import load_robot
from pipeline.synthetic.clips import render_trial
from pipeline.synthetic.raster import Scene, Sensor, default_camera
from pipeline.tracking import Tracking, track

SCALE_PX_PER_M = 420.0  # the whole jump stays in view at 1280×800


CODECS = (("mp4v", "MPEG-4 part 2 (mp4v)"), ("x264", "H.264, CRF 10, grain"))


def make_clip(path: Path, n_frames: int, codec: str = "mp4v") -> None:
    if path.exists():
        return
    render_trial(load_robot(), path, camera=default_camera(1280, 800,
                                                           scale_px_per_m=SCALE_PX_PER_M),
                 sensor=Sensor(exposure_s=1e-3), scene=Scene(), n_frames=n_frames, seed=11,
                 codec=codec)


COLOURS_BGR = ((60.0, 180.0, 95.0), (150.0, 140.0, 125.0), (105.0, 150.0, 180.0))
"""Green markers on grey-blue links before a warm wall: they differ in hue, hardly in luma."""


def make_colour_clip(path: Path, n_frames: int, colour: bool = True) -> None:
    """The trial of :func:`make_clip` (mp4v) with bare markers on their links, in colour
    (its markers standing out in hue only) or, ``colour=False``, its grey twin (the same
    scene with grey levels: light markers, dark links)."""
    if path.exists():
        return
    render_trial(load_robot(), path, camera=default_camera(1280, 800,
                                                           scale_px_per_m=SCALE_PX_PER_M),
                 sensor=Sensor(exposure_s=1e-3, colour=colour),
                 scene=Scene(colours_bgr=COLOURS_BGR, backing_ratio=1.0, link_width_ratio=0.5,
                             ground="line"),
                 n_frames=n_frames, seed=11, codec="mp4v")


def make_quadrant_clip(path: Path, n_frames: int, quadrant: bool = True) -> None:
    """The trial of :func:`make_clip` (mp4v) with 20 px quadrant (black and white checker)
    markers, or, ``quadrant=False``, its twin with discs."""
    if path.exists():
        return
    render_trial(load_robot(), path, camera=default_camera(1280, 800,
                                                           scale_px_per_m=SCALE_PX_PER_M),
                 sensor=Sensor(exposure_s=1e-3),
                 scene=Scene(quadrant_markers=quadrant, marker_diameter_px=20.0,
                             backing_ratio=0.0, light_markers=False, link_level=0.4),
                 n_frames=n_frames, seed=11, codec="mp4v")


def side_by_side(first: Path, second: Path, runs: int) -> tuple[float, float, np.ndarray]:
    """The best tracking times of two clips run in turn (s), and each run's second over its
    first, sorted."""
    seconds = tracking_seconds([first, second], runs)
    best = seconds.min(axis=0)
    return float(best[0]), float(best[1]), np.sort(seconds[:, 1] / seconds[:, 0])


def tracking_seconds(clips: list[Path], runs: int) -> np.ndarray:
    """Each run's tracking time (decoding included) of each clip, ``(runs, clips)``: the
    clips run in turn."""
    seconds = np.zeros((runs, len(clips)))
    for r in range(runs):
        for k, clip in enumerate(clips):
            with open_video(clip) as src:
                start = time.perf_counter()
                track(src)
                seconds[r, k] = time.perf_counter() - start
    return seconds


class Speed(NamedTuple):
    decode_fps: float            # plain decoding, best run
    tracking_fps: float          # tracking (decoding included), best run
    median_ratio: float          # of the runs' tracking / decoding
    ratio_range: tuple[float, float]   # the lowest and highest of them
    reader_ratio: float          # median of the runs' reader alone / decoding ...
    reader_range: tuple[float, float]  # ... and their range: the machine's noise, no tracker
    decode_cpu_us: float         # CPU time of plain decoding per frame, every thread's (best)
    tracking_cpu_us: float       # CPU time per frame of the fastest tracking run, every thread's
    tracks: object


def speed(clip: Path, n_frames: int, runs: int) -> Speed:
    """Decoding, the tracker's reader alone and tracking in turn, ``runs`` times each (a shared
    machine is noisy)."""
    decode, reader, tracking, cpu, tracking_cpu = [], [], [], [], []
    for _ in range(runs):
        cpu_start = time.process_time()
        n, seconds = plain_decoding(clip)
        cpu.append((time.process_time() - cpu_start) / n * 1e6)
        decode.append(n / seconds)
        n, seconds = plain_decoding(clip, read_ahead=True)
        reader.append(n / seconds)
        with open_video(clip) as src:
            start, cpu_start = time.perf_counter(), time.process_time()
            tr = track(src)
            tracking.append(n_frames / (time.perf_counter() - start))
            tracking_cpu.append((time.process_time() - cpu_start) / n_frames * 1e6)
    pairs = sorted(b / a for a, b in zip(decode, tracking))
    alone = sorted(b / a for a, b in zip(decode, reader))
    return Speed(max(decode), max(tracking), float(np.median(pairs)), (pairs[0], pairs[-1]),
                 float(np.median(alone)), (alone[0], alone[-1]), min(cpu),
                 tracking_cpu[int(np.argmax(tracking))], tr)


class _InMemory(VideoSource):
    """The frames of a clip held in memory, as a video source (the tracker without decoding)."""

    backend = "memory"

    def __init__(self, clip: Path, n_frames: int) -> None:
        with open_video(clip) as src:
            self.frames_ = [f.copy() for _, f in src.frames(0, n_frames)]
            super().__init__(src.path, src.fps)
            self.width, self.height = src.width, src.height
        self.container_fps, self.claimed_frames = None, len(self.frames_)

    def _decode(self):
        yield from self.frames_


class TrackerAlone(NamedTuple):
    per_frame_us: float          # the whole tracking, per frame (best run, wall)
    cpu_us: float                # its CPU time per frame, every thread's (best run)
    setup_ms: float              # of which finding the robot and its markers' looks (best run)


def tracker_alone(clip: Path, n_frames: int, runs: int) -> TrackerAlone:
    """The tracker's own cost on frames decoded beforehand (best of runs): wall time, and
    the CPU time of this process (which another process's load on the machine moves far
    less)."""
    source = _InMemory(clip, n_frames)
    best, cpu, setup = math.inf, math.inf, math.inf
    for _ in range(runs):
        start, cpu_start = time.perf_counter(), time.process_time()
        tracking = Tracking(source)
        setup = min(setup, time.perf_counter() - start)
        tracking.run()
        best = min(best, time.perf_counter() - start)
        cpu = min(cpu, time.process_time() - cpu_start)
    n = len(source.frames_)
    return TrackerAlone(best / n * 1e6, cpu / n * 1e6, setup * 1e3)


def rms_error(pos: np.ndarray, truth: pd.DataFrame, frames: np.ndarray) -> float:
    err = []
    for k, j in enumerate("BADF"):
        e = np.hypot(pos[frames, k, 0] - truth[f"{j}_x_px_exp"].to_numpy()[frames],
                     pos[frames, k, 1] - truth[f"{j}_y_px_exp"].to_numpy()[frames])
        err.append(e[np.isfinite(e)])
    e = np.concatenate(err)
    return float(np.sqrt(np.mean(e**2)))


def trackpy_run(path: Path, truth: pd.DataFrame, frames: np.ndarray, diameter: int):
    import trackpy

    trackpy.quiet()
    wanted = set(int(i) for i in frames)
    imgs = {i: f.copy() for i, f in open_video(path).frames() if i in wanted}
    pos = np.full((len(truth), 4, 2), np.nan)
    start = time.perf_counter()
    feats = {i: trackpy.locate(imgs[i], diameter, invert=False) for i in frames}
    elapsed = time.perf_counter() - start
    for i, f in feats.items():
        xy = f[["x", "y"]].to_numpy()
        for k, j in enumerate("BADF"):
            t = np.array([truth[f"{j}_x_px_exp"][i], truth[f"{j}_y_px_exp"][i]])
            if len(xy):
                d = np.hypot(*(xy - t).T)
                if d.min() < 3:
                    pos[i, k] = xy[d.argmin()]
    return len(frames) / elapsed, pos


def _status_kb(key: str) -> int:
    """VmRSS / VmHWM of this process (kB); unlike ru_maxrss, VmHWM starts afresh at exec."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def memory_child(path: str) -> None:
    import tracemalloc

    base_kb = _status_kb("VmRSS")
    tracemalloc.start()
    tr = track(open_video(path))
    _, py_peak = tracemalloc.get_traced_memory()
    peak_kb = _status_kb("VmHWM")
    print(f"{tr.n_frames} {peak_kb} {peak_kb - base_kb} {py_peak}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--memory", action="store_true", help="also measure peak memory")
    ap.add_argument("--keep", type=Path, default=None, help="folder to keep rendered clips in")
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory()
    folder = args.keep or Path(tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    backend = available_backends()[0]
    print(f"1280x800, {args.frames} frames, 1 ms blur; reader: {backend}; best of {args.runs} "
          "alternating runs")
    print(f"{'codec':24}{'decode frames/s':>17}{'tracking frames/s':>19}{'ratio':>7}"
          f"{'median ratio':>14}{'runs':>11}  (target: >= 0.6 on mp4v, about 1 on H.264)")
    runs = {}
    for codec, label in CODECS:
        clip = folder / f"bench_{args.frames}_{codec}.mp4"
        make_clip(clip, args.frames, codec)
        sp = speed(clip, args.frames, args.runs)
        print(f"{label:24}{sp.decode_fps:17.0f}{sp.tracking_fps:19.0f}"
              f"{sp.tracking_fps / sp.decode_fps:7.2f}{sp.median_ratio:14.2f}"
              f"{sp.ratio_range[0]:7.2f}–{sp.ratio_range[1]:.2f}")
        runs[codec] = clip, sp
    print("the tracker's reader alone (its read-ahead thread, frames discarded) over plain "
          "decoding, each run's (the machine's noise, with no tracking): "
          + "; ".join(f"{codec} median {sp.reader_ratio:.2f}, runs {sp.reader_range[0]:.2f}–"
                      f"{sp.reader_range[1]:.2f}" for codec, (_, sp) in runs.items()))
    colour = folder / f"bench_{args.frames}_colour.mp4"
    twin = folder / f"bench_{args.frames}_colour_grey.mp4"
    make_colour_clip(colour, args.frames)
    make_colour_clip(twin, args.frames, colour=False)
    grey_s, colour_s, each = side_by_side(twin, colour, args.runs)
    print(f"colour (bare green markers differing in hue only, mp4v): tracking "
          f"{colour_s / args.frames * 1e6:.0f} µs/frame, the same scene in grey "
          f"{grey_s / args.frames * 1e6:.0f}: colour over grey {colour_s / grey_s:.2f} "
          f"(target <= 2; each run's median {np.median(each):.2f}, runs {each[0]:.2f}–"
          f"{each[-1]:.2f})")
    quadrant = folder / f"bench_{args.frames}_quadrant.mp4"
    discs = folder / f"bench_{args.frames}_quadrant_discs.mp4"
    make_quadrant_clip(quadrant, args.frames)
    make_quadrant_clip(discs, args.frames, quadrant=False)
    disc_s, quadrant_s, _ = side_by_side(discs, quadrant, args.runs)
    print(f"quadrant markers (20 px checkers, fitted at their saddles, mp4v): tracking "
          f"{quadrant_s / args.frames * 1e6:.0f} µs/frame, the same scene with discs "
          f"{disc_s / args.frames * 1e6:.0f}: quadrant over disc {quadrant_s / disc_s:.2f}")
    clip, sp = runs["mp4v"]          # accuracy against trackpy on the MPEG-4 clip
    t, tr = sp.tracking_fps, sp.tracks
    truth = pd.read_csv(clip.with_suffix(".truth.csv"))
    pos = tr.positions()
    sample = np.arange(0, args.frames, max(args.frames // 100, 1))
    ours = rms_error(pos, truth, sample)
    try:
        diameter = int(2 * math.ceil(tr.marker_radius_px) + 4) | 1
        tp_fps, tp_pos = trackpy_run(clip, truth, sample, diameter)
        print(f"\n{clip.name}, on {len(sample)} frames: frames/s   RMS error (px)")
        print(f"  this tracker     {t:10.0f}   {ours:8.3f}")
        print(f"  trackpy.locate   {tp_fps:10.1f}   {rms_error(tp_pos, truth, sample):8.3f}"
              f"   (diameter={diameter}, whole frame)")
    except ImportError:
        print(f"\nRMS error on {len(sample)} frames: {ours:.3f} px (trackpy not installed)")

    alone = tracker_alone(clip, min(args.frames, 1000), args.runs)
    us = alone.cpu_us
    print(f"\nthe tracker alone, on the MPEG-4 clip's frames held in memory: "
          f"{alone.per_frame_us:.0f} µs/frame wall, {us:.0f} µs of CPU, of which "
          f"{alone.setup_ms:.0f} ms once (finding the robot, its markers' looks)")
    # the CPU both need, shared perfectly over the cores, bounds what any overlap can reach
    cores = len(os.sched_getaffinity(0))
    bound_us = (sp.decode_cpu_us + us) / cores
    print(f"the CPU budget on the MPEG-4 clip: plain decoding takes {sp.decode_cpu_us:.0f} µs of "
          f"CPU per frame (all its threads; {1e6 / sp.decode_fps:.0f} µs wall), the tracker "
          f"{us:.0f}: on {cores} cores no overlap of the two tracks faster than "
          f"{bound_us:.0f} µs/frame, a ratio of at most {1e6 / sp.decode_fps / bound_us:.2f}")
    print(f"the tracker's CPU per frame over plain decoding's: {us / sp.decode_cpu_us:.2f} "
          "(target <= 0.5)")
    wall_us = 1e6 / sp.tracking_fps
    print(f"tracking (decoding included), its fastest run: {sp.tracking_cpu_us:.0f} µs of CPU "
          f"per frame over all its threads in {wall_us:.0f} µs wall, the cores busy "
          f"{sp.tracking_cpu_us / (cores * wall_us):.0%} of the time")

    if args.memory:
        print("\nmemory, tracking in a fresh process (MiB):")
        print(f"  {'frames':>8}{'peak RSS':>10}{'RSS growth':>12}{'Python peak':>13}")
        for n in (1000, 10000):
            path = folder / f"bench_{n}_mp4v.mp4"
            make_clip(path, n)
            out = subprocess.run([sys.executable, __file__, "--child", str(path)],
                                 capture_output=True, text=True, check=True).stdout.split()
            frames, peak, growth, py = (int(v) for v in out)
            print(f"  {frames:8d}{peak / 1024:10.1f}{growth / 1024:12.1f}{py / 2**20:13.1f}")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--child":
        memory_child(sys.argv[2])
    else:
        record(main)
