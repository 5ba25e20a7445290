"""A flight's outputs: the figure of its ground clearance and CoM height against time (the
paper's Fig. 7(e)), its rows in a report, and the folder of a flight clip analysed on its own
(``summary.json``, ``flight.csv``, ``flight.png``, ``report.html``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from .. import G_MPS2
from ..output import staged_dir
from ..summary import FlightSummary
from . import plus_minus

if TYPE_CHECKING:
    from ..analysis import TrialResult
    from ..flight import FlightResult

__all__ = ["flight_figure", "flight_rows", "write_flight", "FLIGHT_CAPTION", "FLIGHT_FILES"]

FLIGHT_FILES = ("summary.json", "flight.csv", "flight.png", "report.html")

FLIGHT_CAPTION = ("The flight from the flight camera: the body marker B's height above the "
                  "ground and the CoM's, measured (dots) and the CoM's flight fitted with "
                  "gravity and air drag (line), against time from the take-off; the CoM's "
                  "drag-free rise from the same take-off (dashed) and the apexes (±1 sd).")


def flight_figure(flight: FlightResult, takeoff: TrialResult | None = None) -> Figure:
    """B's clearance and the CoM's height against time after the take-off: measured, the
    fitted flight, the drag-free flight from the take-off and the apexes. With the take-off
    clip's result (``takeoff``), its CoM height before and just after the take-off (on the
    same clock: the take-offs put together) and its predicted apex."""
    tab = flight.table
    tau = tab["time_after_takeoff_s"].to_numpy()
    fig = Figure(figsize=(9.0, 4.6), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(tau * 1e3, tab["B_y_m"], ".", ms=4, color="#1f77b4",
            label="B (top of the body), measured")
    ax.plot(tau * 1e3, tab["com_y_m"], ".", ms=4, color="#2ca02c", label="CoM, measured")
    fit = tab["in_flight_fit"].to_numpy(bool)
    ax.plot(tau[fit] * 1e3, tab["com_y_fit_m"][fit], "-", color="#2ca02c", lw=1.2,
            label=f"CoM fitted: g {flight.trajectory.gravity_mps2:.3f} m/s², "
                  f"drag k {flight.trajectory.drag_per_m:.4f} /m")
    s = takeoff.summary.flight if takeoff is not None and takeoff.summary.flight is not None \
        else flight.flight_summary()
    vy = s.com_takeoff_vertical_velocity_mps
    grid = np.linspace(0.0, max(float(np.nanmax(tau)), 0.0), 200)
    ax.plot(grid * 1e3, s.com_takeoff_height_m + vy * grid - 0.5 * G_MPS2 * grid ** 2, "--",
            color="#2ca02c", lw=0.9, label="CoM without drag (v²/2g)")
    top = plus_minus(s.top_apex_clearance_m, s.top_apex_clearance_sd_m, 4, "m")
    ax.errorbar([s.top_apex_time_s * 1e3], [s.top_apex_clearance_m],
                yerr=[s.top_apex_clearance_sd_m], xerr=[s.top_apex_time_sd_s * 1e3], fmt="o",
                color="#d62728", ms=5, capsize=3, label=f"B's apex {top}")
    gain = plus_minus(s.com_apex_gain_m, s.com_apex_gain_sd_m, 4, "m")
    ax.errorbar([s.com_apex_time_s * 1e3], [s.com_takeoff_height_m + s.com_apex_gain_m],
                yerr=[s.com_apex_gain_sd_m], fmt="s", color="#9467bd", ms=5, capsize=3,
                label=f"CoM's apex, rising {gain}")
    if takeoff is not None:
        ts = takeoff.timeseries
        t_to = takeoff.summary.takeoff.time.value
        ax.plot((ts["t_s"] - t_to) * 1e3, ts["com_y_m"], "-", color="#ff7f0e", lw=1.5,
                label="CoM, high-speed clip")
        predicted = flight.com_takeoff_height_m + s.predicted_com_apex_gain_m \
            if s.predicted_com_apex_gain_m is not None else None
        if predicted is not None:
            ax.axhline(predicted, color="#ff7f0e", ls=":", lw=1.0,
                       label="CoM's apex predicted by the high-speed clip (v²/2g)")
    ax.axvline(0.0, color="0.5", lw=0.8, ls="--")
    ax.set_xlabel("time from take-off (ms)")
    ax.set_ylabel("height above the ground (m)")
    ax.legend(fontsize=7.5, loc="lower center")
    ax.grid(alpha=0.3)
    return fig


def flight_rows(s: FlightSummary):
    """The report's rows of a flight (:class:`~pipeline.report.trial.Row`)."""
    from .trial import Row

    ms = 1e3
    when = plus_minus(s.top_apex_time_s * ms, s.top_apex_time_sd_s * ms, 1, "ms")
    com_when = plus_minus(s.com_apex_time_s * ms, s.com_apex_time_sd_s * ms, 1, "ms")
    rows = [
        Row("apex of B's ground clearance", plus_minus(s.top_apex_clearance_m,
                                                       s.top_apex_clearance_sd_m, 4, "m"),
            strong=True, note=f" at {when} after the take-off"),
        Row("CoM's rise to its apex", plus_minus(s.com_apex_gain_m, s.com_apex_gain_sd_m, 4,
                                                 "m"),
            note=f" from {s.com_takeoff_height_m:.4f} m at the take-off, apex {com_when} "
                 "after it"),
    ]
    if s.predicted_com_apex_gain_m is not None:
        rows += [
            Row("predicted by the high-speed clip (v²/2g)",
                plus_minus(s.predicted_com_apex_gain_m, s.predicted_com_apex_gain_sd_m, 4, "m")),
            Row("shortfall of the measured rise", plus_minus(s.apex_gain_shortfall_m,
                                                             s.apex_gain_shortfall_sd_m, 4, "m"),
                strong=True, note=" (what drag and the motion after the take-off cost)"),
            Row("the clips' clocks", f"the flight clip's take-off at "
                                     f"{s.takeoff_time_s * 1e3:.2f} ms of its own, "
                                     f"{s.clock_offset_s * 1e3:+.2f} ms from the high-speed "
                                     "clip's"),
        ]
    rows += [
        Row("flight's gravity (a check of scale and frame rate)",
            plus_minus(s.gravity_mps2, s.gravity_sd_mps2, 3, "m/s²"),
            note=f" (drag k {plus_minus(s.drag_per_m, s.drag_sd_per_m, 4, '/m')}; fit RMS "
                 f"{s.fit_rms_m * 1e3:.2f} mm over {s.frames_fitted} frames)"),
        Row("take-off in the flight clip",
            plus_minus(s.takeoff_time_s * ms, s.takeoff_sd_s * ms, 2, "ms")
            + ", the CoM leaving at " + plus_minus(s.com_takeoff_vertical_velocity_mps,
                                                   s.com_takeoff_vertical_velocity_sd_mps, 3,
                                                   "m/s")),
        Row("rotation (B–F axis, + anticlockwise)",
            plus_minus(s.rotation_rate_degps, s.rotation_sd_degps, 1, "°/s")),
    ]
    return rows


