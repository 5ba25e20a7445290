"""Rendering speed at 1280×800: frames/s without blur and with 1 ms exposure blur.

    python benchmarks/render.py [--frames N]

Prints, from one run, rendering frames/s (frames made in memory), and frames/s including MPEG-4
encoding to a temporary file, side by side with plain encoding of the same frames.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import cv2

from _record import record

from pipeline.robot import load_robot
from pipeline.synthetic.motion import trial_motion
from pipeline.synthetic.raster import FrameRenderer, Scene, Sensor, default_camera


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    spec = load_robot()
    camera = default_camera(1280, 800)
    n = args.frames
    motion = trial_motion(spec, charged_angle_rad=math.radians(25), release_time_s=0.03037,
                          end_time_s=(n + 1) / 1000)
    print(f"{n} frames of the demonstrator at 1280x800 (hold, acceleration and flight)")
    print(f"{'':24}{'render fps':>12}{'render+encode':>15}{'encode only':>13}")
    for label, exposure in (("no blur", 0.0), ("1 ms exposure blur", 1e-3)):
        renderer = FrameRenderer(motion, camera, sensor=Sensor(exposure_s=exposure),
                                 scene=Scene(), seed=0)
        start = time.perf_counter()
        frames = [renderer.render(i)[0] for i in range(n)]
        render_fps = n / (time.perf_counter() - start)
        with tempfile.TemporaryDirectory() as tmp:
            path = str(Path(tmp) / "b.mp4")
            writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), 1000.0,
                                     (1280, 800), isColor=False)
            start = time.perf_counter()
            for f in frames:
                writer.write(f)
            writer.release()
            encode_fps = n / (time.perf_counter() - start)
        both = 1.0 / (1.0 / render_fps + 1.0 / encode_fps)
        print(f"{label:24}{render_fps:12.0f}{both:15.0f}{encode_fps:13.0f}")


if __name__ == "__main__":
    record(main)
