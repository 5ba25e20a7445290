"""``analyse sweep``: design studies with the batched linkage model."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Sequence

from .args import EXIT_OK, Parser, number, path


def parser() -> argparse.ArgumentParser:
    from ..sweep import MOVABLE, PRESETS

    p = Parser(
        prog="analyse sweep",
        description="Design studies with the batched linkage model: a preset reproducing one "
                    "of the paper's design figures, or what-if changes to your robot. Writes "
                    "DIR/sweep-<name>/<name>.csv, .png and .svg.")
    p.add_argument("preset", nargs="?", choices=PRESETS, metavar="PRESET",
                   help=f"one of {', '.join(PRESETS)} (or none, with --move or "
                        "--stiffness-factor)")
    p.add_argument("--robot", type=path, default=None, metavar="ROBOT.toml",
                   help="robot spec (default: the shipped demonstrator)")
    p.add_argument("--charged-angle", type=number(0, 180, low_open=True, high_open=True),
                   default=25.0, metavar="DEG", help="charged knee angle (default 25)")
    p.add_argument("--move", action="append", default=[], metavar="SOURCE:TARGET",
                   help="what if: move 0–100 %% of a part's mass to another part "
                        f"({', '.join(MOVABLE)}); repeat to move several")
    p.add_argument("--stiffness-factor", type=_factors, default=None, metavar="F[,F...]",
                   help="what if: the springs' stiffness scaled by each factor")
    p.add_argument("--payload-g", type=number(0, 1e6), default=200.0, metavar="G",
                   help="payload preset: the mass shared between body and foot (default 200)")
    p.add_argument("--out", type=path, default=Path("results"), metavar="DIR",
                   help="output folder (default: results)")
    return p


def _factors(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got "
                                         f"{text!r}") from None
    if not values or any(not (math.isfinite(v) and v > 0) for v in values):
        raise argparse.ArgumentTypeError(f"stiffness factors must be > 0, got {text!r}")
    return values


def run(argv: Sequence[str]) -> int:
    from .. import sweep
    from ..columns import in_output_units
    from ..output import staged_dir
    from ..report.sweep import sweep_figure
    from ..robot import load_robot, require_rhomboid

    p = parser()
    args = p.parse_args(argv)
    what_if = bool(args.move) or args.stiffness_factor is not None
    if args.preset and what_if:
        p.error("give a preset or --move/--stiffness-factor, not both")
    if not args.preset and not what_if:
        p.error("give a preset or --move/--stiffness-factor")
    if not 0.0 < args.charged_angle < 180.0:
        p.error(f"--charged-angle must be in (0, 180), got {args.charged_angle:g}")
    try:
        moves = [sweep.parse_move(m) for m in args.move]
    except ValueError as exc:
        p.error(str(exc))
    spec = require_rhomboid(load_robot(args.robot), "analyse sweep")
    charged = math.radians(args.charged_angle)
    name = args.preset or "what-if"
    if name == "prismatic":
        table = sweep.prismatic()
    elif name == "baton":
        table = sweep.baton()
    elif name == "payload":
        if not args.payload_g >= 0:
            p.error("--payload-g must be >= 0")
        table = sweep.payload(spec, payload_kg=args.payload_g / 1e3, charged_angle_rad=charged)
    elif name in ("force", "height"):
        table = getattr(sweep, name)(spec, charged_angle_rad=charged)
    else:
        table = sweep.what_if(spec, moves=moves, stiffness_factors=args.stiffness_factor or
                              [1.0], charged_angle_rad=charged)
    fig = sweep_figure(name, table)
    folder = args.out / f"sweep-{name}"
    with staged_dir(folder) as tmp:
        in_output_units(table).to_csv(tmp / f"{name}.csv", index=False)
        fig.savefig(tmp / f"{name}.png", dpi=110)
        fig.savefig(tmp / f"{name}.svg")
    about = "" if name in ("prismatic", "baton") else f" ({spec.name})"
    print(f"sweep {name}{about}: {len(table)} rows")
    from ..report.text import sweep_lines

    print("\n".join(sweep_lines(name, table)))
    print(f"wrote {folder}/ ({name}.csv, {name}.png, {name}.svg)")
    return EXIT_OK
