"""Matplotlib figures (object API, no global pyplot state: safe in worker processes)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .. import columns as col

__all__ = ["model_kinematics_figure", "energy_breakdown_figure", "budget_figure",
           "ENERGY_LABELS", "BUDGET_LABELS"]

BUDGET_LABELS = {"spring": "spring\n(its fit)", "damping": "damping", "charge": "charge",
                 "residual": "residual\n(not modelled)"}
"""The loss budget's parts as the figure names them."""

ENERGY_LABELS = {
    col.GPE: "gravitational (GPE)",
    col.KE_Y_COM: "vertical KE of CoM",
    col.EPE: "elastic (EPE)",
    col.KE_X: "horizontal KE",
    col.KE_Y_REL: "vertical KE relative to CoM",
    col.KE_ROT: "rotational KE",
    col.DISSIPATED: "dissipated (damping)",
}
ENERGY_COLOURS = {
    col.GPE: "#8c564b", col.KE_Y_COM: "#d62728", col.EPE: "#1f77b4", col.KE_X: "#2ca02c",
    col.KE_Y_REL: "#ff7f0e", col.KE_ROT: "#9467bd", col.DISSIPATED: "#7f7f7f",
}


def model_kinematics_figure(ts: pd.DataFrame, *, title: str = "") -> Figure:
    """Knee angle and CoM vertical velocity against time (model time series)."""
    fig = Figure(figsize=(7.0, 5.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    t_ms = ts[col.T].to_numpy() * 1e3
    ax1.plot(t_ms, np.degrees(ts[col.KNEE_ANGLE]), color="k")
    ax1.set_ylabel("knee angle θ (°)")
    ax2.plot(t_ms, ts[col.COM_VY], color="#d62728")
    ax2.set_ylabel("CoM vertical velocity (m/s)")
    ax2.set_xlabel("time from release (ms)")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.axvline(t_ms[-1], color="0.5", ls="--", lw=1)
    ax1.annotate("take-off", (t_ms[-1], ax1.get_ylim()[0]), rotation=90, va="bottom",
                 ha="right", color="0.4", fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def energy_breakdown_figure(ts: pd.DataFrame, stored_energy_J: float, *,
                            title: str = "") -> Figure:
    """The stored energy split into its components, stacked against time."""
    fig = Figure(figsize=(7.0, 4.2))
    fig.subplots_adjust(left=0.09, right=0.9, bottom=0.12, top=0.9)
    ax = fig.subplots()
    t_ms = ts[col.T].to_numpy() * 1e3
    keys = [k for k in (col.GPE, col.KE_Y_COM, col.EPE, col.KE_X, col.KE_Y_REL, col.KE_ROT,
                        col.DISSIPATED) if k in ts and np.any(ts[k].to_numpy() > 0)]
    ax.stackplot(t_ms, *[ts[k].to_numpy() for k in keys],
                 labels=[ENERGY_LABELS[k] for k in keys],
                 colors=[ENERGY_COLOURS[k] for k in keys], alpha=0.85)
    ax.axhline(stored_energy_J, color="k", lw=1, ls="--", label="stored energy")
    ax.secondary_yaxis("right", functions=(lambda e: 100.0 * e / stored_energy_J,
                                           lambda p: p * stored_energy_J / 100.0)
                       ).set_ylabel("share of stored energy (%)")
    ax.set_xlim(t_ms[0], t_ms[-1])
    ax.set_ylim(0, stored_energy_J * 1.08)
    ax.set_xlabel("time from release (ms)")
    ax.set_ylabel("energy (J)")
    handles, labels = ax.get_legend_handles_labels()  # legend top-down as the stack
    order = list(range(len(keys)))[::-1] + list(range(len(keys), len(handles)))
    ax.legend([handles[i] for i in order], [labels[i] for i in order], loc="center left",
              fontsize=8, framealpha=0.9)
    ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def budget_figure(line, *, label: str = "efficiency", title: str = "") -> Figure:
    """A waterfall from the nominal model's value down (or up) to the measured one: each part
    of a :class:`pipeline.budget.BudgetLine` a bar from where the previous ended, ±1 sd."""
    fig = Figure(figsize=(6.0, 3.2), layout="constrained")
    ax = fig.subplots()
    names = ["nominal\nmodel", *(BUDGET_LABELS[k] for k in line.parts), "measured"]
    level = line.nominal
    ax.bar(0, line.nominal, color="#1f77b4", width=0.6)
    for i, part in enumerate(line.parts.values(), start=1):
        ax.bar(i, part.value, bottom=level, width=0.6,
               color="#d62728" if part.value < 0 else "#2ca02c")
        ax.errorbar(i, level + part.value, yerr=part.sd, color="black", capsize=3, lw=1)
        ax.plot([i - 1.3, i + 0.3], [level, level], color="grey", lw=0.6, ls=":")
        level += part.value
    ax.bar(len(names) - 1, line.measured, color="#7f7f7f", width=0.6)
    values = [line.nominal, line.measured]
    span = max(values) - min(values)
    lows = [line.nominal + sum(p.value for p in list(line.parts.values())[:k])
            for k in range(len(line.parts) + 1)]
    low, high = min(lows + values), max(lows + values)
    pad = max(0.15 * (high - low), 0.02 * abs(high), span * 0.1, 1e-12)
    ax.set_ylim(low - pad, high + pad)
    for x, value in ((0, line.nominal), (len(names) - 1, line.measured)):
        ax.annotate(f"{value:.4g}", (x, value), ha="center", va="bottom", fontsize=8,
                    xytext=(0, 2), textcoords="offset points")
    ax.set_xticks(range(len(names)), names, fontsize=8)
    ax.set_ylabel(label)
    if title:
        ax.set_title(title, fontsize=10)
    return fig
