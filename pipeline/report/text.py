"""What the command line prints: a trial's result table, a batch's trial lines, a
simulation's take-off and a design study's headline numbers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..summary import (ENERGY_LABELS, QUANTITIES, STROKES, Estimate, FlightSummary,
                       TrialSummary, stroke_of)
from . import plus_minus

__all__ = ["format_result", "trial_line", "group_line", "format_simulation", "sweep_lines",
           "flight_lines"]

_Q = {q.key: q for q in QUANTITIES}
WROTE = "(summary.json, report.html, timeseries.csv, tracks.csv, figures)"


def _pm(e: Estimate | None, key: str) -> str:
    """An estimate as :data:`~pipeline.summary.QUANTITIES` says to show it."""
    q = _Q[key]
    return "—" if e is None else plus_minus(e.value, e.sd, q.digits, q.unit)


def format_result(s: TrialSummary, folder: Path) -> str:
    """The terminal's table of one trial."""
    if s.takeoff is None:
        return _format_no_takeoff(s, folder)
    to, model, vs = s.takeoff, s.model, s.measured_vs_model_percent

    def vs_model(percent, model_value, digits):
        if model_value is None or percent is None:
            return ""
        return f"   (model {model_value:.{digits}f}, {percent:+.1f} %)"

    ms = 1e3
    return "\n".join([
        f"{s.trial}: {s.robot.name}",
        f"  release         {plus_minus(s.release.value * ms, s.release.sd * ms, 2, 'ms')} "
        f"(frame {s.release_frame:.2f})",
        f"  take-off        {plus_minus(to.time.value * ms, to.time.sd * ms, 2, 'ms')} "
        f"(frame {to.frame:.2f}; {to.acceleration_time_s * ms:.1f} ms after release)",
        *_stroke_line(s, vs_model),
        f"  CoM velocity    "
        f"{_pm(to.com_vertical_velocity, 'takeoff.com_vertical_velocity_mps')}"
        + vs_model(vs and vs.com_vertical_velocity, model.com_vertical_velocity_mps, 3),
        *_launch_line(s),
        *_turn_line(s),
        f"  efficiency      {_pm(s.efficiency, 'efficiency')}"
        + vs_model(vs and vs.efficiency, model.efficiency, 3),
        f"  jump height     {_pm(s.jump_height, 'jump_height_m')} "
        f"(h/d {s.normalised_jump_height.value:.2f})",
        f"  stored energy   {_pm(s.stored_energy, 'stored_energy_J')}",
        _fit_line(s),
        *(_budget_lines(s) if s.fit is not None else []),
        *_spec_line(s),
        *(flight_lines(s.flight) if s.flight is not None else []),
        f"  wrote {folder}/ {WROTE if s.flight is None else WROTE[:-1] + ', flight.csv)'}",
    ])


def flight_lines(f: FlightSummary) -> list[str]:
    """The terminal's lines of a flight (the flight camera's)."""
    ms = 1e3
    apex = plus_minus(f.top_apex_clearance_m, f.top_apex_clearance_sd_m, 4, "m")
    when = plus_minus(f.top_apex_time_s * ms, f.top_apex_time_sd_s * ms, 1, "ms")
    rise = plus_minus(f.com_apex_gain_m, f.com_apex_gain_sd_m, 4, "m")
    if f.predicted_com_apex_gain_m is not None:
        predicted = plus_minus(f.predicted_com_apex_gain_m, f.predicted_com_apex_gain_sd_m, 4,
                               "m")
        short = plus_minus(f.apex_gain_shortfall_m, f.apex_gain_shortfall_sd_m, 4, "m")
        rise += f" (v²/2g {predicted}, short by {short})"
    lines = [
        f"  flight apex     B {apex} above the ground, {when} after the take-off",
        f"  CoM rise        {rise}",
        f"  flight gravity  {plus_minus(f.gravity_mps2, f.gravity_sd_mps2, 3, 'm/s²')}"
        f" (drag k {plus_minus(f.drag_per_m, f.drag_sd_per_m, 4, '/m')})",
    ]
    if abs(f.rotation_rate_degps) > 3 * f.rotation_sd_degps:
        lines.append(f"  rotation        "
                     f"{plus_minus(f.rotation_rate_degps, f.rotation_sd_degps, 1, '°/s')}")
    return lines


