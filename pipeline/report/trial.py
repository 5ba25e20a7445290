"""The per-trial outputs: figures, ``summary.json``, CSV tables and a self-contained HTML report.

Everything goes into a staging folder that replaces ``DIR/<stem>/`` only when complete.
"""

from __future__ import annotations

import base64
import html
import io
import math
import json
from pathlib import Path

import cv2
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from .. import columns as col
from ..analysis import TrialResult, askew
from ..output import staged_dir
from ..video import open_video, to_8bit
from . import plus_minus
from .figures import energy_breakdown_figure

__all__ = ["write_trial", "trial_images", "FIGURES"]

FIGURES = ("kinematics", "energy", "frames")
MODEL_COLOURS = {"fit": "#1f77b4", "nominal": "#ff7f0e"}


def _events(ax, result: TrialResult, t0_ms: float) -> None:
    kin = result.kinematics
    for t, label in ((kin.release_time_s, "release"), (kin.takeoff_time_s, "take-off")):
        ax.axvline(t * 1e3 + t0_ms, color="0.45", ls="--", lw=1)
        ax.annotate(label, (t * 1e3 + t0_ms, 1.0), xycoords=("data", "axes fraction"),
                    rotation=90, va="top", ha="right", fontsize=8, color="0.35",
                    annotation_clip=True)     # not drawn outside the panel's window


def _model_series(result: TrialResult):
    """Model time series on the clip's clock: (name, t_s, DataFrame)."""
    out = []
    for name, res, t_release in (("fit", result.fit.model, result.fit.release_time_s),
                                 ("nominal", result.nominal, result.kinematics.release_time_s)):
        ts = res.timeseries
        out.append((name, ts[col.T].to_numpy() + t_release, ts))
    return out


def _window(result: TrialResult, t0_ms: float) -> tuple[float, float]:
    kin = result.kinematics
    return ((kin.release_time_s - 0.008) * 1e3 + t0_ms,
            (kin.takeoff_time_s + 0.030) * 1e3 + t0_ms)


def _finish(ax, result: TrialResult, t0_ms: float, ylabel: str,
            xlim: tuple[float, float] | None = None, legend: str = "lower right") -> None:
    """Release and take-off marked, the window, labels and legend of a time panel (the
    legend clear of the event labels at the top)."""
    _events(ax, result, t0_ms)
    ax.set_xlim(*(xlim or _window(result, t0_ms)))
    ax.set_xlabel("time (ms)")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7, loc=legend)


def knee_angle_panel(ax, result: TrialResult, t0_ms: float = 0.0) -> None:
    kin = result.kinematics
    ts = kin.timeseries
    t = ts[col.T].to_numpy() * 1e3 + t0_ms
    ax.plot(t, np.degrees(ts["knee_angle_raw_rad"]), ".", ms=3, color="k", label="measured")
    for name, tm, mts in _model_series(result):
        ax.plot(tm * 1e3 + t0_ms, np.degrees(mts[col.KNEE_ANGLE]), color=MODEL_COLOURS[name],
                lw=1.4, label=f"{name} model")
    ax.axhline(result.spec.natural_angle_deg, color="0.6", lw=0.8, ls=":")
    _finish(ax, result, t0_ms, "knee angle θ (°)")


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
    ax.errorbar([kin.takeoff_time_s * 1e3 + t0_ms], [kin.takeoff_com_vy_mps],
                yerr=[2 * kin.takeoff_com_vy_sd_mps], fmt="o", ms=4, color="k",
                label="take-off velocity (ballistic fit)")
    top = float(np.nanmax(v[shown])) if shown.any() else 1.0
    ax.set_ylim(-0.08 * top, 1.15 * top)
    _finish(ax, result, t0_ms, "CoM vertical velocity (m/s)", (lo, hi))


def stroke_panel(ax, result: TrialResult, t0_ms: float = 0.0) -> None:
    kin = result.kinematics
    ts = kin.timeseries
    t = ts[col.T].to_numpy() * 1e3 + t0_ms
    ax.plot(t, ts[col.STROKE], color="k", lw=1.4, label="measured |BF| / d")
    for name, tm, mts in _model_series(result):
        ax.plot(tm * 1e3 + t0_ms, np.sin(mts[col.KNEE_ANGLE] / 2), color=MODEL_COLOURS[name],
                lw=1.0, ls="--", label=f"{name} model")
    _finish(ax, result, t0_ms, "normalised stroke |BF| / d")


