"""One spring for a group of trials: the joint fit, and the group's loss budget.

Trials of one robot (same spec and labels) share its spring and its friction, but each has its
own release and charge. The joint fit matches every trial's measured knee angle
(:class:`~pipeline.fit.KneeData`) with the linkage model at once: one stiffness, natural angle
and damping per knee for the group, a release instant and a start angle per trial. One stroke
hardly tells the natural angle from the stiffness (they trade off: the torque at the charged
angle is what the opening shows); strokes from different charged angles pin it down.

The fit is the single fit's (:func:`~pipeline.fit.fit_linkage`) on every trial at once: the
optimiser works on the stiffness and the spring torque at a reference angle (the trials' mean
charged angle) rather than on the natural angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .budget import (BUDGET_QUANTITIES, FACTORS, STEP_SDS, ModelState, NoTakeoff, model_parts,
                     nominal_state)
from .errors import FitError, located
from .fit import KneeData, LinkageFit, SpringEstimate, fit_linkage, knee_floor_rad
from .markers.centre import MARKER_FLOOR_PX
from .robot import RobotSpec
from .summary import BudgetLine, CalibrationInfo, Estimate, TrialSummary

__all__ = ["GroupFit", "GroupResult", "joint_fit", "group_budget", "fit_groups", "knee_data_from"]


@dataclass(frozen=True, eq=False)
class GroupFit(SpringEstimate):
    """The group's spring and damping, and each trial's release and start angle."""

    release_s: tuple[float, ...]
    charged_angle_rad: tuple[float, ...]
    rms_residual_rad: float
    n_points: int
    success: bool
    covariance: np.ndarray = field(repr=False)
    """``(3 + n, 3 + n)``: stiffness, natural angle, damping, then each trial's start angle."""


def joint_fit(trials: Sequence[KneeData], spec: RobotSpec, *, name: str = "group",
              jackknife: bool = True) -> GroupFit:
    """Fit one stiffness, natural angle and damping to every trial's knee angle, each trial
    with its own release and start angle.

    The shared parameters' sds are the larger of the fit's covariance and, from three trials
    on (``jackknife``), the leave-one-out estimate: the markers' systematic errors differ
    from one pose to the next, so the trials disagree by more than their noise, which the
    covariance alone does not see (on rendered trials it is about half the jackknife's).

    Raises :class:`~pipeline.errors.FitError` for fewer than two trials or a failed fit."""
    n = len(trials)
    with located(name):
        if n < 2:
            raise FitError(f"a joint fit needs two trials or more, got {n}")
        got = fit_linkage(trials, spec, max_evaluations=40)
        if got.covariance is None:
            raise FitError("the joint fit does not determine its parameters")
    p, shared = got.x, LinkageFit.SHARED
    phys = got.physical_covariance()
    natural = got.natural_angle()
    if jackknife and n >= 3:
        # leave each trial out in turn: the shared parameters' spread (jackknife variance)
        left = [joint_fit([d for j, d in enumerate(trials) if j != i], spec, name=name,
                          jackknife=False) for i in range(n)]
        values = np.array([[g.stiffness_per_knee.value, g.natural_angle.value,
                            g.damping_per_knee.value] for g in left])
        spread = np.sqrt((n - 1) / n * np.sum((values - values.mean(axis=0)) ** 2, axis=0))
        own = np.sqrt(np.maximum(np.diag(phys)[:shared], 1e-300))
        grow = np.r_[np.maximum(spread / own, 1.0), np.ones(n)]
        phys = phys * np.outer(grow, grow)       # the correlations kept
    sd = np.sqrt(np.maximum(np.diag(phys), 0.0))
    rms = math.sqrt(float(np.mean(np.concatenate(
        [(got.residuals(i) * trials[i].noise_rad) ** 2 for i in range(n)]))))
    return GroupFit(
        stiffness_per_knee=Estimate(p[0] * spec.stiffness_per_knee_Nm_per_rad, sd[0],
                                    "Nm_per_rad"),
        natural_angle=Estimate(natural, sd[1], "rad"),
        damping_per_knee=Estimate(max(p[2], 0.0), sd[2], "Nms_per_rad"),
        release_s=tuple(got.release_s(i) for i in range(n)),
        charged_angle_rad=tuple(got.charged_rad(i) for i in range(n)),
        rms_residual_rad=rms, n_points=int(sum(len(d.t) for d in trials)),
        success=bool(got.solution.success), covariance=phys)