def _stroke_line(s: TrialSummary, vs_model) -> list[str]:
    """The take-off's stroke: the knee angle, a hopper's spring length, a baton's rod angle
    (none for a marker set, which has no spring state: its class instead)."""
    to, model, vs = s.takeoff, s.model, s.measured_vs_model_percent
    if to.knee_angle is not None:
        return [f"  knee angle      {_pm(to.knee_angle, 'takeoff.knee_angle_deg')} "
                f"({to.classification}; charged {s.charged_knee_angle.value:.1f}°)"
                + vs_model(vs and vs.takeoff_knee_angle, model.takeoff_knee_angle_deg, 1)]
    if to.spring_length is not None:
        return [f"  spring length   {_pm(to.spring_length, 'takeoff.spring_length_m')} "
                f"({to.classification}; charged {s.charged_spring_length.value:.4f} m)"
                + vs_model(vs and vs.takeoff_spring_length, model.takeoff_spring_length_m, 4)]
    if to.rod_angle is not None:
        return [f"  rod angle       {_pm(to.rod_angle, 'takeoff.rod_angle_deg')} "
                f"({to.classification}; charged {s.charged_rod_angle.value:.1f}°)"
                + vs_model(vs and vs.takeoff_rod_angle, model.takeoff_rod_angle_deg, 1)]
    return [f"  class           {to.classification} (a marker set, measured without a model, has "
            "no spring state to judge it by)"]


def _fit_line(s: TrialSummary) -> str:
    """The fitted model's parameters and residual."""
    if s.fit is None:
        return f"  fit             none: {s.quality.spec}"
    p = s.fit.parameters
    if s.robot.kind == "prismatic":
        return (f"  fit             k {plus_minus(p.stiffness.value, p.stiffness.sd, 1)} N/m, "
                f"damping {plus_minus(p.damping.value, p.damping.sd, 4)} N s/m, RMS "
                f"{s.fit.rms_residual_m * 1e3:.4f} mm")
    if s.robot.kind == "baton":
        k, c = p.torsion_stiffness, p.torsion_damping
        return (f"  fit             k {plus_minus(k.value, k.sd, 3)} N m/rad, θ_i "
                f"{plus_minus(p.natural_angle.value, p.natural_angle.sd, 1, '°')}, "
                f"damping {plus_minus(c.value, c.sd, 4)} N m s/rad, RMS "
                f"{s.fit.rms_residual_deg:.3f}°")
    k = plus_minus(p.stiffness_per_knee.value, p.stiffness_per_knee.sd, 3)
    return (f"  fit             k {k} N m/rad, θ0 "
            f"{plus_minus(p.natural_angle.value, p.natural_angle.sd, 1, '°')}, "
            f"damping {plus_minus(p.damping_per_knee.value, p.damping_per_knee.sd, 4)}"
            f" N m s/rad, RMS {s.fit.rms_residual_deg:.3f}°")


def _turn_line(s: TrialSummary) -> list[str]:
    """The robot's turn out of the camera's plane, where it was undone (none elsewhere)."""
    turn = s.quality.out_of_plane
    if turn is None or not turn.corrected:
        return []
    return [f"  out of plane    turned {plus_minus(turn.takeoff.value, turn.takeoff.sd, 1, '°')}"
            f" by the take-off: measured square-on (as seen, the knee angle "
            f"{turn.knee_angle_effect_deg:+.2f}°)"]


def _launch_line(s: TrialSummary) -> list[str]:
    """The take-off velocity as a vector (none in a summary written before it was)."""
    to = s.takeoff
    if to.com_speed is None:
        return []
    return [f"  launch          {_pm(to.com_speed, 'takeoff.com_speed_mps')} at "
            f"{_pm(to.launch_angle, 'takeoff.launch_angle_deg')} from the horizontal "
            f"(horizontal {_pm(to.com_horizontal_velocity, 'takeoff.com_horizontal_velocity_mps')}"
            f"; vertical from the {s.calibration.roll_source})"]


def _spec_line(s: TrialSummary) -> list[str]:
    """The quality line of a spec that does not fit the robot (none where it fits)."""
    verdict = s.quality.spec
    return [] if verdict == "fits" or s.fit is None else [f"  quality         {verdict}"]


BUDGET_COLUMNS = (("efficiency", "efficiency", 3), ("com_vertical_velocity_mps", "CoM m/s", 3),
                  ("takeoff_knee_angle_deg", "knee °", 2),
                  ("takeoff_spring_length_m", "spring m", 5), ("takeoff_rod_angle_deg", "rod °", 2))
"""The loss budget's lines, each where the kind has it."""