def foot_height_panel(ax, result: TrialResult, t0_ms: float = 0.0) -> None:
    kin = result.kinematics
    ts = kin.timeseries
    t = ts[col.T].to_numpy() * 1e3 + t0_ms
    ax.plot(t, ts["foot_y_raw_m"] * 1e3, ".", ms=3, color="k", label="measured")
    ax.plot(t, ts[col.FOOT_Y] * 1e3, color="#2ca02c", lw=1.2, label="smoothed")
    lo, hi = kin.takeoff_time_s * 1e3 + t0_ms - 15, kin.takeoff_time_s * 1e3 + t0_ms + 15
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
    t = ts[col.T].to_numpy() * 1e3 + t0_ms
    th, sd = np.degrees(ts[col.KNEE_ANGLE]), np.degrees(ts[col.KNEE_ANGLE + "_sd"])
    ax.plot(t, np.degrees(ts["knee_angle_raw_rad"]), ".", ms=2, color="0.55", label="measured")
    ax.fill_between(t, th - 2 * sd, th + 2 * sd, color="k", alpha=0.2, lw=0)
    ax.plot(t, th, color="k", lw=1.2, label="measured (RTS smoothed, ±2 sd)")
    for name, tm, mts in _model_series(result):
        ax.plot(tm * 1e3 + t0_ms, np.degrees(mts[col.KNEE_ANGLE]), color=MODEL_COLOURS[name],
                lw=1.4, label=f"{name} model")
    ax.axvline(kin.release_time_s * 1e3 + t0_ms, color="0.45", ls="--", lw=1)
    ax.set_xlim(max(kin.release_time_s - 0.02, 0.0) * 1e3 + t0_ms, t[-1])
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("knee angle θ (°)")
    ax.legend(fontsize=8, loc="lower right")
    return fig


def energy_figure(result: TrialResult) -> Figure:
    res = result.fit.model
    fig = energy_breakdown_figure(res.timeseries, res.stored_energy_J,
                                  title="energy breakdown of the fitted model")
    return fig


def frames_strip(result: TrialResult, frames: dict[int, np.ndarray],
                 origin: tuple[int, int] = (0, 0)) -> np.ndarray:
    """A strip of video frames around the take-off with the tracked markers drawn (BGR).

    ``frames`` maps frame indices to images (whole frames, or crops whose top-left pixel is
    ``origin`` in the frame).
    """
    kin = result.kinematics
    pos = result.tracks.positions() - np.asarray(origin, float)
    idx = sorted(frames)
    pts = np.concatenate([pos[i][np.isfinite(pos[i]).all(axis=1)] for i in idx])
    pad = 6 * result.tracks.marker_radius_px
    h, w = frames[idx[0]].shape[:2]
    x0, x1 = int(max(pts[:, 0].min() - pad, 0)), int(min(pts[:, 0].max() + pad, w))
    y0, y1 = int(max(pts[:, 1].min() - pad, 0)), int(min(pts[:, 1].max() + pad, h))
    zoom = max(1.0, 360.0 / max(y1 - y0, 1))
    colours = [(60, 60, 255), (60, 210, 60), (255, 140, 40), (0, 210, 255)]
    tiles = []
    bits = int(result.tracks.video.get("bit_depth", 8))
    for i in idx:
        crop = cv2.cvtColor(np.ascontiguousarray(to_8bit(frames[i][y0:y1, x0:x1], bits)),
                            cv2.COLOR_GRAY2BGR)
        crop = cv2.resize(crop, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_LINEAR)
        for k, name in enumerate(col.JOINTS):
            x, y = pos[i, k]
            if np.isfinite(x):
                c = (int(round((x - x0 + 0.5) * zoom - 0.5)), int(round((y - y0 + 0.5) * zoom
                                                                       - 0.5)))
                cv2.circle(crop, c, int(1.6 * result.tracks.marker_radius_px * zoom),
                           colours[k], 1, cv2.LINE_AA)
                cv2.putText(crop, name, (c[0] + 9, c[1] - 9), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                            colours[k], 1, cv2.LINE_AA)
        label = f"{(i / kin.fps - kin.takeoff_time_s) * 1e3:+.0f} ms"
        band = np.full((22, crop.shape[1], 3), 255, np.uint8)
        cv2.putText(band, label, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (30, 30, 30), 1,
                    cv2.LINE_AA)
        tiles.append(np.vstack([band, crop]))
        tiles.append(np.full((tiles[-1].shape[0], 4, 3), 255, np.uint8))
    return np.hstack(tiles[:-1])