def group_budget(spec: RobotSpec, group: GroupFit,
                 measured: Sequence[Mapping[str, tuple[float, float]]],
                 measured_charge_rad: Sequence[float]) -> dict[str, BudgetLine] | str:
    """The group's loss budget: the trials' budgets with the group's spring and damping (each
    from its own charge), averaged; sds from the joint fit's covariance and the measured
    values' (of a mean of the trials). ``measured`` and ``measured_charge_rad`` are per trial,
    in the joint fit's order. A string says why there is none."""
    n = len(measured)
    given = spec.charged_angle_rad is not None

    def mean_parts(v: np.ndarray):
        """The trials' mean start and end values and parts for physical parameters ``v``
        (k, θ₀, c, then each trial's start angle)."""
        got = [model_parts(spec, nominal_state(spec, spec.charged_angle_rad if given
                                               else measured_charge_rad[i]),
                           ModelState(v[0], v[1], v[2], v[3 + i])) for i in range(n)]
        return (np.mean([g.start for g in got], axis=0), np.mean([g.end for g in got], axis=0),
                {f: np.mean([g.parts[f] for g in got], axis=0) for f in FACTORS})

    v0 = np.r_[group.stiffness_per_knee.value, group.natural_angle.value,
               group.damping_per_knee.value, group.charged_angle_rad]
    cov = group.covariance
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    try:
        start, end, parts = mean_parts(v0)
        grads = {f: np.zeros((len(BUDGET_QUANTITIES), len(v0))) for f in (*FACTORS, "end")}
        for j in range(len(v0)):
            if sd[j] <= 0:
                continue
            step = np.zeros(len(v0))
            step[j] = STEP_SDS * sd[j]
            _, end_j, parts_j = mean_parts(v0 + step)
            grads["end"][:, j] = (end_j - end) / step[j]
            for f in FACTORS:
                grads[f][:, j] = (parts_j[f] - parts[f]) / step[j]
    except NoTakeoff as exc:
        return f"a model between the spec and the group's fit does not take off ({exc})"
    lines = {}
    for q, key in enumerate(BUDGET_QUANTITIES):
        values = np.array([m[key][0] for m in measured])
        value_sd = math.sqrt(sum(m[key][1] ** 2 for m in measured)) / n
        model_sd = {f: math.sqrt(max(float(grads[f][q] @ cov @ grads[f][q]), 0.0))
                    for f in (*FACTORS, "end")}
        out = {f: Estimate(float(parts[f][q]), model_sd[f]) for f in FACTORS}
        out["residual"] = Estimate(float(values.mean() - end[q]),
                               math.hypot(value_sd, model_sd["end"]))
        lines[key] = BudgetLine(nominal=float(start[q]), measured=float(values.mean()),
                                parts=out)
    return lines


# ------------------------------------------------------------------------------------------
# a batch's groups, from the trials' folders
# ------------------------------------------------------------------------------------------
def knee_data_from(folder: Path, spec: RobotSpec) -> tuple[KneeData, TrialSummary]:
    """A trial's :class:`~pipeline.fit.KneeData` from what ``analyse`` wrote into ``folder``
    (``summary.json`` and ``timeseries.csv``; the markers' systematic floor from its scale and
    ``spec``'s link length), and its summary."""
    import json

    import pandas as pd

    s = TrialSummary.from_dict(json.loads((folder / "summary.json").read_text()))
    ts = pd.read_csv(folder / "timeseries.csv", usecols=["t_s", "knee_angle_raw_deg"])
    t, theta = ts["t_s"].to_numpy(), np.radians(ts["knee_angle_raw_deg"].to_numpy())
    exposure = s.tracking.exposure_s or 0.0
    release = s.release_onset.value
    # the frames exposed wholly before the release
    static = int(np.sum(t + 0.5 * exposure < release))
    with located(folder):
        data = KneeData.select(
            t, theta, fps=s.video.fps, release_s=release, static_frames=static,
            charged_rad=math.radians(s.charged_knee_angle.value),
            takeoff_frame=None if s.takeoff is None else
            s.takeoff.frame - s.video.first_frame_analysed, exposure_s=exposure,
            floor_rad=knee_floor_rad(_centre_floor_m(s.calibration), spec.segment_length_m))
    return data, s


def _centre_floor_m(calibration: CalibrationInfo) -> float:
    """The centre's systematic error a trial's fit was given (m); a summary written before
    it was recorded: this tracker's."""
    if calibration.centre_floor_m is not None:
        return calibration.centre_floor_m
    return MARKER_FLOOR_PX * calibration.metres_per_px


def measured_of(s: TrialSummary) -> dict[str, tuple[float, float]]:
    """A trial's measured take-off values for the loss budget."""
    to = s.takeoff
    return {"efficiency": (s.efficiency.value, s.efficiency.sd),
            "com_vertical_velocity_mps": (to.com_vertical_velocity.value,
                                          to.com_vertical_velocity.sd),
            "takeoff_knee_angle_deg": (to.knee_angle.value, to.knee_angle.sd)}


