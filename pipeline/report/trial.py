"""The per-trial outputs: figures, ``summary.json``, CSV tables and a self-contained HTML report.

Everything goes into a staging folder that replaces ``DIR/<stem>/`` only when complete.
"""

from __future__ import annotations

import base64
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import cv2
import jinja2
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from .. import columns as col
from ..analysis import TrialResult, askew
from ..turn import FLIGHT_FRAMES as TURN_FLIGHT_FRAMES
from ..frames.video import open_video, to_8bit
from ..output import staged_dir
from ..summary import ENERGY_LABELS, CalibrationInfo, Gap, TrialSummary, summary_rows
from . import plus_minus
from .figures import BUDGET_LABELS, budget_figure, energy_breakdown_figure
from .flight import flight_rows

__all__ = ["write_trial", "trial_images", "FIGURES", "StripFrames", "strip_frames"]

FIGURES = ("kinematics", "energy", "budget", "frames", "flight")
MODEL_COLOURS = {"fit": "#1f77b4", "nominal": "#ff7f0e"}


def _events(ax, result: TrialResult, t0_ms: float) -> None:
    kin = result.kinematics
    for t, label in ((kin.release_time.value, "release"), (kin.takeoff_time.value, "take-off")):
        ax.axvline(t * 1e3 + t0_ms, color="0.45", ls="--", lw=1)
        ax.annotate(label, (t * 1e3 + t0_ms, 1.0), xycoords=("data", "axes fraction"),
                    rotation=90, va="top", ha="right", fontsize=8, color="0.35",
                    annotation_clip=True)     # not drawn outside the panel's window


def _model_series(result: TrialResult):
    """Model time series on the clip's clock: (name, t_s, DataFrame); none for a model-free
    marker set."""
    out = []
    if result.fit is None:
        return out
    for name, res, t_release in (("fit", result.fit.model, result.fit.release_time.value),
                                 ("nominal", result.nominal, result.kinematics.release_time.value)):
        ts = res.timeseries
        out.append((name, ts[col.T].to_numpy() + t_release, ts))
    return out


def _window(result: TrialResult, t0_ms: float) -> tuple[float, float]:
    kin = result.kinematics
    return ((kin.release_time.value - 0.008) * 1e3 + t0_ms,
            (kin.takeoff_time.value + 0.030) * 1e3 + t0_ms)


def _finish(ax, result: TrialResult, t0_ms: float, ylabel: str,
            xlim: tuple[float, float] | None = None, legend: str = "lower right") -> None:
    """Release and take-off marked, the window, labels and legend of a time panel (the
    legend clear of the event labels at the top)."""
    _events(ax, result, t0_ms)
    ax.set_xlim(*(xlim or _window(result, t0_ms)))
    ax.set_xlabel("time (ms)")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7, loc=legend)


def _shown(stroke) -> tuple[float, str]:
    """How a stroke is plotted: the factor from its unit, and the axis's unit."""
    return (math.degrees(1.0), "°") if stroke.is_angle else (1e3, "mm")


def knee_angle_panel(ax, result: TrialResult, t0_ms: float = 0.0) -> None:
    """The kind's stroke (the knee angle; a hopper's spring length), measured and modelled,
    with its natural value dotted."""
    kin = result.kinematics
    ts = kin.timeseries
    st = result.spec.stroke
    factor, unit = _shown(st)
    t = ts[col.T].to_numpy() * 1e3 + t0_ms
    ax.plot(t, ts[st.raw_column] * factor, ".", ms=3, color="k", label="measured")
    for name, tm, mts in _model_series(result):
        ax.plot(tm * 1e3 + t0_ms, mts[st.column] * factor, color=MODEL_COLOURS[name],
                lw=1.4, label=f"{name} model")
    ax.axhline(st.natural * factor, color="0.6", lw=0.8, ls=":")
    _finish(ax, result, t0_ms, "knee angle θ (°)" if result.spec.kind == "rhomboid" else
            f"{st.name} ({unit})")


def com_velocity_panel(ax, result: TrialResult, t0_ms: float = 0.0) -> None:
    kin = result.kinematics
    ts = kin.timeseries
    t = ts[col.T].to_numpy() * 1e3 + t0_ms
    v, sd = ts[col.COM_VY].to_numpy(), ts[col.COM_VY + "_sd"].to_numpy()
    lo, hi = _window(result, t0_ms)
    shown = (t >= lo) & (t <= hi) & np.isfinite(v)
    ax.fill_between(t[shown], (v - 2 * sd)[shown], (v + 2 * sd)[shown], color="#d62728",
                    alpha=0.25, lw=0, label="measured ±2 sd")
    ax.plot(t, v, color="#d62728", lw=1.4, label="measured (RTS smoothed)")
    for name, tm, mts in _model_series(result):
        ax.plot(tm * 1e3 + t0_ms, mts[col.COM_VY], color=MODEL_COLOURS[name], lw=1.0,
                ls="--", label=f"{name} model")
    ax.errorbar([kin.takeoff_time.value * 1e3 + t0_ms], [kin.takeoff_com_vy.value],
                yerr=[2 * kin.takeoff_com_vy.sd], fmt="o", ms=4, color="k",
                label="take-off velocity (ballistic fit)")
    top = float(np.nanmax(v[shown])) if shown.any() else 1.0
    ax.set_ylim(-0.08 * top, 1.15 * top)
    _finish(ax, result, t0_ms, "CoM vertical velocity (m/s)", (lo, hi))


