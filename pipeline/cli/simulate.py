"""``analyse simulate``: the linkage model's take-off of a robot spec."""

from __future__ import annotations

import argparse
import json
import math
from typing import Sequence

from ..errors import PipelineError
from .args import DEFAULT_CHARGED_ANGLE_DEG, EXIT_OK, Parser, number, path


def parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="analyse simulate",
        description="Simulate the acceleration phase of a robot spec with the linkage model and "
                    "print the take-off state and energy breakdown.")
    p.add_argument("--robot", type=path, default=None,
                   help="robot spec TOML (default: the shipped demonstrator)")
    p.add_argument("--charged-angle", type=number(0, 180, low_open=True, high_open=True),
                   default=DEFAULT_CHARGED_ANGLE_DEG, metavar="DEG",
                   help="knee angle at release in degrees (default: %(default)s)")
    p.add_argument("--out", type=path, default=None, metavar="DIR",
                   help="also write simulate.json, timeseries.csv and PNG plots into DIR")
    return p


def run(argv: Sequence[str]) -> int:
    from ..columns import in_output_units
    from ..model.linkage import simulate
    from ..output import staged_files
    from ..report.figures import energy_breakdown_figure, model_kinematics_figure
    from ..report.text import format_simulation
    from ..robot import load_robot, require_rhomboid
    from ..summary import simulation_summary

    args = parser().parse_args(argv)
    spec = require_rhomboid(load_robot(args.robot), "analyse simulate")
    if not 0.0 < args.charged_angle < spec.natural_angle_deg:
        raise PipelineError(f"--charged-angle must be between 0 and the natural angle "
                            f"{spec.natural_angle_deg:g}° of robot spec {spec.source}, got "
                            f"{args.charged_angle:g}")
    result = simulate(spec, charged_angle_rad=math.radians(args.charged_angle))
    if not result.took_off:
        raise PipelineError(f"robot spec {spec.source}: {result.reason}")
    summary = simulation_summary(spec, result)
    print(format_simulation(summary, spec.natural_angle_deg))
    if args.out is not None:
        with staged_files(args.out) as tmp:
            (tmp / "simulate.json").write_text(json.dumps(summary, indent=2) + "\n")
            in_output_units(result.timeseries).to_csv(tmp / "timeseries.csv", index=False)
            title = f"{spec.name}, charged to {args.charged_angle:g}°"
            model_kinematics_figure(result.timeseries, title=title).savefig(
                tmp / "kinematics.png", dpi=120)
            energy_breakdown_figure(result.timeseries, result.stored_energy_J,
                                    title=title).savefig(tmp / "energy.png", dpi=120)
        print(f"wrote simulate.json, timeseries.csv, kinematics.png, energy.png to {args.out}")
    return EXIT_OK