def strip_from_crops(result: TrialResult) -> dict[int, np.ndarray] | None:
    """The crops kept while tracking nearest the strip's instants, if any were kept."""
    crops = result.crops.images if result.crops is not None else {}
    if not crops:
        return None
    have = np.array(sorted(crops))
    chosen = {}
    for i in strip_frames(result):
        j = int(have[np.argmin(np.abs(have - i))])
        if abs(j - i) <= 2:
            chosen[j] = crops[j]
    return chosen if len(chosen) >= 3 else None


def _scale_change_text(cal: dict) -> str:
    """The links' largest length change from the standing robot, and what it means."""
    sc = cal["scale_change"]
    if not math.isfinite(sc["change"]):
        return "not measured (too few frames)"
    text = (f"the links' length changes by at most {100 * sc['change']:+.2f} ± "
            f"{100 * sc['sd']:.2f} % from the standing robot (frame {sc['frame']})")
    if askew(sc) and cal["scale_source"] != "plane photo":
        text += (": <strong>the camera is not square to the robot's plane</strong> (or its lens"
                 " is not calibrated), so one scale does not hold; calibrate with --plane and "
                 "a photo of the board lying in the robot's plane")
    return text


def strip_frames(result: TrialResult, n: int = 6) -> list[int]:
    kin = result.kinematics
    last = result.tracks.n_frames - 1
    times = np.linspace(kin.release_time_s - 0.003, min(kin.takeoff_time_s + 0.03,
                                                       last / kin.fps), n)
    return sorted({int(np.clip(round(t * kin.fps), 0, last)) for t in times})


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
    images = {"kinematics": figure_png(kinematics_figure(result, offset)),
              "energy": figure_png(energy_figure(result))}
    origin = (0, 0)
    if not frames:
        frames = strip_from_crops(result)
        origin = result.crops.origin if frames else (0, 0)
    if not frames and not result.tracks.video.get("imported"):   # read those frames again
        frames, origin = read_frames(result.video, strip_frames(result),
                                     fps=result.kinematics.fps, backend=backend,
                                     offset=offset), (0, 0)
    if frames:
        ok, data = cv2.imencode(".png", frames_strip(result, frames, origin))
        if ok:
            images["frames"] = data.tobytes()
    return images


def first_frame(result: TrialResult) -> int:
    """The first frame of the video that was analysed (``--frames START:``)."""
    return int(result.summary.get("video", {}).get("first_frame_analysed", 0))


def figure_png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def write_trial(result: TrialResult, out_dir: Path, *,
                frames: dict[int, np.ndarray] | None = None,
                images: dict[str, bytes] | None = None, name: str | None = None,
                extra: dict[str, str] | None = None) -> Path:
    """Write ``out_dir/<name>/`` (default name: the video's stem), staged: it replaces an
    earlier folder only when everything was written.

    ``images`` are the figures already made (else they are drawn here, with ``frames`` for
    the strip of video frames); ``extra`` maps further file names to their text."""
    final = Path(out_dir) / (name or result.video.stem)
    with staged_dir(final) as tmp:
        for fname, text in (extra or {}).items():
            (tmp / fname).write_text(text, encoding="utf-8")
        (tmp / "summary.json").write_text(json.dumps(result.summary, indent=2,
                                                     default=_json_default) + "\n")
        offset, fps = first_frame(result), result.kinematics.fps
        col.on_video_clock(result.kinematics.timeseries, offset, fps).to_csv(
            tmp / "timeseries.csv", index=False)
        col.on_video_clock(result.tracks.table, offset, fps).to_csv(tmp / "tracks.csv",
                                                                 index=False)
        if images is None:
            images = trial_images(result, frames)
        for name, data in images.items():
            (tmp / f"{name}.png").write_bytes(data)
        (tmp / "report.html").write_text(report_html(result, images), encoding="utf-8")
    return final


def _json_default(obj):
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


# ------------------------------------------------------------------------------------------
# HTML
# ------------------------------------------------------------------------------------------
def _rows(rows) -> str:
    return "\n".join(f"<tr><th>{html.escape(a)}</th><td>{b}</td></tr>" for a, b in rows)


CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2em auto;
max-width:1000px;color:#222;line-height:1.4;padding:0 1em}
h1{font-size:1.5em;margin-bottom:0.2em} h2{font-size:1.15em;margin-top:1.6em;
border-bottom:1px solid #ddd;padding-bottom:0.2em}
table{border-collapse:collapse;margin:0.5em 0} th,td{padding:0.25em 0.8em;text-align:left;
border-bottom:1px solid #eee;vertical-align:top} th{font-weight:600;color:#444}
.grid{display:grid;grid-template-columns:1fr 1fr;gap:1em} img{max-width:100%;height:auto}
.headline td{font-size:1.1em} .note{color:#666;font-size:0.9em}
figure{margin:0} figcaption{font-size:0.85em;color:#555}
"""


def _gaps_text(gaps: list[dict], shown: int = 6) -> str:
    if not gaps:
        return "none"
    text = ", ".join(f"{g['marker']} {g['first']}–{g['last']} ({g['reason']})"
                     for g in gaps[:shown])
    return text + (f", and {len(gaps) - shown} more (tracks.csv)" if len(gaps) > shown else "")


def _page(title: str, note: str, body: str) -> str:
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{CSS}</style></head>
<body>
<h1>{html.escape(title)}</h1>
<p class="note">{html.escape(note)}</p>
{body}
<script>document.body.dataset.imagesLoaded = Array.from(document.images)
  .filter(i => i.complete && i.naturalWidth > 0).length;</script>
</body></html>
"""


def _figure(name: str, data: bytes, caption: str, wide: bool = True) -> str:
    b64 = base64.b64encode(data).decode("ascii")
    style = " style='grid-column:1/3'" if wide else ""
    return (f"<figure{style}><img alt='{name}' src='data:image/png;base64,{b64}'>"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def no_takeoff_html(result: TrialResult, images: dict[str, bytes]) -> str:
    """The report of a trial in which the robot never leaves the ground."""
    s = result.summary
    nt = s["no_takeoff"]
    fit_p = s["fit"]["parameters"]
    facts = [
        ("result", f"<b>no take-off</b>: {html.escape(nt['reason'])}"),
        ("largest knee angle reached", plus_minus(nt["max_knee_angle_deg"],
                                                  nt["max_knee_angle_sd_deg"], 1, "°")
         + f" (natural angle {result.spec.natural_angle_deg:.1f}°)"),
        ("charged knee angle", plus_minus(s["charged_knee_angle_deg"],
                                          s["charged_knee_angle_sd_deg"], 2, "°")),
        ("stored energy", plus_minus(s["stored_energy_J"], s["stored_energy_sd_J"], 3, "J")),
        ("release", f"{s['release_time_s'] * 1e3:.2f} ± {s['release_sd_s'] * 1e3:.2f} ms "
                    f"(frame {s['release_frame']:.2f})"),
        ("the spec's model", html.escape(f"from the measured charged angle it "
                                         f"{nt['nominal_model']}")),
        ("the model fitted to the knee angle", html.escape(
            f"stiffness {fit_p['stiffness_per_knee_Nm_per_rad']:.4f} N m/rad, natural angle "
            f"{fit_p['natural_angle_deg']:.1f}°: it {nt['fitted_model']}")),
    ]
    figs = "".join(_figure(name, images[name], "Knee angle from the release to the end of "
                           "the clip, measured and modelled; dashed: release.")
                   for name in ("kinematics",) if name in images)
    return _page(f"{s['trial']}: no take-off",
                 f"{result.spec.name}, analysed by analyse {s['program_version']}. "
                 "Values are ± one standard deviation.",
                 f"<table class='headline'>{_rows(facts)}</table>"
                 f"<h2>Figures</h2><div class='grid'>{figs}</div>")


def report_html(result: TrialResult, images: dict[str, bytes]) -> str:
    s = result.summary
    if s["takeoff"] is None:
        return no_takeoff_html(result, images)
    to = s["takeoff"]
    model = s["model"] or {}
    fit_p = s["fit"]["parameters"]
    cal = s["calibration"]
    vs = s["measured_vs_model_percent"] or {}
    headline = [
        ("take-off knee angle", plus_minus(to["knee_angle_deg"], to["knee_angle_sd_deg"], 1, "°")
         + f" ({html.escape(to['classification'])}; natural angle "
           f"{result.spec.natural_angle_deg:.1f}°)"),
        ("CoM take-off velocity", plus_minus(to["com_vertical_velocity_mps"],
                                      to["com_vertical_velocity_sd_mps"], 3, "m/s")),
        ("elastic-kinetic efficiency", plus_minus(s["efficiency"], s["efficiency_sd"], 3)),
        ("jump height (CoM rise)", plus_minus(s["jump_height_m"], s["jump_height_sd_m"], 3, "m")
         + f" (h/d {plus_minus(s['normalised_jump_height'], s['normalised_jump_height_sd'], 2)})"),
        ("stored energy", plus_minus(s["stored_energy_J"], s["stored_energy_sd_J"], 3, "J")),
        ("charged knee angle", plus_minus(s["charged_knee_angle_deg"], s["charged_knee_angle_sd_deg"],
                                   2, "°")),
    ]
    events = [
        ("release", f"{s['release_time_s'] * 1e3:.2f} ± {s['release_sd_s'] * 1e3:.2f} ms "
                    f"(frame {s['release_frame']:.2f})"),
        ("acceleration start (CoM > 0.5 m/s)", f"{s['acceleration_start_time_s'] * 1e3:.2f} ms"),
        ("take-off (foot leaves the ground)", f"{to['time_s'] * 1e3:.2f} ± "
                                              f"{to['time_sd_s'] * 1e3:.2f} ms (frame "
                                              f"{to['frame']:.2f})"),
        ("acceleration phase", f"{to['acceleration_time_s'] * 1e3:.1f} ms"),
        ("take-off velocity of the RTS smoother, flight acceleration fitted (cross-check)",
         plus_minus(to["smoother_com_vertical_velocity_mps"],
             to["smoother_com_vertical_velocity_sd_mps"], 3, "m/s")),
        ("CoM acceleration at take-off, stance side (≈ −g)",
         plus_minus(to["com_acceleration_at_takeoff_mps2"], to["com_acceleration_at_takeoff_sd_mps2"],
             1, "m/s²")),
        ("CoM acceleration in free fall (≈ −g)",
         plus_minus(to["flight_com_acceleration_mps2"], to["flight_com_acceleration_sd_mps2"], 2,
             "m/s²")),
    ]
    comparison = [("", "<b>measured</b> / <b>nominal model</b> / difference")]
    if model.get("com_vertical_velocity_mps") is not None:
        comparison += [
            ("CoM take-off velocity", f"{to['com_vertical_velocity_mps']:.3f} / "
                                      f"{model['com_vertical_velocity_mps']:.3f} m/s / "
                                      f"{vs['com_vertical_velocity']:+.1f} %"),
            ("efficiency", f"{s['efficiency']:.3f} / {model['efficiency']:.3f} / "
                           f"{vs['efficiency']:+.1f} %"),
            ("take-off knee angle", f"{to['knee_angle_deg']:.1f} / "
                                    f"{model['takeoff_knee_angle_deg']:.1f}° / "
                                    f"{vs['takeoff_knee_angle']:+.1f} %"),
            ("acceleration phase", f"{to['acceleration_time_s'] * 1e3:.1f} / "
                                   f"{model['takeoff_time_after_release_s'] * 1e3:.1f} ms / "
                                   f"{vs['acceleration_time']:+.1f} %"),
        ]
        fr = model["energy_fractions"]
        names = {"gpe": "GPE", "ke_y_com": "vertical KE of CoM", "epe_residual": "EPE left",
                 "ke_x": "horizontal KE", "ke_y_relative": "vertical KE relative to CoM",
                 "ke_rot": "rotational KE", "dissipated": "dissipated"}
        energy = ", ".join(f"{names.get(k, k)} {100 * v:.1f} %" for k, v in fr.items()
                           if k != "dissipated" or v)
        comparison.append(("nominal energy split at take-off", html.escape(energy)))
    else:
        comparison.append(("nominal model", html.escape(str(model.get("no_takeoff_reason")))))
    fit_rows = [
        ("stiffness per knee", plus_minus(fit_p["stiffness_per_knee_Nm_per_rad"],
                                   fit_p["stiffness_per_knee_sd_Nm_per_rad"], 3, "N m/rad")
         + f" (spec {result.spec.stiffness_per_knee_Nm_per_rad:g})"),
        ("natural angle", plus_minus(fit_p["natural_angle_deg"], fit_p["natural_angle_sd_deg"], 1, "°")
         + f" (spec {result.spec.natural_angle_deg:g}°)"),
        ("damping per knee", plus_minus(fit_p["damping_per_knee_Nms_per_rad"],
                                 fit_p["damping_per_knee_sd_Nms_per_rad"], 4, "N m s/rad")),
        ("release instant", plus_minus(fit_p["release_time_s"] * 1e3, fit_p["release_sd_s"] * 1e3, 2,
                                "ms")),
        ("RMS residual", f"{s['fit']['rms_residual_deg']:.4f}° over {s['fit']['points']} "
                         "frames"),
    ]
    video = s["video"]
    trk = s["tracking"]
    quality = [
        ("video", html.escape(f"{video['path']}: {video['frames']} frames, "
                              + (f"{video['width']}×{video['height']}, " if video['width']
                                 else "")
                              + f"{video['fps']:g} fps"
                              + (f" (container {video['container_fps']})"
                                 if video['container_fps'] else ""))),
        ("markers", (f"digitised by another tool ({html.escape(str(video['reader']))})"
                     if trk["markers"] == "imported" else
                     f"{trk['markers']}, {trk['marker_diameter_px']:.1f} px; noise σ "
                     f"{trk['noise_sigma']:.2f}")
         + (f"; exposure {trk['exposure_s'] * 1e3:.2f} ms ({trk['exposure_source']})"
            if trk["exposure_source"] != "none" else "; no exposure given (frames taken as "
            "instants)")),
        ("gaps", html.escape(_gaps_text(trk["gaps"]))),
        ("scale", (f"{cal['metres_per_px'] * 1e3:.4f} mm per pixel at the robot, each point "
                   "met with the marker plane (plane photo); "
                   if cal["scale_source"] == "plane photo" else
                   f"{cal['scale_m_per_px'] * 1e3:.4f} mm/px ± "
                   f"{100 * cal['scale_sd_rel']:.3f} % from {html.escape(cal['scale_source'])}; ")
         + 
                  f"link spread {100 * cal['link_spread']:.3f} %"),
        ("scale over the clip", _scale_change_text(cal)),
        ("gravity axis", f"roll {cal['roll_deg']:.2f}° from {html.escape(cal['roll_source'])} "
                         f"(A–D check {cal['axis_check_deg']:+.2f}°)"),
        ("knee difference", f"{s['quality']['knee_difference_deg']:.3f}° (mean |θ_A − θ_D|)"),
        ("smoother consistency", ", ".join(f"{k} NIS {v['nis']:.2f}" for k, v in
                                           s["quality"]["smoothers"].items()
                                           if not k[-1].isdigit())),
    ]
    captions = {
        "kinematics": "Knee angle, measured with the fitted and the nominal model; CoM "
                      "vertical velocity (RTS-smoothed, ±2 sd), the models and the take-off "
                      "velocity (the flight's parabola with the known g); normalised stroke "
                      "|BF|/d; foot height around the take-off. Dashed lines: release and "
                      "take-off.",
        "energy": "Energy breakdown of the fitted model from release to take-off.",
        "frames": "Frames around the take-off (time from take-off) with the tracked markers.",
    }
    figs = []
    for name in FIGURES:
        if name in images:
            b64 = base64.b64encode(images[name]).decode("ascii")
            wide = " style='grid-column:1/3'" if name != "energy" else ""
            figs.append(f"<figure{wide}><img alt='{name}' src='data:image/png;base64,{b64}'>"
                        f"<figcaption>{html.escape(captions[name])}</figcaption></figure>")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(s['trial'])}: take-off</title>
<style>{CSS}</style></head>
<body>
<h1>{html.escape(s['trial'])}: take-off analysis</h1>
<p class="note">{html.escape(result.spec.name)}, analysed by analyse {html.escape(
        s['program_version'])}. Values are ± one standard deviation.</p>
<table class="headline">{_rows(headline)}</table>
<h2>Events</h2><table>{_rows(events)}</table>
<h2>Measured against the nominal model</h2><table>{_rows(comparison)}</table>
<h2>Model fit to the measured knee angle</h2><table>{_rows(fit_rows)}</table>
<h2>Figures</h2><div class="grid">{''.join(figs)}</div>
<h2>Measurement quality</h2><table>{_rows(quality)}</table>
<script>document.body.dataset.imagesLoaded = Array.from(document.images)
  .filter(i => i.complete && i.naturalWidth > 0).length;</script>
</body></html>
"""