def stroke_panel(ax, result: TrialResult, t0_ms: float = 0.0) -> None:
    kin = result.kinematics
    ts = kin.timeseries
    t = ts[col.T].to_numpy() * 1e3 + t0_ms
    ax.plot(t, ts[col.STROKE], color="k", lw=1.4,
            label="measured" if result.spec.kind == "markers" else "measured |BF| / d")
    spec = result.spec
    for name, tm, mts in _model_series(result):
        if spec.kind == "baton":                  # a rigid rod: |BF| is d throughout
            stroke = np.ones(len(tm))
        else:
            stroke = np.sin(mts[col.KNEE_ANGLE] / 2) if spec.kind == "rhomboid" else \
                mts[spec.stroke.column] / spec.characteristic_length_m
        ax.plot(tm * 1e3 + t0_ms, stroke, color=MODEL_COLOURS[name],
                lw=1.0, ls="--", label=f"{name} model")
    _finish(ax, result, t0_ms, {"baton": "rod length |BF| / d (rigid: 1)",
                                "markers": "CoM height / the markers' span"}.get(
        spec.kind, "normalised stroke |BF| / d"))


def foot_height_panel(ax, result: TrialResult, t0_ms: float = 0.0) -> None:
    kin = result.kinematics
    ts = kin.timeseries
    t = ts[col.T].to_numpy() * 1e3 + t0_ms
    ax.plot(t, ts["foot_y_raw_m"] * 1e3, ".", ms=3, color="k", label="measured")
    ax.plot(t, ts[col.FOOT_Y] * 1e3, color="#2ca02c", lw=1.2, label="smoothed")
    lo, hi = kin.takeoff_time.value * 1e3 + t0_ms - 15, kin.takeoff_time.value * 1e3 + t0_ms + 15
    sel = (t > lo) & (t < hi)
    top = np.nanmax(ts["foot_y_raw_m"].to_numpy()[sel]) * 1e3 if sel.any() else 1.0
    ax.set_ylim(-0.05 * top - 0.05, 1.05 * top + 0.05)
    _finish(ax, result, t0_ms, "foot height (mm)", (lo, hi), legend="upper left")


def kinematics_figure(result: TrialResult, offset: int = 0) -> Figure:
    """Knee angle, CoM velocity, stroke and foot height (2 × 2), events marked; times on the
    video's clock (``offset``: the first frame analysed)."""
    t0_ms = 1e3 * offset / result.kinematics.fps
    fig = Figure(figsize=(11.0, 7.2))  # a fixed layout: constrained layout doubles the cost
    fig.subplots_adjust(left=0.07, right=0.985, bottom=0.08, top=0.97, wspace=0.22, hspace=0.28)
    axes = fig.subplots(2, 2)
    for ax, panel in zip(axes.ravel(), (knee_angle_panel, com_velocity_panel, stroke_panel,
                                        foot_height_panel)):
        ax.grid(alpha=0.3)
        panel(ax, result, t0_ms)
        ax.xaxis.set_major_locator(MaxNLocator(6))  # fewer tick labels: text is what costs
        ax.yaxis.set_major_locator(MaxNLocator(5))
    return fig


def stance_figure(result: TrialResult, offset: int = 0) -> Figure:
    """A trial without take-off: the knee angle from before the release to the clip's end,
    measured (raw and smoothed ±2 sd) with the fitted and the nominal model."""
    kin = result.kinematics
    t0_ms = 1e3 * offset / kin.fps
    fig = Figure(figsize=(11.0, 4.2))
    fig.subplots_adjust(left=0.07, right=0.985, bottom=0.13, top=0.95)
    ax = fig.subplots()
    ax.grid(alpha=0.3)
    ts = kin.timeseries
    st = result.spec.stroke
    factor, unit = _shown(st)
    t = ts[col.T].to_numpy() * 1e3 + t0_ms
    th, sd = ts[st.column] * factor, ts[st.column + "_sd"] * factor
    ax.plot(t, ts[st.raw_column] * factor, ".", ms=2, color="0.55", label="measured")
    ax.fill_between(t, th - 2 * sd, th + 2 * sd, color="k", alpha=0.2, lw=0)
    ax.plot(t, th, color="k", lw=1.2, label="measured (RTS smoothed, ±2 sd)")
    for name, tm, mts in _model_series(result):
        ax.plot(tm * 1e3 + t0_ms, mts[st.column] * factor, color=MODEL_COLOURS[name],
                lw=1.4, label=f"{name} model")
    ax.axvline(kin.release_time.value * 1e3 + t0_ms, color="0.45", ls="--", lw=1)
    ax.set_xlim(max(kin.release_time.value - 0.02, 0.0) * 1e3 + t0_ms, t[-1])
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("knee angle θ (°)" if result.spec.kind == "rhomboid" else
                  f"{st.name} ({unit})")
    ax.legend(fontsize=8, loc="lower right")
    return fig


