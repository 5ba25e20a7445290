"""Accuracy on footage this project did not render: every external clip (``e1``–``e10``,
:mod:`pipeline.synthetic.external`) through ``analyse`` as a user runs it, each error against
its targets.

    python benchmarks/footage.py [CLIP ...]

Prints, per clip: the take-off knee angle's error (°), the CoM velocity's (%), the
efficiency's and the take-off frame's, each with the reported sd, and whether all are within
the clip's targets (``LIMITS``); a clip refused prints the error it ends with. The folder is
``TAKEOFF_EXTERNAL_FOOTAGE`` (else ``shared/footage`` beside the repository).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
from pathlib import Path

from pipeline.synthetic.external import LIMITS, analyse, footage_folder


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clips", nargs="*", default=sorted(LIMITS, key=lambda n: int(n[1:])))
    args = ap.parse_args()
    folder = footage_folder()
    print(f"{'clip':5} {'knee °':>16} {'CoM velocity %':>18} {'efficiency':>20} "
          f"{'frame':>8}  within")
    for name in args.clips:
        with tempfile.TemporaryDirectory() as tmp:
            said = io.StringIO()
            with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
                rc, s, truth = analyse(folder / name, Path(tmp) / "out")
        if s is None or s["takeoff"] is None:
            last = said.getvalue().strip().splitlines()[-1:] or ["(nothing said)"]
            print(f"{name:5} refused (exit {rc}): {last[0][:150]}")
            continue
        to, tt = s["takeoff"], truth["takeoff"]
        v = tt["com_vertical_velocity_mps"]
        errors = (to["knee_angle_deg"] - tt["knee_angle_deg"],
                  100 * (to["com_vertical_velocity_mps"] / v - 1),
                  s["efficiency"] - truth["efficiency"], to["frame"] - tt["frame"])
        sds = (to["knee_angle_sd_deg"], 100 * to["com_vertical_velocity_sd_mps"] / v,
               s["efficiency_sd"])
        limits = LIMITS[name]
        ok = all(lim is None or abs(e) <= lim for e, lim in zip(errors, limits))
        print(f"{name:5} {errors[0]:+7.3f} ± {sds[0]:6.3f} {errors[1]:+8.3f} ± {sds[1]:6.3f} "
              f"{errors[2]:+9.4f} ± {sds[2]:7.4f} {errors[3]:+8.3f}  {'yes' if ok else 'NO'}")


if __name__ == "__main__":
    main()
