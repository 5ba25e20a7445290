"""The batch's tables: one row per trial (``batch_summary.csv``) and the groups' means and
sds (``batch_groups.csv``), from the trials' outcomes."""

from __future__ import annotations

import json
import math
from typing import Sequence

import pandas as pd

from ..robot import default_robot_path
from ..summary import QUANTITIES
from ..trial import Outcome, spec_key

__all__ = ["batch_table", "group_table", "GROUP_METRICS"]


GROUP_METRICS = tuple(q.key for q in QUANTITIES)
"""The ``batch_summary.csv`` columns averaged per group: the headline results
(:data:`pipeline.summary.QUANTITIES`)."""


def _group_names(outcomes: Sequence[Outcome]) -> list[str]:
    """The group of each trial: trials with the same labels and the same robot spec (by
    content) form a group, named by its labels ("unlabelled" without), and, where specs
    differ under one name, by its spec file (its path, where two files share a name)."""
    keys = [(o.trial.labels, o.inputs.get("robot_sha256") or spec_key(o.trial.robot))
            for o in outcomes]
    base = [o.trial.label_text or "unlabelled" for o in outcomes]
    specs = [o.trial.robot or default_robot_path() for o in outcomes]
    names = base
    for spec_name in (lambda p: p.name, str):
        by_name: dict[str, set] = {}
        for n, k in zip(names, keys):
            by_name.setdefault(n, set()).add(k)
        if all(len(v) == 1 for v in by_name.values()):
            break
        names = [f"{b} · {spec_name(p)}" if len(by_name[n]) > 1 else n
                 for n, b, p in zip(names, base, specs)]
    return names


def batch_table(outcomes: Sequence[Outcome]) -> pd.DataFrame:
    """One row per trial: name, video, labels, group, status, error, then every summary
    field (nested keys joined by dots; lists as JSON)."""
    rows = []
    for o, group in zip(outcomes, _group_names(outcomes)):
        t = o.trial
        own = {"trial": t.name, "video": str(t.video), "group": group,
               "status": o.status, "reused": o.reused, "error": o.error,
               "warnings": " | ".join(o.warnings), "robot": str(t.robot or ""),
               "camera": str(t.camera or ""), "seconds": round(o.seconds, 3)}
        own.update({f"label.{k}": v for k, v in t.labels})
        row = {}
        if o.summary:                     # the trial's own columns are its identity
            flat = pd.json_normalize(o.summary.to_dict(), sep=".").iloc[0].to_dict()
            row.update({k: json.dumps(v) if isinstance(v, (list, dict)) else v
                        for k, v in flat.items() if k not in own})
        rows.append({**own, **row})
    return pd.DataFrame(rows)


def group_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per group (in order of appearance): trials, successful trials, the robot spec and its
    body-mass fraction, and the mean and sample sd (ddof 1) of each :data:`GROUP_METRICS`
    column over the successful trials (``<column>.mean``, ``<column>.sd``)."""
    order = list(dict.fromkeys(table["group"]))
    counts = table.groupby("group", sort=False).size().rename("trials")
    ok = table[table["status"] == "ok"]
    values = pd.DataFrame({c: pd.to_numeric(ok[c], errors="coerce") if c in ok else math.nan
                           for c in GROUP_METRICS}, index=ok.index)
    values["group"] = ok["group"]
    stats = values.groupby("group", sort=False).agg(["mean", lambda v: v.std(ddof=1)])
    stats.columns = [f"{c}.{'mean' if how == 'mean' else 'sd'}" for c, how in stats.columns]
    first = ok.groupby("group", sort=False).first()
    out = pd.DataFrame({"group": order, "trials": counts.reindex(order).to_numpy(),
                        "ok": ok.groupby("group").size().reindex(order, fill_value=0)
                        .to_numpy()})
    if "robot.body_mass_fraction" in first:
        out["body_mass_fraction"] = pd.to_numeric(
            first["robot.body_mass_fraction"].reindex(order), errors="coerce").to_numpy()
        out["robot"] = first["robot.spec"].reindex(order).to_numpy()
    stats = stats.reindex(order)
    for column in stats.columns:
        out[column] = stats[column].to_numpy(dtype=float)
    for column in GROUP_METRICS:            # no trial analysed at all
        for how in ("mean", "sd"):
            if f"{column}.{how}" not in out:
                out[f"{column}.{how}"] = math.nan
    return out