def energy_figure(result: TrialResult) -> Figure:
    res = result.fit.model
    fig = energy_breakdown_figure(res.timeseries, res.stored_energy_J,
                                  title="energy breakdown of the fitted model")
    return fig


@dataclass(frozen=True)
class StripFrames:
    """The frames of the report's strip, on the tracks' clock: ``wide`` from just before the
    release into the flight, ``takeoff`` each frame from two before the take-off to two after
    (the frame nearest the take-off in the middle)."""

    wide: tuple[int, ...]
    takeoff: tuple[int, ...]

    @property
    def all(self) -> list[int]:
        return sorted(set(self.wide) | set(self.takeoff))


def strip_frames(result: TrialResult, n: int = 6) -> StripFrames:
    kin = result.kinematics
    last = result.tracks.n_frames - 1
    times = np.linspace(kin.release_time.value - 0.003, min(kin.takeoff_time.value + 0.03,
                                                       last / kin.fps), n)
    wide = sorted({int(np.clip(round(t * kin.fps), 0, last)) for t in times})
    at = int(round(kin.takeoff_time.value * kin.fps))
    takeoff = sorted({int(np.clip(at + d, 0, last)) for d in range(-2, 3)})
    return StripFrames(tuple(wide), tuple(takeoff))


def _tiles(result: TrialResult, frames: dict[int, np.ndarray], idx, origin, *, offset: int,
           height_px: int, decimals: int) -> np.ndarray:
    """One row of the strip: the frames ``idx`` cropped to where the markers move in them,
    zoomed to ``height_px``, the tracked markers drawn, each labelled underneath with its
    frame number in the clip and its time from the take-off."""
    kin = result.kinematics
    pos = result.tracks.positions() - np.asarray(origin, float)
    pts = np.concatenate([pos[i][np.isfinite(pos[i]).all(axis=1)] for i in idx])
    radius = result.tracks.marker_radius_px
    pad = 6 * radius
    h, w = frames[idx[0]].shape[:2]
    x0, x1 = int(max(pts[:, 0].min() - pad, 0)), int(min(pts[:, 0].max() + pad, w))
    y0, y1 = int(max(pts[:, 1].min() - pad, 0)), int(min(pts[:, 1].max() + pad, h))
    zoom = height_px / max(y1 - y0, 1)
    colours = [(60, 60, 255), (60, 210, 60), (255, 140, 40), (0, 210, 255)]
    bits = int(result.tracks.video.get("bit_depth", 8))
    tiles = []
    for i in idx:
        crop = cv2.cvtColor(np.ascontiguousarray(to_8bit(frames[i][y0:y1, x0:x1], bits)),
                            cv2.COLOR_GRAY2BGR)
        crop = cv2.resize(crop, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_LINEAR)
        for k, name in enumerate(result.tracks.joints):
            x, y = pos[i, k]
            if np.isfinite(x):
                c = (int(round((x - x0 + 0.5) * zoom - 0.5)), int(round((y - y0 + 0.5) * zoom
                                                                       - 0.5)))
                colour = colours[3 * k if len(result.tracks.joints) == 2 else k % 4]
                cv2.circle(crop, c, int(1.6 * radius * zoom), colour, 1, cv2.LINE_AA)
                cv2.putText(crop, name, (c[0] + 9, c[1] - 9), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                            colour, 1, cv2.LINE_AA)
        ms = (i / kin.fps - kin.takeoff_time.value) * 1e3
        band = np.full((38, max(crop.shape[1], 96), 3), 255, np.uint8)
        for line, text in enumerate((f"frame {offset + i}", f"{ms:+.{decimals}f} ms")):
            cv2.putText(band, text, (4, 15 + 17 * line), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                        (30, 30, 30), 1, cv2.LINE_AA)
        if band.shape[1] > crop.shape[1]:
            crop = cv2.copyMakeBorder(crop, 0, 0, 0, band.shape[1] - crop.shape[1],
                                      cv2.BORDER_CONSTANT, value=(255, 255, 255))
        tiles.append(np.vstack([crop, band]))
        tiles.append(np.full((tiles[-1].shape[0], 4, 3), 255, np.uint8))
    return np.hstack(tiles[:-1])


def frames_strip(result: TrialResult, frames: dict[int, np.ndarray], chosen: StripFrames,
                 origin: tuple[int, int] = (0, 0), *, offset: int = 0) -> np.ndarray:
    """The strip of video frames (BGR): above, ``chosen.wide`` from the release into the
    flight; below, each frame around the take-off (``chosen.takeoff``), each labelled with
    its frame number in the clip (the tracks' index + ``offset``) and its time from the
    take-off, the tracked markers drawn.

    ``frames`` maps frame indices to images (whole frames, or crops whose top-left pixel is
    ``origin`` in the frame).
    """
    rows = [_tiles(result, frames, list(chosen.wide), origin, offset=offset, height_px=300,
                   decimals=0),
            _tiles(result, frames, list(chosen.takeoff), origin, offset=offset,
                   height_px=260, decimals=1)]
    width = max(r.shape[1] for r in rows)
    rows = [cv2.copyMakeBorder(r, 0, 0, 0, width - r.shape[1], cv2.BORDER_CONSTANT,
                               value=(255, 255, 255)) for r in rows]
    return np.vstack([rows[0], np.full((10, width, 3), 255, np.uint8), rows[1]])


