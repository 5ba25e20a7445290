"""Take-off velocity by each estimator on the same footage: the comparison table.

    python benchmarks/smoothing.py [--realisations N]

Rendered demonstrator, 400×480, 1 ms exposure, noise σ = 2 (N seeded realisations of the same
motion), and the three sample videos (H.264). Prints the take-off CoM velocity error of central
differences, a zero-lag Butterworth filter, the RTS smoother without events, the RTS smoother
with them (events at release and take-off, free fall after take-off; the cross-check) and the
ballistic fit with the known g (used).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from _record import record

from pipeline.calibrate import load_camera
from pipeline.frames.video import open_video
from pipeline.kinematics import compare_velocity_estimates
from pipeline.robot import load_robot
from pipeline.synthetic.footage import blurred_footage, measure_source
from pipeline.synthetic.samples import payload_robot

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realisations", type=int, default=20)
    args = ap.parse_args()
    spec = load_robot()
    motion, clips = blurred_footage(spec)
    v_true = motion.stance.takeoff.com_vy_mps
    errors: dict[str, list[float]] = {}
    for seed in range(args.realisations):
        _, _, kin = measure_source(clips.source(seed=seed), spec)
        for k, v in compare_velocity_estimates(kin).items():
            errors.setdefault(k, []).append(100 * (v / v_true - 1))
    samples = {}
    for name in ("demonstrator", "payload", "distorted"):
        truth = json.loads((REPO / "sample_videos" / f"{name}.truth.json").read_text())
        robot = payload_robot() if name == "payload" else spec
        camera = load_camera(REPO / "calibration" / "distorted_camera.toml") \
            if name == "distorted" else None
        with open_video(REPO / "sample_videos" / f"{name}.mp4", fps=1000.0) as v:
            _, _, kin = measure_source(v, robot, camera=camera)
        vt = truth["takeoff"]["com_vertical_velocity_mps"]
        samples[name] = {k: 100 * (v / vt - 1) for k, v in compare_velocity_estimates(kin).items()}
    print(f"take-off CoM velocity error (%): rendered footage over {args.realisations} noise "
          "realisations (mean, RMS), and the sample videos")
    head = f"{'estimator':44}{'mean':>8}{'RMS':>8}" + "".join(f"{n:>14}" for n in samples)
    print(head)
    for k, e in errors.items():
        e = np.array(e)
        row = f"{k:44}{e.mean():8.3f}{np.sqrt(np.mean(e**2)):8.3f}"
        row += "".join(f"{samples[n][k]:14.3f}" for n in samples)
        print(row)


if __name__ == "__main__":
    record(main)