def flight_png(flight: FlightResult, takeoff: TrialResult | None = None) -> bytes:
    from .trial import figure_png

    return figure_png(flight_figure(flight, takeoff))


def write_flight(flight: FlightResult, out_dir: Path, name: str, *,
                 extra: dict[str, str] | None = None) -> Path:
    """Write ``out_dir/<name>/`` for a flight clip analysed on its own (staged: it replaces an
    earlier folder of the program's only when complete)."""
    from .trial import TEMPLATES, Row, _figures

    final = Path(out_dir) / name
    summary = flight.summary(name)
    png = flight_png(flight)
    s = summary.flight
    quality = [
        Row("video", f"{summary.video.path}: {summary.video.frames} frames, "
                     f"{summary.video.width}×{summary.video.height}, {summary.video.fps:g} fps"),
        Row("markers", f"B and F, {summary.tracking.marker_diameter_px:.1f} px; exposure "
                       f"{summary.tracking.exposure_s * 1e3:.2f} ms "
                       f"({summary.tracking.exposure_source})"),
        Row("scale", f"{summary.calibration.metres_per_px * 1e3:.3f} mm per pixel at the "
                     f"robot, from {summary.calibration.scale_source}"),
        Row("gravity axis", f"roll {summary.calibration.roll_deg:.2f}° from "
                            f"{summary.calibration.roll_source}")]
    html = TEMPLATES.get_template("trial.html.j2").render(
        title=f"{name}: flight", heading=f"Flight {name}",
        note=f"{summary.robot.name}; analysed by {summary.program_version}. Values ± one sd.",
        headline=flight_rows(s),
        before=[{"title": "Warnings", "rows": [Row("", w) for w in summary.warnings]}]
        if summary.warnings else [],
        figs=_figures({"flight": png}, {"flight": FLIGHT_CAPTION}),
        after=[{"title": "Measurement", "rows": quality}])
    with staged_dir(final) as tmp:
        for fname, text in (extra or {}).items():
            (tmp / fname).write_text(text, encoding="utf-8")
        (tmp / "summary.json").write_text(json.dumps(summary.to_dict(), indent=2) + "\n")
        flight.table.to_csv(tmp / "flight.csv", index=False)
        (tmp / "flight.png").write_bytes(png)
        (tmp / "report.html").write_text(html, encoding="utf-8")
    return final
