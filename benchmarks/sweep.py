"""A 10,000-design sweep: the batched simulator against one scipy integration at a time.

    python benchmarks/sweep.py [--designs N] [--scipy M]

The designs are the demonstrator with 0–100 % of its knee mass moved to the body and its
springs set for force-to-weight ratios 2–50 (a √N × √N grid), charged to 25°. Prints the
batched sweep's wall time (building the designs, integrating, the results table), the time of
the same designs each integrated by ``pipeline.model.linkage.simulate`` (scipy DOP853; all of
them unless ``--scipy M`` times the first M and scales up, which is then said), the ratio, and
the largest relative difference in take-off velocity and efficiency between the two.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from _record import record

from pipeline.model.bounds import stiffness_for_force_to_weight
from pipeline.model.linkage import simulate
from pipeline.robot import load_robot
from pipeline.sweep import designs_table, move_mass

CHARGED = math.radians(25.0)


def designs(n: int):
    spec = load_robot()
    side = int(round(math.sqrt(n)))
    out = []
    for share in np.linspace(0.0, 1.0, side):
        moved = move_mass(spec, "knees", "body", float(share))
        for k in stiffness_for_force_to_weight(moved, np.geomspace(2.0, 50.0, side), CHARGED):
            out.append(moved.replace(stiffness_per_knee_Nm_per_rad=float(k)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=10_000)
    ap.add_argument("--scipy", type=int, default=None, help="time only this many with scipy")
    args = ap.parse_args()
    start = time.perf_counter()
    ds = designs(args.designs)
    table = designs_table(ds, CHARGED)
    batched = time.perf_counter() - start
    m = len(ds) if args.scipy is None else min(args.scipy, len(ds))
    pick = np.linspace(0, len(ds) - 1, m).round().astype(int)
    start = time.perf_counter()
    refs = [simulate(ds[i], charged_angle_rad=CHARGED).takeoff for i in pick]
    one_by_one = (time.perf_counter() - start) * len(ds) / m
    v = table["com_vertical_velocity_mps"].to_numpy()[pick]
    e = table["efficiency"].to_numpy()[pick]
    dv = max(abs(v[j] / r.com_vy_mps - 1) for j, r in enumerate(refs))
    de = max(abs(e[j] / r.efficiency - 1) for j, r in enumerate(refs))
    scaled = "" if m == len(ds) else f" (timed {m}, scaled to {len(ds)})"
    print(f"{len(ds)} designs (knee mass moved to the body 0-100 % x force-to-weight 2-50)")
    print(f"batched sweep          : {batched:8.2f} s (target <= 10 s)")
    print(f"one scipy run at a time: {one_by_one:8.2f} s{scaled}")
    print(f"ratio                  : {one_by_one / batched:8.1f}x faster batched")
    print(f"largest difference     : take-off velocity {dv:.1e}, efficiency {de:.1e} "
          f"(relative, over {m} designs)")


if __name__ == "__main__":
    record(main)