def strip_from_crops(result: TrialResult) -> tuple[StripFrames, dict[int, np.ndarray]] | None:
    """The strip's frames from the crops kept while tracking: the wide row's nearest kept
    (within two frames), the take-off's exactly; ``None`` where they were not kept."""
    crops = result.crops.images if result.crops is not None else {}
    if not crops:
        return None
    chosen = strip_frames(result)
    if any(i not in crops for i in chosen.takeoff):
        return None
    have = np.array(sorted(crops))
    wide = []
    for i in chosen.wide:
        j = int(have[np.argmin(np.abs(have - i))])
        if abs(j - i) <= 2:
            wide.append(j)
    if len(wide) < 3:
        return None
    kept = StripFrames(tuple(sorted(set(wide))), chosen.takeoff)
    return kept, {i: crops[i] for i in kept.all}


def _scale_change_text(cal: CalibrationInfo) -> tuple[str, str]:
    """The links' largest length change from the standing robot, and what it means where the
    camera looks askew at the robot's plane."""
    sc = cal.scale_change
    if not math.isfinite(sc.change):
        return "not measured (too few frames)", ""
    text = (f"the links' length changes by at most {100 * sc.change:+.2f} ± "
            f"{100 * sc.sd:.2f} % from the standing robot (frame {sc.frame})")
    if askew(sc) and cal.scale_source != "plane photo":
        return text, (": the camera is not square to the robot's plane (or its lens is not "
                      "calibrated), so one scale does not hold; calibrate with --plane and a "
                      "photo of the board lying in the robot's plane")
    return text, ""


def read_frames(video: Path, wanted: list[int], *, fps: float, backend: str, offset: int = 0
                ) -> dict[int, np.ndarray]:
    """The frames ``wanted`` (indices from ``offset``), decoding no further than needed (a
    frame missing from an image folder's numbering is left out: the analysis has accepted
    or refused the gaps already)."""
    out = {}
    with open_video(video, fps=fps, backend=backend, allow_gaps=True) as src:
        stop = offset + max(wanted) + 1
        for i, f in src.frames(offset, stop):
            if i - offset in wanted:
                out[i - offset] = f.copy()
    return out


def trial_images(result: TrialResult, frames: dict[int, np.ndarray] | None = None, *,
                 backend: str = "auto", offset: int | None = None) -> dict[str, bytes]:
    """The report's figures as PNG bytes, keyed as :data:`FIGURES`; the strip of frames from
    ``frames`` (whole frames), else from the crops kept while tracking, else read from the video
    (``backend``; ``offset``: the first frame analysed, default the summary's)."""
    if offset is None:
        offset = first_frame(result)
    if not result.kinematics.took_off:
        return {"kinematics": figure_png(stance_figure(result, offset))}
    images = {"kinematics": figure_png(kinematics_figure(result, offset))}
    if result.spec.kind == "rhomboid":        # the fitted linkage's energy over the stance
        images["energy"] = figure_png(energy_figure(result))
    budget = result.summary.loss_budget
    if budget is not None:
        images["budget"] = figure_png(budget_figure(
            budget.lines["efficiency"], title="efficiency: from the nominal model to the "
                                              "measured take-off"))
    origin, chosen = (0, 0), strip_frames(result)
    if not frames:
        kept = strip_from_crops(result)
        if kept is not None:
            (chosen, frames), origin = kept, result.crops.origin
    if not frames and not result.tracks.video.get("imported"):   # read those frames again
        frames = read_frames(result.video, chosen.all, fps=result.kinematics.fps,
                             backend=backend, offset=offset)
    if frames and all(i in frames for i in chosen.all):
        ok, data = cv2.imencode(".png", frames_strip(result, frames, chosen, origin,
                                                     offset=offset))
        if ok:
            images["frames"] = data.tobytes()
    return images


def first_frame(result: TrialResult) -> int:
    """The first frame of the video that was analysed (``--frames START:``)."""
    return int(result.summary.video.first_frame_analysed)


def figure_png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def write_trial(result: TrialResult, out_dir: Path, *,
                frames: dict[int, np.ndarray] | None = None,
                images: dict[str, bytes] | None = None,
                extra: dict[str, str] | None = None,
                wanted: Callable[[], str | None] | None = None) -> Path:
    """Write ``out_dir/<trial>/`` (the trial's name: its summary's), staged: it replaces an
    earlier folder only when everything was written (and ``wanted``, asked just before, says
    nothing against it: :func:`pipeline.output.staged_dir`).

    ``images`` are the figures already made (else they are drawn here, with ``frames`` for
    the strip of video frames); ``extra`` maps further file names to their text."""
    final = Path(out_dir) / result.summary.trial
    with staged_dir(final, wanted=wanted) as tmp:
        for fname, text in (extra or {}).items():
            (tmp / fname).write_text(text, encoding="utf-8")
        (tmp / "summary.json").write_text(json.dumps(result.summary.to_dict(), indent=2)
                                          + "\n")
        result.timeseries.to_csv(tmp / "timeseries.csv", index=False)
        result.tracks_table.to_csv(tmp / "tracks.csv", index=False)
        if images is None:
            images = trial_images(result, frames)
        for name, data in images.items():
            (tmp / f"{name}.png").write_bytes(data)
        (tmp / "report.html").write_text(report_html(result, images), encoding="utf-8")
    return final


