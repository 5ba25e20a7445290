"""The loss budget and the joint fit against the truth they should find.

    python benchmarks/budget.py [--seeds N]

Prints, on the rendered footage of ``tests/test_budget.py``:

1. a robot whose spring is 10 % softer than its spec, with 0.002 N m s/rad damping in its
   knees (900 px/m, 24 px markers, 1 ms exposure, noise σ = 2), on N noise realisations
   (default 4): each part of the efficiency's and the take-off velocity's budget with its sd,
   beside the same split of the model run with the true parameters;
2. the demonstrator rendered exactly to its spec: the largest part in units of its sd;
3. five trials of the demonstrator charged to 20–30° (450 px/m): the natural angle from each
   trial's own fit and from the joint fit of the five, and how much narrower the joint fit
   leaves it.
"""

from __future__ import annotations

import argparse
import math

from _record import record

from pipeline.budget import FACTORS
from pipeline.groupfit import joint_fit
from pipeline.robot import load_robot
from pipeline.synthetic.footage import (CHARGES_DEG, blurred_footage, budget_of, charged_trials,
                                        stiff_damped_footage, true_parts)


def soft_spring(seeds: int) -> None:
    spec = load_robot()
    true, motion, clips = stiff_damped_footage(spec, stiffness_factor=0.9, damping=0.002)
    print(f"spring 10 % softer than the spec ({true.stiffness_per_knee_Nm_per_rad:.2f} N m/rad),"
          f" damping {true.damping_per_knee_Nms_per_rad:g} N m s/rad: measured part ± sd "
          "(the truth's part)")
    for seed in range(1, seeds + 1):
        kin, budget = budget_of(clips, spec, seed)
        truth = true_parts(spec, true, motion, kin)
        for q, (key, label, digits) in enumerate((("efficiency", "efficiency", 4),
                                                  ("com_vertical_velocity_mps", "v m/s", 3))):
            line = budget.lines[key]
            parts = "  ".join(
                f"{name} {p.value:+.{digits}f} ± {p.sd:.{digits}f}"
                + (f" ({truth.parts[name][q]:+.{digits}f})" if name in FACTORS else "")
                for name, p in line.parts.items())
            print(f"  seed {seed} {label:10} {line.nominal:.{digits}f} → "
                  f"{line.measured:.{digits}f}: {parts}")


def to_spec() -> None:
    spec = load_robot()
    _, clips = blurred_footage(spec)
    _, budget = budget_of(clips, spec, 4)
    worst = max((abs(p.value) / p.sd, key, name) for key, line in budget.lines.items()
                for name, p in line.parts.items())
    print(f"\ndemonstrator rendered to its spec: largest part {worst[0]:.2f} sd "
          f"({worst[2]} of {worst[1]})")


def group() -> None:
    spec = load_robot()
    print("\nfive trials charged to 20-30° (450 px/m): natural angle (spec "
          f"{spec.natural_angle_deg:g}°)")
    trials = charged_trials(spec)
    singles = [f for _, _, f in trials]
    for charged, f in zip(CHARGES_DEG, singles):
        print(f"  charged {charged:4.1f}°, alone: {math.degrees(f.natural_angle.value):7.2f} ± "
              f"{math.degrees(f.natural_angle.sd):.2f}°, stiffness "
              f"{f.stiffness_per_knee.value:.4f} ± {f.stiffness_per_knee.sd:.4f} N m/rad"
              + ("" if f.damping_per_knee.value > 0 else " (no damping shown)"))
    g = joint_fit([data for _, data, _ in trials], spec)
    best_single = min(f.natural_angle.sd for f in singles)
    print(f"  joint fit of the five: {math.degrees(g.natural_angle.value):.2f} ± "
          f"{math.degrees(g.natural_angle.sd):.2f}° (error "
          f"{math.degrees(g.natural_angle.value) - spec.natural_angle_deg:+.2f}°; target 1°), "
          f"{best_single / g.natural_angle.sd:.0f}× narrower than the narrowest single "
          f"fit; stiffness {g.stiffness_per_knee.value:.4f} ± {g.stiffness_per_knee.sd:.4f} "
          "N m/rad")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4, help="noise realisations of the soft "
                                                         "spring")
    args = ap.parse_args()
    soft_spring(args.seeds)
    to_spec()
    group()


if __name__ == "__main__":
    record(main)
