"""Figures of the design studies (:mod:`pipeline.sweep`), one per preset."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .. import columns as col
from .figures import ENERGY_COLOURS, ENERGY_LABELS

__all__ = ["sweep_figure"]

LINE_COLOURS = ("#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#7f7f7f", "#9467bd")
_STACK = (col.GPE, col.KE_Y_COM, col.EPE, col.KE_X, col.KE_Y_REL, col.KE_ROT, col.DISSIPATED)


def _fraction_column(key: str) -> str:
    return f"fraction_{key.removesuffix('_J')}"


def prismatic_figure(table: pd.DataFrame) -> Figure:
    groups = list(table.groupby("body_mass_fraction", sort=False))
    fig = Figure(figsize=(9.0, 8.0), layout="constrained")
    axes = fig.subplots(3, len(groups), sharex="col", squeeze=False)
    rows = (("com_vy_mps", "CoM vertical velocity (m/s)"),
            ("com_ay_g", "CoM vertical acceleration (g)"),
            ("grf_weights", "ground reaction (m_T g)"))
    for j, (fraction, g) in enumerate(groups):
        t = g[col.T].to_numpy() * 1e3
        natural = np.flatnonzero(g["spring_extension_per_length"].to_numpy() >= 1.0 - 1e-9)
        for i, (column, label) in enumerate(rows):
            ax = axes[i, j]
            ax.plot(t, g[column], color=LINE_COLOURS[j])
            ax.axvline(g["takeoff_time_s"].iloc[0] * 1e3, color="k", ls="--", lw=0.8,
                       label="take-off")
            if len(natural):
                ax.axvline(t[natural[0]], color="0.5", ls=":", lw=1.0,
                           label="spring at its natural length")
            ax.axhline(0.0, color="0.7", lw=0.6)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel(label)
        axes[1, j].axhline(-1.0, color="0.5", lw=0.6, ls="-.")
        axes[0, j].set_title(f"body-mass fraction {fraction:g}: "
                             f"{g['classification'].iloc[0]} take-off, efficiency "
                             f"{g['efficiency'].iloc[0]:.3f}", fontsize=9)
        axes[-1, j].set_xlabel("time from release (ms)")
    axes[0, 0].legend(fontsize=8, loc="lower right")
    fig.suptitle(f"Prismatic jumper at force-to-weight ratio "
                 f"{table['force_to_weight'].iloc[0]:g}", fontsize=11)
    return fig


def baton_figure(table: pd.DataFrame) -> Figure:
    groups = list(table.groupby("normalised_stiffness", sort=False))
    fig = Figure(figsize=(11.0, 6.5), layout="constrained")
    axes = fig.subplots(2, len(groups), sharex="col", squeeze=False)
    for j, (k, g) in enumerate(groups):
        t = g[col.T].to_numpy() * 1e3
        top, bottom = axes[0, j], axes[1, j]
        top.plot(t, g["angle_deg"], color="k")
        top.axhline(g["natural_angle_deg"].iloc[0], color="0.5", ls=":", label="natural angle")
        top.set_title(f"k_r/mgd = {k:g}: {g['classification'].iloc[0]} take-off at "
                      f"{g['takeoff_angle_deg'].iloc[0]:.1f}°", fontsize=9)
        for column, label, colour in (
                ("grf_spring_weights", "spring (τ_k/d) cos θ", "#1f77b4"),
                ("grf_gravity_weights", "gravity m g sin²θ", "#2ca02c"),
                ("grf_centripetal_weights", "centripetal −m d θ̇² sin θ", "#d62728"),
                ("grf_weights", "ground reaction", "k")):
            bottom.plot(t, g[column], color=colour, label=label,
                        lw=1.8 if column == "grf_weights" else 1.2)
        bottom.axhline(0.0, color="0.7", lw=0.6)
        for ax in (top, bottom):
            ax.axvline(g["takeoff_time_s"].iloc[0] * 1e3, color="k", ls="--", lw=0.8)
            ax.grid(alpha=0.3)
        bottom.set_xlabel("time from release (ms)")
    axes[0, 0].set_ylabel("rod angle θ (°)")
    axes[1, 0].set_ylabel("vertical force (m g)")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    fig.suptitle("Baton: a point mass on a rod with a torsion spring (dashed: take-off)",
                 fontsize=11)
    return fig


def payload_figure(table: pd.DataFrame) -> Figure:
    models = list(table.groupby("model", sort=False))
    fig = Figure(figsize=(10.0, 10.5), layout="constrained")
    axes = fig.subplots(len(models), 2, sharex=True, squeeze=False)
    shown = [k for k in _STACK if table[_fraction_column(k)].abs().max() > 1e-9]
    for i, (name, g) in enumerate(models):
        g = g[g["took_off"]]
        x = g["body_mass_fraction"].to_numpy()
        left, right = axes[i, 0], axes[i, 1]
        left.stackplot(x, *[g[_fraction_column(k)].to_numpy() for k in shown],
                       colors=[ENERGY_COLOURS[k] for k in shown],
                       labels=[ENERGY_LABELS[k] if i == 0 else "_" for k in shown],
                       alpha=0.85)
        left.plot(x, g["efficiency"], color="k", lw=1.5,
                  label="efficiency (vertical KE of CoM)" if i == 0 else None)
        left.set_ylim(0, 1)
        left.set_ylabel(f"{name}\nshare of stored energy at take-off")
        right.plot(x, g["normalised_jump_height"], color="k")
        right.set_ylabel("normalised jump height h/d")
        if name == "payload":
            lo, hi = x.min(), x.max()
            for ax in (left, right):
                ax.axvspan(0.0, lo, color="0.85", zorder=0)
                ax.axvspan(hi, 1.0, color="0.85", zorder=0)
            best = g.iloc[int(np.argmax(x))]
            right.plot(best["body_mass_fraction"], best["normalised_jump_height"], "o",
                       color="#d62728")
            right.annotate(f"all the payload at the body:\nefficiency {best['efficiency']:.2f}, "
                           f"h/d {best['normalised_jump_height']:.2f}",
                           (best["body_mass_fraction"], best["normalised_jump_height"]),
                           textcoords="offset points", xytext=(-12, -4), ha="right",
                           va="top", fontsize=8)
        for ax in (left, right):
            ax.set_xlim(0, 1)
            ax.grid(alpha=0.3)
    fig.legend(fontsize=8, loc="outside lower center", ncols=4)
    for ax in axes[-1]:
        ax.set_xlabel("body-mass fraction m_B / m_T")
    fig.suptitle("Mass distribution: the robot with a payload shared between body and foot "
                 "(grey: out of its reach),\nmassless legs with the same mass at body and "
                 "foot, at body and knees", fontsize=10)
    return fig


def force_figure(table: pd.DataFrame) -> Figure:
    fig = Figure(figsize=(8.0, 5.0), layout="constrained")
    ax = fig.subplots()
    for k, (name, g) in enumerate(table.groupby("model", sort=False)):
        ax.plot(g["alpha"], g["efficiency"], color=LINE_COLOURS[k % len(LINE_COLOURS)],
                lw=2.0 if name == "as built" else 1.3,
                ls="--" if name.startswith("all mass") else "-", label=name)
    current = table.attrs.get("current_alpha")
    if current:
        ax.axvline(current, color="0.4", ls=":", lw=1.0, label=f"the robot: α = {current:.1f}")
    ax.set_xscale("log")
    ax.set_xlabel("force-to-weight ratio α = F_max / m_T g")
    ax.set_ylabel("efficiency ½m_T v²/E_stored")
    ax.set_ylim(-0.02, 1.0)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title("Efficiency against force-to-weight ratio (dashed: the bounds)", fontsize=10)
    return fig


def height_figure(table: pd.DataFrame) -> Figure:
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.subplots()
    g = table[table["model"] == "as built"]
    ax.plot(g["alpha"], g["ideal_spring_h_per_d"], "k--", label="ideal spring, no inertia: "
                                                               "h/d = α")
    ax.plot(g["alpha"], g["linear_spring_h_per_d"].clip(lower=1e-3), "k:",
            label="linear spring, no inertia: (α − 1)/2")
    for k, (name, g) in enumerate(table.groupby("model", sort=False)):
        ax.plot(g["alpha"], g["normalised_jump_height"].where(g["took_off"]),
                color=LINE_COLOURS[k], label=f"the robot, {name}")
    current = table.attrs.get("current_alpha")
    if current:
        points = {name: float(np.interp(math.log(current), np.log(g["alpha"]),
                                        g["normalised_jump_height"]))
                  for name, g in table.groupby("model", sort=False)}
        ax.plot([current], [points["as built"]], "o", mfc="white", mec="k", ms=8,
                label=f"the robot at α = {current:.1f}")
        ax.plot([current], [points["inertia removed"]], "o", color="#ff7f0e", ms=8,
                label="… with its inertia removed")
        ax.annotate("", (current, points["inertia removed"]), (current, points["as built"]),
                    arrowprops={"arrowstyle": "->", "color": "0.3"})
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(bottom=0.05)
    ax.set_xlabel("force-to-weight ratio α = F_max / m_T g")
    ax.set_ylabel("normalised jump height h/d")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title("Normalised jump height against force-to-weight ratio, with the bounds",
                 fontsize=10)
    return fig


def what_if_figure(table: pd.DataFrame) -> Figure:
    fig = Figure(figsize=(10.0, 4.5), layout="constrained")
    axes = fig.subplots(1, 2, sharex=True)
    moved = table["moved"].iloc[0]
    for k, (factor, g) in enumerate(table.groupby("stiffness_factor", sort=False)):
        label = f"springs × {factor:g} (α = {g['force_to_weight'].iloc[0]:.1f})"
        x = 100.0 * g["share_moved"]
        for ax, column in zip(axes, ("efficiency", "normalised_jump_height")):
            ax.plot(x, g[column], "o-", ms=3, color=LINE_COLOURS[k % len(LINE_COLOURS)],
                    label=label)
    axes[0].set_ylabel("efficiency ½m_T v²/E_stored")
    axes[1].set_ylabel("normalised jump height h/d")
    for ax in axes:
        ax.set_xlabel(f"share of the mass moved, {moved} (%)" if moved != "none" else
                      "(no mass moved)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return fig


_FIGURES = {"prismatic": prismatic_figure, "baton": baton_figure, "payload": payload_figure,
            "force": force_figure, "height": height_figure, "what-if": what_if_figure}


def sweep_figure(name: str, table: pd.DataFrame) -> Figure:
    """The figure of a preset (or ``"what-if"``) from its table."""
    return _FIGURES[name](table)
