"""The batch outputs: ``batch_summary.csv``, ``batch_groups.csv``, ``batch_report.html``."""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ..batch import GROUP_METRICS, Outcome, batch_table, group_table
from ..output import staged_files
from . import plus_minus
from .trial import CSS, figure_png

__all__ = ["write_batch", "per_trial_figure", "mass_fraction_figure", "batch_html"]

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")


def _num(table: pd.DataFrame, column: str) -> np.ndarray:
    if column not in table:
        return np.full(len(table), np.nan)
    return pd.to_numeric(table[column], errors="coerce").to_numpy(dtype=float)


def per_trial_figure(table: pd.DataFrame, groups: pd.DataFrame) -> Figure:
    """Take-off knee angle and efficiency of every trial (± sd), coloured by group, with
    each group's mean ± sd as a band."""
    fig = Figure(figsize=(9.0, 6.0), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    x = np.arange(len(table))
    panels = (("takeoff.knee_angle_deg", "takeoff.knee_angle_sd_deg", "take-off knee angle (°)"),
              ("efficiency", "efficiency_sd", "efficiency ½m_T v²/E_stored"))
    for ax, (column, sd_column, label) in zip(axes, panels):
        y, sd = _num(table, column), _num(table, sd_column)
        for k, group in enumerate(groups["group"]):
            colour = COLOURS[k % len(COLOURS)]
            sel = (table["group"] == group).to_numpy()
            ok = sel & np.isfinite(y)
            if ok.any():
                ax.errorbar(x[ok], y[ok], yerr=sd[ok], fmt="o", color=colour, capsize=3,
                            label=group if column == "takeoff.knee_angle_deg" else None)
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


def _link(name: str) -> str:
    return f"<a href='{html.escape(name)}/report.html'>{html.escape(name)}</a>"


def batch_html(table: pd.DataFrame, groups: pd.DataFrame, images: dict[str, bytes]) -> str:
    head = "".join(f"<th>{html.escape(label)}{' (' + unit + ')' if unit else ''}</th>"
                   for label, unit, _ in GROUP_METRICS.values())
    group_rows = []
    for _, g in groups.iterrows():
        cells = "".join(
            f"<td>{plus_minus(g[f'{c}.mean'], g[f'{c}.sd'], d)}</td>"
            for c, (_, _, d) in GROUP_METRICS.items())
        group_rows.append(f"<tr><th>{html.escape(g['group'])}</th><td>{g['ok']} of "
                          f"{g['trials']}</td>{cells}</tr>")
    trial_rows = []
    for _, r in table.iterrows():
        if r["status"] == "ok":
            cells = (f"<td>{plus_minus(r.get('takeoff.knee_angle_deg'), r.get('takeoff.knee_angle_sd_deg'), 1, '°')}</td>"
                     f"<td>{plus_minus(r.get('takeoff.com_vertical_velocity_mps'), r.get('takeoff.com_vertical_velocity_sd_mps'), 3, 'm/s')}</td>"
                     f"<td>{plus_minus(r.get('efficiency'), r.get('efficiency_sd'), 3)}</td>"
                     f"<td>{html.escape(str(r.get('takeoff.classification', '')))}</td>"
                     f"<td>{'reused' if r['reused'] else 'analysed'}</td>")
            name = _link(r["trial"])
        else:
            cells = f"<td colspan='5' class='error'>failed: {html.escape(r['error'])}</td>"
            name = html.escape(r["trial"])
        trial_rows.append(f"<tr><th>{name}</th><td>{html.escape(r['group'])}</td>{cells}</tr>")
    figs = "".join(
        f"<figure><img alt='{n}' src='data:image/png;base64,"
        f"{base64.b64encode(b).decode('ascii')}'><figcaption>{html.escape(c)}</figcaption>"
        f"</figure>" for n, b, c in (
            (n, images[n], cap) for n, cap in (
                ("batch_trials", "Take-off knee angle and efficiency of each trial (± sd); "
                                 "lines and bands: group mean ± sd."),
                ("batch_mass_fraction", "Efficiency against body-mass fraction: group mean ± "
                                        "sd (filled), each group's nominal model (open), and "
                                        "the model's curve."))
            if n in images))
    n_ok = int((table["status"] == "ok").sum())
    failed = len(table) - n_ok
    status = f"{n_ok} of {len(table)} trials analysed" + (
        f"; <span class='error'>{failed} failed</span>" if failed else "")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>batch: take-off analysis</title>
<style>{CSS} .error{{color:#b00020}} .wide td,.wide th{{font-size:0.9em}}</style></head>
<body>
<h1>Batch: take-off analysis</h1>
<p class="note">{status}. Group values are mean ± sample sd over the trials analysed;
trial values are ± one sd. Groups are trials with the same labels and robot spec.</p>
<h2>Groups</h2>
<div style="overflow-x:auto"><table class="wide"><tr><th>group</th><th>trials</th>{head}</tr>
{''.join(group_rows)}</table></div>
<h2>Trials</h2>
<table><tr><th>trial</th><th>group</th><th>take-off knee angle</th><th>CoM velocity</th>
<th>efficiency</th><th>class</th><th></th></tr>
{''.join(trial_rows)}</table>
<h2>Figures</h2>{figs}
<script>document.body.dataset.imagesLoaded = Array.from(document.images)
  .filter(i => i.complete && i.naturalWidth > 0).length;</script>
</body></html>
"""


def write_batch(outcomes: Sequence[Outcome], out_dir: str | Path) -> tuple[pd.DataFrame,
                                                                             pd.DataFrame]:
    """Write the batch files into ``out_dir`` (staged); returns the trial and group tables."""
    table = batch_table(outcomes)
    groups = group_table(table)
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
        (tmp / "batch_report.html").write_text(batch_html(table, groups, images),
                                               encoding="utf-8")
    return table, groups
