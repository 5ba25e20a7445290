"""The batch outputs: ``batch_summary.csv``, ``batch_groups.csv``, ``batch_report.html``."""

from __future__ import annotations

import base64
import math
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ..groupfit import GroupResult, fit_groups
from ..output import staged_files
from ..summary import QUANTITIES
from ..trial import Outcome
from . import plus_minus, sd_text
from .tables import batch_table, group_table
from .trial import TEMPLATES, figure_png

__all__ = ["write_batch", "per_trial_figure", "mass_fraction_figure", "batch_html"]

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")


def _num(table: pd.DataFrame, column: str) -> np.ndarray:
    if column not in table:
        return np.full(len(table), np.nan)
    return pd.to_numeric(table[column], errors="coerce").to_numpy(dtype=float)


STROKE_KEYS = ("takeoff.knee_angle_deg", "takeoff.spring_length_m", "takeoff.rod_angle_deg")
"""The take-off's stroke of each robot kind (the rhombus's knee angle, a hopper's spring
length)."""


def _present(table: pd.DataFrame, keys) -> list[str]:
    """Those of ``keys`` some trial of the batch has a value of."""
    return [k for k in keys if np.isfinite(_num(table, k)).any()]


def per_trial_figure(table: pd.DataFrame, groups: pd.DataFrame) -> Figure:
    """The take-off's stroke (knee angle, or a hopper's spring length) and efficiency of every
    trial (± sd), coloured by group, with each group's mean ± sd as a band."""
    fig = Figure(figsize=(9.0, 6.0), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    x = np.arange(len(table))
    q = {q.key: q for q in QUANTITIES}
    angle, eff = q[(_present(table, STROKE_KEYS) or [STROKE_KEYS[0]])[0]], q["efficiency"]
    panels = ((angle.key, angle.sd_key, f"{angle.label} ({angle.unit})"),
              (eff.key, eff.sd_key, "efficiency ½m_T v²/E_stored"))
    for ax, (column, sd_column, label) in zip(axes, panels):
        y, sd = _num(table, column), _num(table, sd_column)
        for k, group in enumerate(groups["group"]):
            colour = COLOURS[k % len(COLOURS)]
            sel = (table["group"] == group).to_numpy()
            ok = sel & np.isfinite(y)
            if ok.any():
                ax.errorbar(x[ok], y[ok], yerr=sd[ok], fmt="o", color=colour, capsize=3,
                            label=group if column == angle.key else None)
            row = groups.iloc[k]
            mean, spread = row[f"{column}.mean"], row[f"{column}.sd"]
            if math.isfinite(mean) and sel.any():
                lo, hi = x[sel].min() - 0.4, x[sel].max() + 0.4
                ax.hlines(mean, lo, hi, color=colour, lw=1.5)
                if math.isfinite(spread):
                    ax.fill_between([lo, hi], mean - spread, mean + spread, color=colour,
                                    alpha=0.15, lw=0)
        failed = (table["status"] != "ok").to_numpy()
        for i in np.flatnonzero(failed):
            ax.axvspan(i - 0.4, i + 0.4, color="#bbbbbb", alpha=0.3, lw=0)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.legend(fontsize=8, loc="outside upper center", ncols=min(len(groups), 3))
    axes[1].set_xticks(x, table["trial"], rotation=45 if len(x) > 6 else 0, ha="right"
                       if len(x) > 6 else "center", fontsize=8)
    axes[1].set_xlabel("trial (grey: failed); lines and bands: group mean ± sd")
    return fig


def _model_curve(table: pd.DataFrame, fractions: np.ndarray):
    """Nominal-model efficiency against body-mass fraction: the lightest-bodied group's spec
    with mass added at the body, from the batch's mean charged angle."""
    from ..model.linkage import simulate
    from ..robot import Payload, load_robot

    ok = table[table["status"] == "ok"]
    base_row = ok.loc[_num(ok, "robot.body_mass_fraction").argmin()]
    spec = load_robot(base_row["robot.spec"])
    if spec.kind != "rhomboid":          # the curve is the linkage's
        return np.array([]), np.array([]), spec, math.nan
    charged = math.radians(float(np.nanmean(_num(ok, "charged_knee_angle_deg"))))
    m_b, m_t = spec.body_mass_kg, spec.total_mass_kg
    xs, ys = [], []
    for f in fractions:
        extra = (f * m_t - m_b) / (1.0 - f)
        if extra < 0:
            continue
        p = spec.payload_kg
        trial = spec.replace(payload_kg=Payload(body=p.body + extra, knees=p.knees, foot=p.foot))
        res = simulate(trial, charged_angle_rad=charged)
        if res.takeoff is not None:
            xs.append(trial.body_mass_fraction)
            ys.append(res.takeoff.efficiency)
    return np.array(xs), np.array(ys), spec, charged


def mass_fraction_figure(table: pd.DataFrame, groups: pd.DataFrame) -> Figure | None:
    """Efficiency against body-mass fraction per group (measured mean ± sd and the nominal
    model), with the model's curve; ``None`` unless the groups' body-mass fractions differ."""
    if "body_mass_fraction" not in groups:
        return None
    fr = groups["body_mass_fraction"].to_numpy(dtype=float)
    if np.isfinite(fr).sum() < 2 or np.nanmax(fr) - np.nanmin(fr) < 1e-3:
        return None
    lo, hi = np.nanmin(fr), np.nanmax(fr)
    xs, ys, spec, charged = _model_curve(table, np.linspace(lo, min(hi + 0.1, 0.97), 40))
    fig = Figure(figsize=(9.0, 4.5), layout="constrained")
    ax = fig.subplots()
    if len(xs):
        ax.plot(xs, ys, "k-", lw=1.2, label=f"model: {spec.name}\n+ mass at the body, charged "
                                             f"{math.degrees(charged):.1f}°")
    for k, row in groups.iterrows():
        if not math.isfinite(row.get("body_mass_fraction", math.nan)):
            continue
        colour = COLOURS[k % len(COLOURS)]
        ax.errorbar(row["body_mass_fraction"], row["efficiency.mean"],
                    yerr=row["efficiency.sd"] if math.isfinite(row["efficiency.sd"]) else None,
                    fmt="o", color=colour, capsize=4, label=f"{row['group']} (n={row['ok']})")
        sel = (table["group"] == row["group"]) & (table["status"] == "ok")
        model = _num(table[sel], "model.efficiency")
        if np.isfinite(model).any():
            ax.plot(row["body_mass_fraction"], np.nanmean(model), "o", mfc="none",
                    color=colour, ms=9)
    ax.plot([], [], "o", mfc="none", color="k", label="nominal model of each group's spec")
    ax.set_xlabel("body-mass fraction m_B / m_T")
    ax.set_ylabel("efficiency ½m_T v²/E_stored")
    ax.grid(alpha=0.3)
    fig.legend(fontsize=8, loc="outside right upper")
    return fig


BATCH_CAPTIONS = {
    "batch_trials": "The take-off knee angle (a hopper's spring length) and efficiency of each "
                    "trial (± sd); lines and bands: group mean ± sd.",
    "batch_mass_fraction": "Efficiency against body-mass fraction: group mean ± sd (filled), "
                           "each group's nominal model (open), and the model's curve.",
}
TRIAL_COLUMNS = ("takeoff.knee_angle_deg", "takeoff.com_vertical_velocity_mps", "efficiency")
"""The headline results shown for each trial of a batch (the first: its kind's stroke,
:data:`STROKE_KEYS`)."""


JOINT_ROWS = (("stiffness_per_knee", "stiffness per knee", 4, "N m/rad"),
              ("natural_angle", "natural angle", 2, "°"),
              ("damping_per_knee", "damping per knee", 5, "N m s/rad"))


def _joint_rows(joint: dict) -> list[dict]:
    """Per group: the joint fit's parameters beside the single fits' spread, and the group's
    loss budget of the efficiency."""
    out = []
    for group, res in joint.items():
        if not isinstance(res, GroupResult):
            out.append({"name": group, "reason": res})
            continue
        cells = []
        for name, label, digits, unit in JOINT_ROWS:
            value, sd = res.joint()[name]
            mean, spread, own = res.singles[name]
            cells.append(f"{label}: {plus_minus(value, sd, digits, unit)} (single trials "
                         f"{plus_minus(mean, spread, digits, unit)}, each ± "
                         f"{sd_text(own)})")
        cells.append(f"the natural angle {res.narrowed:.2g}× narrower than one trial's fit")
        if isinstance(res.budget, str):
            cells.append(f"loss budget: none ({res.budget})")
        else:
            line = res.budget["efficiency"]
            parts = ", ".join(f"{k} {plus_minus(p.value, p.sd, 3, signed=True)}"
                              for k, p in line.parts.items())
            cells.append(f"efficiency, mean of the trials: nominal model {line.nominal:.3f} → "
                         f"measured {line.measured:.3f}: {parts}")
        out.append({"name": group, "trials": len(res.trials), "cells": cells, "reason": None})
    return out


GROUPS_PER_TABLE = 4
"""Groups side by side in one table of the batch report (more: another table below), so
that the page reads at 1280 px without scrolling sideways."""


def _headed(q) -> str:
    """A quantity's column or row head, with its unit."""
    return f"{q.label} ({q.unit})" if q.unit else q.label


def batch_html(table: pd.DataFrame, groups: pd.DataFrame, images: dict[str, bytes],
               joint: dict | None = None) -> str:
    """The batch report: the groups' means ± sds of the headline results and their joint
    fits, each trial's results, and the figures."""
    quantities = {q.key: q for q in QUANTITIES}
    named = [g for _, g in groups.iterrows()]
    group_tables = [{"names": [g["group"] for g in part],
                     "trials": [f"{g['ok']} of {g['trials']}" for g in part],
                     "rows": [{"label": _headed(q), "cells": [
                         plus_minus(g[f"{q.key}.mean"], g[f"{q.key}.sd"], q.digits)
                         for g in part]} for q in QUANTITIES
                         if not q.kinds or any(np.isfinite(float(g[f"{q.key}.mean"]))
                                               for g in named)]}
                    for part in (named[i:i + GROUPS_PER_TABLE]
                                 for i in range(0, len(named), GROUPS_PER_TABLE))]
    columns = [*(_present(table, STROKE_KEYS) or [STROKE_KEYS[0]]), *TRIAL_COLUMNS[1:]]
    trial_rows = []
    for _, r in table.iterrows():
        ok = r["status"] == "ok"
        cells = [plus_minus(r.get(k), r.get(quantities[k].sd_key), quantities[k].digits)
                 for k in columns] if ok else []
        trial_rows.append({"name": r["trial"], "group": r["group"], "link": ok,
                           "error": None if ok else f"{r['status']}: {r['error']}",
                           "cells": cells,
                           "classification": str(r.get("takeoff.classification", "")),
                           "how": "reused" if r["reused"] else "analysed"})
    n_ok = int((table["status"] == "ok").sum())
    figs = [{"name": n, "data": base64.b64encode(images[n]).decode("ascii"), "caption": c,
             "wide": False} for n, c in BATCH_CAPTIONS.items() if n in images]
    return TEMPLATES.get_template("batch.html.j2").render(
        title="batch: take-off analysis", heading="Batch: take-off analysis",
        analysed=n_ok, total=len(table), failed=len(table) - n_ok,
        group_tables=group_tables, joint=_joint_rows(joint or {}),
        trial_head=[_headed(quantities[k]) for k in columns], trials=trial_rows,
        figs=figs)


def write_batch(outcomes: Sequence[Outcome], out_dir: str | Path) -> tuple[pd.DataFrame,
                                                                             pd.DataFrame]:
    """Write the batch files into ``out_dir`` (staged); returns the trial and group tables."""
    table = batch_table(outcomes)
    groups = group_table(table)
    joint = fit_groups(table, Path(out_dir))
    rows = [joint[g].row() if isinstance(joint.get(g), GroupResult) else
            {"joint.reason": joint.get(g, "")} for g in groups["group"]]
    groups = pd.concat([groups, pd.DataFrame(rows, index=groups.index)], axis=1)
    images = {}
    if (table["status"] == "ok").any():
        images["batch_trials"] = figure_png(per_trial_figure(table, groups))
        fig = mass_fraction_figure(table, groups)
        if fig is not None:
            images["batch_mass_fraction"] = figure_png(fig)
    with staged_files(Path(out_dir)) as tmp:
        table.to_csv(tmp / "batch_summary.csv", index=False)
        groups.to_csv(tmp / "batch_groups.csv", index=False)
        for name, data in images.items():
            (tmp / f"{name}.png").write_bytes(data)
        (tmp / "batch_report.html").write_text(batch_html(table, groups, images, joint),
                                               encoding="utf-8")
    return table, groups
