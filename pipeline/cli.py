"""Command line: a thin shell over the library. ``main(argv) -> exit code``.

    analyse simulate [--robot R.toml] [--charged-angle DEG] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path
from typing import Callable, Sequence

from . import __version__
from .errors import PipelineError

log = logging.getLogger("pipeline")

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

DEFAULT_CHARGED_ANGLE_DEG = 25.0


# -- simulate ------------------------------------------------------------------------------
def _simulate_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="analyse simulate",
        description="Simulate the acceleration phase of a robot spec with the linkage model and "
                    "print the take-off state and energy breakdown.")
    p.add_argument("--robot", type=Path, default=None,
                   help="robot spec TOML (default: the shipped demonstrator)")
    p.add_argument("--charged-angle", type=float, default=DEFAULT_CHARGED_ANGLE_DEG,
                   metavar="DEG", help="knee angle at release in degrees (default: %(default)s)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="also write simulate.json, timeseries.csv and PNG plots into DIR")
    return p


def simulation_summary(spec, result) -> dict:
    """The JSON-ready summary of a simulation that took off."""
    from .model.bounds import force_to_weight_ratio, peak_charging_force

    to = result.takeoff
    return {
        "robot": spec.name,
        "robot_spec": spec.source,
        "charged_knee_angle_deg": math.degrees(result.charged_angle_rad),
        "stored_energy_J": result.stored_energy_J,
        "peak_charging_force_N": peak_charging_force(spec, result.charged_angle_rad),
        "force_to_weight_ratio": force_to_weight_ratio(spec, result.charged_angle_rad),
        "takeoff": {
            "time_s": to.time_s,
            "knee_angle_deg": to.knee_angle_deg,
            "knee_rate_radps": to.knee_rate_radps,
            "com_vertical_velocity_mps": to.com_vy_mps,
            "com_height_m": to.com_height_m,
            "classification": to.classification,
        },
        "efficiency": to.efficiency,
        "jump_height_m": to.jump_height_m,
        "normalised_jump_height": to.normalised_jump_height,
        "energy_J": {k: v * result.stored_energy_J
                     for k, v in to.energy.fractions(result.stored_energy_J).items()},
        "energy_fractions": to.energy.fractions(result.stored_energy_J),
    }


def format_simulation(summary: dict, natural_angle_deg: float) -> str:
    to = summary["takeoff"]
    rows = [
        f"{summary['robot']}, charged to {summary['charged_knee_angle_deg']:.1f}°",
        f"  stored energy              {summary['stored_energy_J']:8.3f} J",
        f"  peak charging force        {summary['peak_charging_force_N']:8.2f} N  "
        f"(force-to-weight ratio {summary['force_to_weight_ratio']:.2f})",
        f"  take-off time              {to['time_s'] * 1e3:8.2f} ms after release",
        f"  take-off knee angle        {to['knee_angle_deg']:8.2f} °  ({to['classification']}; "
        f"natural angle {natural_angle_deg:.1f}°)",
        f"  knee angular velocity      {to['knee_rate_radps']:8.2f} rad/s",
        f"  CoM vertical velocity      {to['com_vertical_velocity_mps']:8.3f} m/s",
        f"  efficiency                 {summary['efficiency']:8.3f}",
        f"  jump height                {summary['jump_height_m']:8.3f} m  "
        f"(normalised {summary['normalised_jump_height']:.2f})",
        "  energy at take-off               J        %",
    ]
    names = {"gpe": "gravitational (GPE)", "ke_y_com": "vertical KE of CoM",
             "epe_residual": "residual elastic (EPE)", "ke_x": "horizontal KE",
             "ke_y_relative": "vertical KE relative to CoM", "ke_rot": "rotational KE",
             "dissipated": "dissipated (damping)"}
    for key, frac in summary["energy_fractions"].items():
        if key == "dissipated" and frac == 0.0:
            continue
        rows.append(f"    {names[key]:<27} {summary['energy_J'][key]:7.3f}  {100 * frac:6.1f}")
    total = sum(summary["energy_fractions"].values())
    rows.append(f"    {'total':<27} {total * summary['stored_energy_J']:7.3f}  {100 * total:6.1f}")
    return "\n".join(rows)


def cmd_simulate(argv: Sequence[str]) -> int:
    from .model.linkage import simulate
    from .output import staged_files
    from .report.figures import energy_breakdown_figure, model_kinematics_figure
    from .robot import load_robot

    args = _simulate_parser().parse_args(argv)
    spec = load_robot(args.robot)
    if not 0.0 < args.charged_angle < spec.natural_angle_deg:
        raise PipelineError(f"--charged-angle must be between 0 and the natural angle "
                            f"{spec.natural_angle_deg:g}°, got {args.charged_angle:g}")
    result = simulate(spec, charged_angle_rad=math.radians(args.charged_angle))
    if not result.took_off:
        raise PipelineError(f"robot spec {spec.source}: {result.reason}")
    summary = simulation_summary(spec, result)
    print(format_simulation(summary, spec.natural_angle_deg))
    if args.out is not None:
        with staged_files(args.out) as tmp:
            (tmp / "simulate.json").write_text(json.dumps(summary, indent=2) + "\n")
            result.timeseries.to_csv(tmp / "timeseries.csv", index=False)
            title = f"{spec.name}, charged to {args.charged_angle:g}°"
            model_kinematics_figure(result.timeseries, title=title).savefig(
                tmp / "kinematics.png", dpi=120)
            energy_breakdown_figure(result.timeseries, result.stored_energy_J,
                                    title=title).savefig(tmp / "energy.png", dpi=120)
        print(f"wrote simulate.json, timeseries.csv, kinematics.png, energy.png to {args.out}")
    return EXIT_OK


# -- dispatch ------------------------------------------------------------------------------
VERBS: dict[str, tuple[Callable[[Sequence[str]], int], str]] = {
    "simulate": (cmd_simulate, "simulate a robot spec's take-off with the linkage model"),
}


def _top_help() -> str:
    lines = [f"analyse {__version__}: take-off analysis of spring-driven jumping robots", "",
             "usage: analyse VERB [options]     (analyse VERB --help for each)", "", "verbs:"]
    lines += [f"  {name:<10} {text}" for name, (_, text) in VERBS.items()]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 failed, 2 usage)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.WARNING, format="analyse: %(levelname)s: %(message)s")
    if not argv or argv[0] in ("-h", "--help"):
        print(_top_help())
        return EXIT_OK if argv else EXIT_USAGE
    if argv[0] == "--version":
        print(f"analyse {__version__}")
        return EXIT_OK
    verb, rest = argv[0], argv[1:]
    if verb not in VERBS:
        print(f"analyse: error: unknown verb {verb!r}\n\n{_top_help()}", file=sys.stderr)
        return EXIT_USAGE
    try:
        return VERBS[verb][0](rest)
    except PipelineError as exc:
        print(f"analyse: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("analyse: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