# ------------------------------------------------------------------------------------------
# HTML
# ------------------------------------------------------------------------------------------
TEMPLATES = jinja2.Environment(loader=jinja2.PackageLoader("pipeline.report", "templates"),
                               autoescape=True, trim_blocks=True, keep_trailing_newline=True)
"""The reports' page templates (autoescaped: every value is text)."""


@dataclass(frozen=True)
class Row:
    """One row of a report table: a label and its text (``strong``: emphasised), with a
    ``note`` straight after it (give its leading space or colon)."""

    label: str
    text: str
    strong: bool = False
    note: str = ""


def _gaps_text(gaps: list[Gap], shown: int = 6) -> str:
    if not gaps:
        return "none"
    text = ", ".join(f"{g.marker} {g.first}–{g.last} ({g.reason})"
                     for g in gaps[:shown])
    return text + (f", and {len(gaps) - shown} more (tracks.csv)" if len(gaps) > shown else "")


def _figures(images: dict[str, bytes], captions: dict[str, str]) -> list[dict]:
    return [{"name": name, "data": base64.b64encode(images[name]).decode("ascii"),
             "caption": caption, "wide": name not in ("energy", "budget")}
            for name, caption in captions.items() if name in images]


def _pm(e, digits: int, unit: str = "", scale: float = 1.0) -> str:
    return "—" if e is None else plus_minus(e.value * scale, e.sd * scale, digits, unit)


def _headline(s: TrialSummary, shown: dict[str, str]) -> list[Row]:
    """The headline quantities (:data:`~pipeline.summary.QUANTITIES`) whose keys ``shown``
    maps to the note after each, in the quantities' order."""
    return [Row(q.label, plus_minus(e.value, e.sd, q.digits, q.unit), note=shown[q.key])
            for q, e in summary_rows(s) if q.key in shown and e is not None]


def _warnings(s: TrialSummary) -> list[dict]:
    """The section of what the analysis warned of (none without warnings)."""
    if not s.warnings:
        return []
    return [{"title": "Warnings", "rows": [Row(f"{k}", w) for k, w in
                                           enumerate(s.warnings, start=1)]}]


def no_takeoff_html(result: TrialResult, images: dict[str, bytes]) -> str:
    """The report of a trial in which the robot never leaves the ground."""
    s = result.summary
    nt, spec = s.no_takeoff, result.spec
    p = None if s.fit is None else s.fit.parameters
    if spec.kind == "rhomboid":
        reached = [Row("largest knee angle reached", _pm(nt.max_knee_angle, 1, "°")
                       + f" (natural angle {spec.natural_angle_deg:.1f}°)")]
        fitted = (f"stiffness {p.stiffness_per_knee.value:.4f} N m/rad, natural angle "
                  f"{p.natural_angle.value:.1f}°")
    elif spec.kind == "markers":
        reached, fitted = [], s.quality.spec
    elif spec.kind == "baton":
        reached = [Row("largest rod angle reached", _pm(nt.max_rod_angle, 1, "°")
                       + f" (natural angle {spec.natural_angle_deg:.1f}°)")]
        fitted = (f"stiffness {p.torsion_stiffness.value:.4f} N m/rad, natural angle "
                  f"{p.natural_angle.value:.1f}°")
    else:
        reached = [Row("longest spring reached", _pm(nt.max_spring_length, 4, "m")
                       + f" (natural length {spec.natural_length_m:g} m)")]
        fitted = f"stiffness {p.stiffness.value:.1f} N/m"
    facts = [
        Row("result", "no take-off", strong=True, note=f": {nt.reason}"),
        *reached,
        *_headline(s, {"charged_knee_angle_deg": "", "charged_spring_length_m": "",
                       "charged_rod_angle_deg": "", "stored_energy_J": ""}),
        Row("release", f"{_pm(s.release, 2, 'ms', 1e3)} (frame {s.release_frame:.2f})"),
        Row("the spec's model", f"from the measured charge it {nt.nominal_model}"),
        *([Row(f"the model fitted to the {spec.stroke.name}",
               f"{fitted}: it {nt.fitted_model}")] if spec.kind != "markers" else []),
    ]
    figs = _figures(images, {"kinematics": f"{spec.stroke.name.capitalize()} from the release "
                                           "to the end of the clip, measured and modelled; "
                                           "dashed: release."})
    return TEMPLATES.get_template("trial.html.j2").render(
        title=f"{s.trial}: no take-off", heading=f"{s.trial}: no take-off",
        note=f"{result.spec.name}, analysed by analyse {s.program_version}. Values are ± one "
             "standard deviation.", headline=facts, before=[], figs=figs,
        after=_warnings(s))


