"""Results folders read back, for a notebook or a script: a trial's folder
(:func:`load_result`) and a batch's (:func:`load_batch`).

A trial read back holds what :func:`pipeline.analysis.analyse_video` returned and ``analyse``
wrote: the typed summary (:class:`~pipeline.summary.TrialSummary`, as
``TrialResult.summary``), the kinematics per frame (``TrialResult.timeseries``) and the
tracks (``TrialResult.tracks_table``), with the hashes of its inputs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .errors import PipelineError
from .summary import TrialSummary

__all__ = ["SavedTrial", "SavedBatch", "load_result", "load_batch", "ResultsError"]


class ResultsError(PipelineError):
    """A results folder cannot be read back (missing, or not written by ``analyse``)."""


@dataclass(frozen=True, eq=False)
class SavedTrial:
    """A trial's results folder: ``summary.json``, ``timeseries.csv``, ``tracks.csv`` and
    ``inputs.json`` (``None`` in a folder written without it)."""

    folder: Path
    summary: TrialSummary
    timeseries: pd.DataFrame
    tracks_table: pd.DataFrame
    inputs: dict | None


@dataclass(frozen=True, eq=False)
class SavedBatch:
    """A batch's ``--out`` folder: ``batch_summary.csv`` (a row per trial), ``batch_groups.csv``
    (a row per group) and the trials it analysed, by name."""

    folder: Path
    table: pd.DataFrame
    groups: pd.DataFrame
    trials: dict[str, SavedTrial]


def _read_json(path: Path, what: str):
    return _read(path, what, lambda p: json.loads(p.read_text(encoding="utf-8")))


def _read_csv(path: Path, what: str) -> pd.DataFrame:
    return _read(path, what, pd.read_csv)


def _read(path: Path, what: str, parse):
    """``parse(path)``; a file missing or unreadable is a :class:`ResultsError` naming the
    ``what`` folder (``results folder``, ``batch folder``)."""
    try:
        return parse(path)
    except FileNotFoundError:
        raise ResultsError(f"{what} {path.parent}: no {path.name} (not written by "
                           "analyse, or not complete)") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ResultsError(f"{what} {path.parent}: {path.name} cannot be read ({exc})") \
            from None


def load_result(folder: str | Path) -> SavedTrial:
    """A trial's results folder (``DIR/<trial>/``) read back; a folder that is not one is a
    :class:`ResultsError` naming it."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ResultsError(f"results folder {folder}: not a folder")
    data = _read_json(folder / "summary.json", "results folder")
    try:
        summary = TrialSummary.from_dict(data)
    except ValueError as exc:
        raise ResultsError(f"results folder {folder}: summary.json is {exc}") from None
    inputs = _read_json(folder / "inputs.json", "results folder") \
        if (folder / "inputs.json").is_file() else None
    return SavedTrial(folder, summary, _read_csv(folder / "timeseries.csv", "results folder"),
                      _read_csv(folder / "tracks.csv", "results folder"), inputs)


def load_batch(folder: str | Path) -> SavedBatch:
    """A batch's output folder (``--out``) read back, with each trial it analysed (those
    whose status is ``ok``); a folder that is not one is a :class:`ResultsError`."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ResultsError(f"batch folder {folder}: not a folder")
    table = _read_csv(folder / "batch_summary.csv", "batch folder")
    groups = _read_csv(folder / "batch_groups.csv", "batch folder")
    if "trial" not in table or "status" not in table:
        raise ResultsError(f"batch folder {folder}: batch_summary.csv has no trial and "
                           "status columns (not written by analyse)")
    ok = table.loc[table["status"] == "ok", "trial"].astype(str)
    return SavedBatch(folder, table, groups, {name: load_result(folder / name) for name in ok})