SINGLE_FIT = (("stiffness_per_knee", "stiffness_per_knee_Nm_per_rad"),
              ("natural_angle", "natural_angle_deg"),
              ("damping_per_knee", "damping_per_knee_Nms_per_rad"))
"""The fitted parameters and their ``summary.json`` keys (``fit.parameters``)."""


@dataclass(frozen=True, eq=False)
class GroupResult:
    """A group's joint fit, its trials' single fits (mean, sd and the median of their own
    sds, per parameter) and its loss budget (or why there is none)."""

    group: str
    trials: tuple[str, ...]
    fit: GroupFit
    singles: dict[str, tuple[float, float, float]]
    budget: dict[str, BudgetLine] | str

    def joint(self) -> dict[str, tuple[float, float]]:
        """The joint fit's value and sd per :data:`SINGLE_FIT` parameter (natural angle in °)."""
        f = self.fit
        return {"stiffness_per_knee": (f.stiffness_per_knee.value, f.stiffness_per_knee.sd),
                "natural_angle": (math.degrees(f.natural_angle.value),
                                  math.degrees(f.natural_angle.sd)),
                "damping_per_knee": (f.damping_per_knee.value, f.damping_per_knee.sd)}

    @property
    def narrowed(self) -> float:
        """How many times narrower the joint fit leaves the natural angle than one trial's
        fit does (the median of the single fits' sds over the joint fit's)."""
        joint_sd = self.joint()["natural_angle"][1]
        return self.singles["natural_angle"][2] / joint_sd if joint_sd > 0 else math.nan

    def row(self) -> dict:
        """Its columns of ``batch_groups.csv``."""
        out = {"joint.trials": len(self.trials)}
        for name, key in SINGLE_FIT:
            value, sd = self.joint()[name]
            mean, spread, own = self.singles[name]
            unit = key[len(name):]
            out.update({f"joint.{name}{unit}": value, f"joint.{name}_sd{unit}": sd,
                        f"single.{name}{unit}.mean": mean, f"single.{name}{unit}.sd": spread,
                        f"single.{name}_sd{unit}.median": own})
        out["joint.natural_angle_narrowed"] = self.narrowed
        if isinstance(self.budget, str):
            out["joint.loss_budget_reason"] = self.budget
        else:
            for key, line in self.budget.items():
                for part, value in line.json().items():
                    out[f"joint.loss_budget.{key}.{part}"] = value
        return out


def fit_groups(table, out_dir: Path) -> dict[str, GroupResult | str]:
    """Per group of a batch (rows of :func:`pipeline.report.tables.batch_table`): the joint fit of
    the trials analysed that took off, read from their folders in ``out_dir``; a string says
    why a group has none (fewer than two such trials, a fit that failed)."""
    from .errors import PipelineError
    from .robot import load_robot, require_rhomboid

    out: dict[str, GroupResult | str] = {}
    for group, rows in table.groupby("group", sort=False):
        ok = rows[rows["status"] == "ok"]
        if "takeoff.frame" in ok:
            ok = ok[ok["takeoff.frame"].notna()]
        else:
            ok = ok.iloc[:0]
        if len(ok) < 2:
            out[group] = f"{len(ok)} trial{'s' if len(ok) != 1 else ''} with a take-off " \
                         "(a joint fit needs two)"
            continue
        kind = ok["robot.kind"].iloc[0] if "robot.kind" in ok else "rhomboid"
        if kind != "rhomboid":
            out[group] = f"the joint fit is the rhomboid linkage's (these are {kind})"
            continue
        try:
            spec = require_rhomboid(load_robot(ok["robot.spec"].iloc[0]), "the joint fit")
            read = [knee_data_from(Path(out_dir) / name, spec) for name in ok["trial"]]
            group_fit = joint_fit([d for d, _ in read], spec, name=str(group))
        except (PipelineError, OSError, KeyError, ValueError) as exc:
            out[group] = f"the joint fit failed ({exc})"
            continue
        singles = {}
        for name, key in SINGLE_FIT:
            values = [getattr(s.fit.parameters, name).value for _, s in read]
            own = [getattr(s.fit.parameters, name).sd for _, s in read]
            singles[name] = (float(np.mean(values)), float(np.std(values, ddof=1)),
                             float(np.median(own)))
        budget = group_budget(spec, group_fit, [measured_of(s) for _, s in read],
                              [math.radians(s.charged_knee_angle.value) for _, s in read])
        out[group] = GroupResult(str(group), tuple(ok["trial"]), group_fit, singles, budget)
    return out