def _comparison(s: TrialSummary) -> list[Row]:
    to, model, vs = s.takeoff, s.model, s.measured_vs_model_percent
    if s.fit is None:                 # a marker set: what was measured of the energy only
        return [Row("no model", s.quality.spec)] + ([Row("measured at take-off", ", ".join(
            f"{ENERGY_LABELS[k]} {plus_minus(100 * v, 100 * to.energy_fractions_sd[k], 1, '%')}"
            for k, v in to.energy_fractions.items()))] if to.energy_fractions else [])
    rows = [Row("", "measured / nominal model / difference", strong=True)]
    if model.no_takeoff_reason is not None:
        return rows + [Row("nominal model", str(model.no_takeoff_reason))]
    rows += [
        Row("CoM take-off velocity", f"{to.com_vertical_velocity.value:.3f} / "
                                     f"{model.com_vertical_velocity_mps:.3f} m/s / "
                                     f"{vs.com_vertical_velocity:+.1f} %"),
        Row("efficiency", f"{s.efficiency.value:.3f} / {model.efficiency:.3f} / "
                          f"{vs.efficiency:+.1f} %"),
        Row("take-off knee angle", f"{to.knee_angle.value:.1f} / "
                                   f"{model.takeoff_knee_angle_deg:.1f}° / "
                                   f"{vs.takeoff_knee_angle:+.1f} %")
        if to.knee_angle is not None else
        Row("take-off spring length", f"{to.spring_length.value * 1e3:.2f} / "
                                      f"{model.takeoff_spring_length_m * 1e3:.2f} mm / "
                                      f"{vs.takeoff_spring_length:+.2f} %")
        if to.spring_length is not None else
        Row("take-off rod angle", f"{to.rod_angle.value:.1f} / "
                                  f"{model.takeoff_rod_angle_deg:.1f}° / "
                                  f"{vs.takeoff_rod_angle:+.1f} %"),
        Row("acceleration phase", f"{to.acceleration_time_s * 1e3:.1f} / "
                                  f"{model.takeoff_time_after_release_s * 1e3:.1f} ms / "
                                  f"{vs.acceleration_time:+.1f} %"),
    ]
    split = ", ".join(f"{ENERGY_LABELS[k]} {100 * v:.1f} %"
                      for k, v in (model.energy_fractions or {}).items()
                      if k != "dissipated" or v)
    if split:
        rows.append(Row("nominal energy split at take-off", split))
    if to.energy_fractions:
        rows.append(Row("measured at take-off", ", ".join(
            f"{ENERGY_LABELS[k]} {plus_minus(100 * v, 100 * to.energy_fractions_sd[k], 1, '%')}"
            for k, v in to.energy_fractions.items())))
    return rows


def _quality(s: TrialSummary) -> list[Row]:
    video, trk, cal = s.video, s.tracking, s.calibration
    if trk.markers == "imported":
        markers = f"digitised by another tool ({video.reader})"
    else:
        markers = (f"{trk.markers}, {trk.marker_diameter_px:.1f} px; noise σ "
                   f"{trk.noise_sigma:.2f}")
    markers += (f"; exposure {trk.exposure_s * 1e3:.2f} ms ({trk.exposure_source})"
                if trk.exposure_source != "none" else
                "; no exposure given (frames taken as instants)")
    if cal.scale_source == "plane photo":
        scale = (f"{cal.metres_per_px * 1e3:.4f} mm per pixel at the robot, each point met "
                 "with the marker plane (plane photo); ")
    else:
        scale = (f"{cal.scale_m_per_px * 1e3:.4f} mm/px ± {100 * cal.scale_sd_rel:.3f} % "
                 f"from {cal.scale_source}; ")
    change, askew_note = _scale_change_text(cal)
    if s.robot.kind != "rhomboid":
        return [
            Row("video", f"{video.path}: {video.frames} frames, "
                + (f"{video.width}×{video.height}, " if video.width else "")
                + f"{video.fps:g} fps"
                + (f" (container {video.container_fps})" if video.container_fps else "")),
            Row("markers", markers), Row("gaps", _gaps_text(trk.gaps)),
            Row("scale", scale + f"the standing B–F distance {cal.link_length_px:.2f} px"),
            Row("gravity axis", f"roll {plus_minus(cal.roll_deg, cal.roll_sd_deg or None, 2, '°')}"
                                f" from {cal.roll_source}"),
            Row("smoother consistency", ", ".join(f"{k} NIS {v.nis:.2f}" for k, v in
                                                  s.quality.smoothers.items()
                                                  if not k[-1].isdigit()))]
    return [
        Row("video", f"{video.path}: {video.frames} frames, "
            + (f"{video.width}×{video.height}, " if video.width else "") + f"{video.fps:g} fps"
            + (f" (container {video.container_fps})" if video.container_fps else "")),
        Row("markers", markers),
        Row("gaps", _gaps_text(trk.gaps)),
        Row("scale", scale + f"link spread {100 * cal.link_spread:.3f} %"),
        Row("scale over the clip", change, note=askew_note),
        Row("gravity axis", f"roll {plus_minus(cal.roll_deg, cal.roll_sd_deg or None, 2, '°')}"
                            f" from {cal.roll_source} "
                            f"(A–D check {cal.axis_check_deg:+.2f}°)"),
        Row("knee difference", f"{s.quality.knee_difference_deg:.3f}° (mean |θ_A − θ_D|)"),
        *_out_of_plane(s),
        Row("robot spec", s.quality.spec, strong=s.quality.spec != "fits"),
        Row("smoother consistency", ", ".join(f"{k} NIS {v.nis:.2f}" for k, v in
                                              s.quality.smoothers.items()
                                              if not k[-1].isdigit())),
    ]