def _budget_lines(s: TrialSummary) -> list[str]:
    """The loss budget: each value from the nominal model's, part by part, to the measured."""
    b = s.loss_budget
    if b is None:
        return [f"  loss budget     none: {s.loss_budget_reason}"]
    names = list(next(iter(b.lines.values())).parts)
    head = "  loss budget" + f"{'':19}{'nominal':>9}" + "".join(
        f"{n:>20}" for n in names) + f"{'measured':>10}"
    rows = [head]
    for key, label, digits in BUDGET_COLUMNS:
        if key not in b.lines:
            continue
        line = b.lines[key]
        rows.append(f"    {label:<26}{line.nominal:>9.{digits}f}" + "".join(
            f" {plus_minus(p.value, p.sd, digits, signed=True):>19}"
            for p in line.parts.values()) + f"{line.measured:>10.{digits}f}")
    return rows


def _format_no_takeoff(s: TrialSummary, folder: Path) -> str:
    nt = s.no_takeoff
    if s.robot.kind == "markers":
        reached = f"  release frame   {s.release_frame:.2f} (the onset of the CoM's rise)"
    else:
        most, charged = stroke_of(s, "max_"), stroke_of(s, "charged_")
        unit, digits = ("m", 4) if most.unit == "m" else ("°", 1)
        reached = (f"  largest {STROKES[s.robot.kind].replace('_', ' '):<11}"
                   f"{plus_minus(most.value, most.sd, digits, unit)} (charged "
                   f"{plus_minus(charged.value, None, digits, unit)}, release frame "
                   f"{s.release_frame:.2f})")
    return "\n".join([
        f"{s.trial}: {s.robot.name}",
        f"  no take-off: {nt.reason}",
        reached,
        f"  stored energy   {_pm(s.stored_energy, 'stored_energy_J')}",
        f"  spec's model    {nt.nominal_model}",
        f"  fitted model    {nt.fitted_model}",
        *_spec_line(s),
        f"  wrote {folder}/ {WROTE}",
    ])


def trial_line(name: str, status: str, summary: TrialSummary | None, *, reused: bool = False,
               error: str | None = None) -> str:
    """One line per trial of a batch (a reused trial's summary read back from its
    folder)."""
    if status != "ok":
        return f"{name}: {status}: {error}"
    how = "reused" if reused else "ok"
    if summary.takeoff is None:
        reason = summary.no_takeoff.reason if summary.no_takeoff else ""
        return f"{name}: {how}  no take-off" + (f": {reason}" if reason else "")
    to = summary.takeoff
    at = stroke_of(summary, "takeoff.")
    stroke = "" if at is None else \
        f"{at.value * 1e3:.1f} mm " if at.unit == "m" else f"{at.value:.1f}° "
    speed = to.com_vertical_velocity.value
    eff = summary.efficiency.value
    misfit = "" if summary.quality.spec == "fits" else "; spec does not fit"
    return (f"{name}: {how}  {stroke}{summary.classification}, {speed:.3f} m/s, "
            f"efficiency {eff:.3f}{misfit}")


def group_line(g: pd.Series) -> str:
    """One line per group of a batch (a row of :func:`pipeline.report.tables.group_table`): the
    means ± sds of its take-off angle, velocity and efficiency."""
    if not g["ok"]:
        return f"  {g['group']}: no trial analysed"

    def mean_sd(key, label, digits):
        q = _Q[key]
        return f"{label} {plus_minus(g[f'{key}.mean'], g[f'{key}.sd'], digits, q.unit)}"

    stroke = next((mean_sd(key, label, digits) for key, label, digits in (
        ("takeoff.knee_angle_deg", "knee angle", 1),
        ("takeoff.spring_length_m", "spring length", 4),
        ("takeoff.rod_angle_deg", "rod angle", 1)) if pd.notna(g.get(f"{key}.mean"))),
        mean_sd("takeoff.knee_angle_deg", "knee angle", 1))
    line = (f"  {g['group']} ({g['ok']} of {g['trials']}): "
            + ", ".join([stroke,
                         mean_sd("takeoff.com_vertical_velocity_mps", "CoM velocity", 2),
                         mean_sd("efficiency", "efficiency", 2)]))
    if pd.notna(g.get("flight.top_apex_clearance_m.mean")):
        line += ", " + mean_sd("flight.top_apex_clearance_m", "flight apex of B", 3)
    if pd.notna(g.get("joint.trials")):
        def joint(name, unit_key, digits, unit=""):
            return plus_minus(g[f"joint.{name}{unit_key}"], g[f"joint.{name}_sd{unit_key}"],
                              digits, unit)
        line += (f"\n    joint fit of {int(g['joint.trials'])}: k "
                 f"{joint('stiffness_per_knee', '_Nm_per_rad', 4, 'N m/rad')}, θ0 "
                 f"{joint('natural_angle', '_deg', 2, '°')} "
                 f"({g['joint.natural_angle_narrowed']:.0f}× narrower than one trial's), "
                 f"damping {joint('damping_per_knee', '_Nms_per_rad', 5, 'N m s/rad')}")
    elif isinstance(g.get("joint.reason"), str) and g["joint.reason"]:
        line += f"\n    no joint fit: {g['joint.reason']}"
    return line


def format_simulation(summary: dict, natural_angle_deg: float) -> str:
    """``analyse simulate``'s table (from :func:`pipeline.summary.simulation_summary`)."""
    to = summary["takeoff"]
    rows = [
        f"{summary['robot']}, charged to {summary['charged_knee_angle_deg']:.1f}°",
        f"  stored energy              {summary['stored_energy_J']:8.3f} J",
        f"  peak charging force        {summary['peak_charging_force_N']:8.2f} N  "
        f"(force-to-weight ratio {summary['force_to_weight_ratio']:.2f})",
        f"  take-off time              {to['time_s'] * 1e3:8.2f} ms after release",
        f"  take-off knee angle        {to['knee_angle_deg']:8.2f} °  ({to['classification']}; "
        f"natural angle {natural_angle_deg:.1f}°)",
        f"  knee angular velocity      {to['knee_rate_degps']:8.0f} °/s",
        f"  CoM vertical velocity      {to['com_vertical_velocity_mps']:8.3f} m/s",
        f"  efficiency                 {summary['efficiency']:8.3f}",
        f"  jump height                {summary['jump_height_m']:8.3f} m  "
        f"(normalised {summary['normalised_jump_height']:.2f})",
        "  energy at take-off               J        %",
    ]
    for key, frac in summary["energy_fractions"].items():
        if key == "dissipated" and frac == 0.0:
            continue
        rows.append(f"    {ENERGY_LABELS[key]:<27} {summary['energy_J'][key]:7.3f}  "
                    f"{100 * frac:6.1f}")
    total = sum(summary["energy_fractions"].values())
    rows.append(f"    {'total':<27} {total * summary['stored_energy_J']:7.3f}  {100 * total:6.1f}")
    return "\n".join(rows)


def sweep_lines(name: str, table: pd.DataFrame) -> list[str]:
    """A few lines of the headline numbers of a design study."""
    lines = []
    if name == "payload":
        for model, g in table.groupby("model", sort=False):
            best = g.loc[g["body_mass_fraction"].idxmax()]
            lines.append(f"  {model:11} at body-mass fraction {best['body_mass_fraction']:.1%}: "
                         f"efficiency {best['efficiency']:.3f}, h/d "
                         f"{best['normalised_jump_height']:.2f}")
    elif name in ("force", "height"):
        alpha = table.attrs["current_alpha"]
        for model, g in table.groupby("model", sort=False):
            here = float(np.interp(math.log(alpha), np.log(g["alpha"]), g["efficiency"]))
            h = float(np.interp(math.log(alpha), np.log(g["alpha"]),
                                g["normalised_jump_height"]))
            lines.append(f"  {model:24} at α = {alpha:.1f}: efficiency {here:.3f}, h/d "
                         f"{h:.2f}; up to α = {g['alpha'].max():g}: efficiency at most "
                         f"{g['efficiency'].max():.3f}")
    elif name == "prismatic":
        for f, g in table.groupby("body_mass_fraction", sort=False):
            lines.append(f"  body-mass fraction {f:g}: {g['classification'].iloc[0]} take-off "
                         f"after {g['takeoff_time_s'].iloc[0] * 1e3:.1f} ms, efficiency "
                         f"{g['efficiency'].iloc[0]:.3f}")
    elif name == "baton":
        for k, g in table.groupby("normalised_stiffness", sort=False):
            lines.append(f"  k_r/mgd = {k:g}: {g['classification'].iloc[0]} take-off at "
                         f"{g['takeoff_angle_deg'].iloc[0]:.1f}° (natural angle "
                         f"{g['natural_angle_deg'].iloc[0]:g}°)")
    else:
        lines.append(f"  {'moved':>6} {'body frac':>9} {'springs':>8} {'angle':>8} "
                     f"{'v (m/s)':>8} {'efficiency':>10} {'h/d':>6}")
        for _, r in table.iterrows():
            if len(table) > 12 and round(r["share_moved"] * 100) % 25:
                continue
            angle = (f"{r['takeoff_knee_angle_deg']:7.1f}°" if r["took_off"] else
                     "     —  ")
            lines.append(f"  {r['share_moved']:6.0%} {r['body_mass_fraction']:9.3f} "
                         f"{r['stiffness_factor']:7.2f}× {angle} "
                         f"{r['com_vertical_velocity_mps']:8.3f} {r['efficiency']:10.3f} "
                         f"{r['normalised_jump_height']:6.2f}")
    return lines