def _out_of_plane(s: TrialSummary) -> list[Row]:
    """The robot's turn out of the camera's plane (none without a take-off)."""
    turn = s.quality.out_of_plane
    if turn is None:
        return []
    done = ("corrected: measured again square-on" if turn.corrected else
            "not told from none: left as seen")
    return [Row("out of the camera's plane",
                f"turned {_pm(turn.takeoff, 1, '°')} by the take-off, "
                f"{_pm(turn.flight, 1, '°')} {TURN_FLIGHT_FRAMES} frames into the flight; "
                f"{done} (the turn opens the knee angle seen by "
                f"{turn.knee_angle_effect_deg:.2f}°)")]


CAPTIONS = {
    "kinematics": "Knee angle, measured with the fitted and the nominal model; CoM vertical "
                  "velocity (RTS-smoothed, ±2 sd), the models and the take-off velocity (the "
                  "flight's parabola with the known g); normalised stroke |BF|/d; foot height "
                  "around the take-off. Dashed lines: release and take-off.",
    "energy": "Energy breakdown of the fitted model from release to take-off.",
    "budget": "Loss budget of the efficiency: the nominal model's, each difference the fit "
              "found switched on (averaged over the orders they can be switched on in), ±1 sd, "
              "and what the fitted model does not explain, down to the measured efficiency.",
    "flight": "The flight from the flight camera, its clock put on the high-speed clip's by "
              "the take-off both show: the body marker B's height above the ground and the "
              "CoM's, measured (dots), the CoM's flight fitted with gravity and air drag "
              "(line) and without drag (dashed), the high-speed clip's CoM (orange) and the "
              "apex it predicts (v²/2g, dotted), the measured apexes (±1 sd).",
    "frames": "Frames from the release into the flight (above) and each frame from two before "
              "the take-off to two after (below), with the tracked markers; frame numbers are "
              "the clip's, times from the take-off.",
}


BUDGET_ROWS = (("efficiency", "efficiency", 3, ""),
               ("com_vertical_velocity_mps", "CoM take-off velocity", 3, "m/s"),
               ("takeoff_knee_angle_deg", "take-off knee angle", 2, "°"),
               ("takeoff_spring_length_m", "take-off spring length", 5, "m"),
               ("takeoff_rod_angle_deg", "take-off rod angle", 2, "°"))


def _budget(s: TrialSummary) -> list[Row]:
    """The loss budget's rows: each value from the nominal model's to the measured, by part."""
    b = s.loss_budget
    if b is None:
        return [Row("loss budget", f"none: {s.loss_budget_reason}")]
    rows = []
    for key, label, digits, unit in BUDGET_ROWS:
        if key not in b.lines:                    # (each kind has its stroke's)
            continue
        line = b.lines[key]
        parts = ", ".join(f"{BUDGET_LABELS[k].split(chr(10))[0]} "
                          f"{plus_minus(p.value, p.sd, digits, unit, signed=True)}"
                          for k, p in line.parts.items())
        rows.append(Row(label, f"nominal model {plus_minus(line.nominal, None, digits, unit)}"
                               f" → measured {plus_minus(line.measured, None, digits, unit)}: "
                               f"{parts}"))
    charge = ("the spec's nominal charge" if b.nominal_charge_given else
              "the measured charge (the spec gives no nominal charge)")
    rows.append(Row("nominal model", f"the spec's spring and damping, from {charge}"))
    return rows


def report_html(result: TrialResult, images: dict[str, bytes]) -> str:
    """The self-contained HTML report of one trial."""
    s = result.summary
    if s.takeoff is None:
        return no_takeoff_html(result, images)
    to, spec = s.takeoff, result.spec
    p = None if s.fit is None else s.fit.parameters
    rhombus = spec.kind == "rhomboid"
    natural = f"natural length {spec.natural_length_m * 1e3:.1f} mm" \
        if spec.kind == "prismatic" else "" if spec.kind == "markers" else \
        f"natural angle {spec.natural_angle_deg:.1f}°"
    headline = _headline(s, {
        "takeoff.knee_angle_deg": f" ({to.classification}; {natural})",
        "takeoff.spring_length_m": f" ({to.classification}; {natural})",
        "takeoff.rod_angle_deg": f" ({to.classification}; {natural}, from the ground)",
        "charged_spring_length_m": "", "charged_rod_angle_deg": "",
        "takeoff.com_vertical_velocity_mps": "",
        "takeoff.com_horizontal_velocity_mps": " (+: towards the image's right)",
        "takeoff.com_speed_mps": "",
        "takeoff.launch_angle_deg": f" (90°: straight up; the vertical from the "
                                    f"{s.calibration.roll_source})",
        "efficiency": "",
        "jump_height_m": f" (h/d {_pm(s.normalised_jump_height, 2)})",
        "stored_energy_J": "", "charged_knee_angle_deg": ""})
    events = [
        Row("release", f"{_pm(s.release, 2, 'ms', 1e3)} (frame {s.release_frame:.2f})"),
        Row("acceleration start (CoM > 0.5 m/s)", f"{s.acceleration_start_time_s * 1e3:.2f} ms"),
        Row("take-off (foot leaves the ground)", f"{_pm(to.time, 2, 'ms', 1e3)} (frame "
                                                 f"{to.frame:.2f})"),
        Row("acceleration phase", f"{to.acceleration_time_s * 1e3:.1f} ms"),
        Row("take-off velocity of the RTS smoother, flight acceleration fitted (cross-check)",
            _pm(to.smoother_com_vertical_velocity, 3, "m/s")),
        Row("CoM acceleration at take-off, stance side (≈ −g)",
            _pm(to.com_acceleration_at_takeoff, 1, "m/s²")),
        Row("CoM acceleration in free fall (≈ −g)",
            _pm(to.flight_com_acceleration, 2, "m/s²")),
    ]
    fit_rows = [
        Row("stiffness per knee", _pm(p.stiffness_per_knee, 3, "N m/rad")
            + f" (spec {spec.stiffness_per_knee_Nm_per_rad:g})"),
        Row("natural angle", _pm(p.natural_angle, 1, "°")
            + f" (spec {spec.natural_angle_deg:g}°)"),
        Row("damping per knee", _pm(p.damping_per_knee, 4, "N m s/rad")),
        Row("release instant", _pm(p.release, 2, "ms", 1e3)),
        Row("RMS residual", f"{s.fit.rms_residual_deg:.4f}° over {s.fit.points} frames"),
    ] if rhombus else [
        Row("stiffness", _pm(p.stiffness, 1, "N/m") + f" (spec {spec.stiffness_N_per_m:g})"),
        Row("damping", _pm(p.damping, 4, "N s/m")),
        Row("release instant", _pm(p.release, 2, "ms", 1e3)),
        Row("RMS residual", f"{s.fit.rms_residual_m * 1e3:.4f} mm over {s.fit.points} "
                            "frames"),
    ] if spec.kind == "prismatic" else [
        Row("no model fitted", s.quality.spec),
    ] if spec.kind == "markers" else [
        Row("stiffness", _pm(p.torsion_stiffness, 3, "N m/rad")
            + f" (spec {spec.stiffness_Nm_per_rad:g})"),
        Row("natural angle", _pm(p.natural_angle, 1, "°")
            + f" (spec {spec.natural_angle_deg:g}°)"),
        Row("damping", _pm(p.torsion_damping, 4, "N m s/rad")),
        Row("release instant", _pm(p.release, 2, "ms", 1e3)),
        Row("RMS residual", f"{s.fit.rms_residual_deg:.4f}° over {s.fit.points} frames"),
    ]
    budget = [{"title": "Why it falls short of the model: the loss budget",
               "rows": _budget(s)}] if s.fit is not None else []
    captions = CAPTIONS if rhombus else {
        **CAPTIONS, "kinematics": CAPTIONS["kinematics"].replace(
            "Knee angle", {"prismatic": "Spring length B–F", "baton": "Rod angle from the ground",
                           "markers": "CoM height (no model)"}[spec.kind])}
    if spec.kind == "markers":
        captions["kinematics"] = (
            "CoM height from the markers' masses and links; CoM vertical velocity "
            "(RTS-smoothed, ±2 sd) and the take-off velocity (the flight's parabola with the "
            "known g); CoM height over the markers' span; the ground markers' height around "
            "the take-off. Dashed lines: release (the CoM's rise) and take-off. No model is "
            "fitted.")
    return TEMPLATES.get_template("trial.html.j2").render(
        title=f"{s.trial}: take-off", heading=f"{s.trial}: take-off analysis",
        note=f"{spec.name} ({spec.kind}), analysed by analyse {s.program_version}. Values are "
             "± one standard deviation.", headline=headline,
        before=[{"title": "Events", "rows": events},
                *([{"title": "The flight (the flight camera)",
                    "rows": flight_rows(s.flight)}] if s.flight is not None else []),
                {"title": "Measured against the nominal model" if s.fit is not None else
                 "Measured at take-off", "rows": _comparison(s)},
                *budget,
                {"title": f"Model fit to the measured {spec.stroke.name}"
                 if s.fit is not None else "Model fit", "rows": fit_rows}],
        figs=_figures(images, captions),
        after=[{"title": "Measurement quality", "rows": _quality(s)}, *_warnings(s)])
