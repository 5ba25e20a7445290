"""The guide's column dictionary ("Output columns") against the CSV files the program writes:
every column written is in it, and every column it names (but for families, ``<…>``) is
written; one naming rule for units and sds."""

import json
import re
from pathlib import Path

import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.columns import output_name

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "guide.md"


def dictionary() -> dict[str, list[str]]:
    """Each file's heading in the guide's "Output columns" → the column names of its table."""
    text = GUIDE.read_text(encoding="utf-8").split("## Output columns")[1].split("\n## ")[0]
    out = {}
    for block in text.split("\n### ")[1:]:
        heading, _, body = block.partition("\n")
        out[heading.strip()] = re.findall(r"^\| `([^`]+)` \|", body, re.M)
    return out


def check(written: list[str], listed: list[str], *, every_listed: bool = True) -> None:
    families = [re.compile("^" + re.sub(r"<[^>]+>", ".+", re.escape(n)) + "$")
                for n in listed if "<" in n]
    plain = [n for n in listed if "<" not in n]
    unlisted = [c for c in written if c not in plain and not any(f.match(c) for f in families)]
    assert not unlisted, f"columns written but not in the guide: {unlisted}"
    if every_listed:
        missing = [n for n in plain if n not in written]
        assert not missing, f"columns in the guide but not written: {missing}"
    for c in written:                       # one rule: angles in degrees, sds before the unit
        assert not re.search(r"_rad(ps2?)?(_|$)", c.replace("_per_rad", "")), c
        assert not re.search(r"_(s|m|mps|mps2|deg|degps|J|px)_sd$", c), c


@pytest.mark.parametrize("name, written", [
    ("knee_angle_rad", ("knee_angle_deg", True)), ("knee_angle_rad_sd", ("knee_angle_sd_deg",
                                                                         True)),
    ("com_vy_mps_sd", ("com_vy_sd_mps", False)), ("knee_acc_radps2", ("knee_acc_degps2", True)),
    ("stiffness_per_knee_Nm_per_rad", ("stiffness_per_knee_Nm_per_rad", False)),
    ("stroke_sd", ("stroke_sd", False)), ("fraction_ke_x", ("fraction_ke_x", False)),
])
def test_the_naming_rule(name, written):
    assert output_name(name) == written


def test_a_trials_files_and_the_renderers_truth(tmp_path, samples):
    listed = dictionary()
    assert main([str(samples / "demonstrator.mp4"), "--out", str(tmp_path)]) == 0
    folder = tmp_path / "demonstrator"
    series = pd.read_csv(folder / "timeseries.csv")
    check(list(series.columns), listed["`timeseries.csv`"])
    summary = json.loads((folder / "summary.json").read_text())
    assert series["knee_angle_deg"].max() == pytest.approx(                 # in degrees
        summary["model"]["takeoff_knee_angle_deg"], abs=60)
    tracks = pd.read_csv(folder / "tracks.csv")
    check(list(tracks.columns), listed["`tracks.csv`"], every_listed=False)
    assert {"frame", "t_s", "marker", "x_px", "y_px", "detected", "quality"} == \
        set(tracks.columns)
    truth = pd.read_csv(samples / "demonstrator.truth.csv")
    check(list(truth.columns), listed["`<stem>.truth.csv` of `analyse render`"])


@pytest.mark.slow
def test_the_models_and_the_design_studies(tmp_path):
    listed = dictionary()
    assert main(["simulate", "--out", str(tmp_path / "sim")]) == 0
    check(list(pd.read_csv(tmp_path / "sim" / "timeseries.csv").columns),
          listed["`timeseries.csv` of `analyse simulate`"])
    written: set[str] = set()
    for preset in ("prismatic", "baton", "payload", "height", "force"):
        assert main(["sweep", preset, "--out", str(tmp_path)]) == 0
        columns = list(pd.read_csv(tmp_path / f"sweep-{preset}" / f"{preset}.csv").columns)
        check(columns, listed["`sweep-<preset>/<preset>.csv` of `analyse sweep`"],
              every_listed=False)
        written |= set(columns)
    assert main(["sweep", "--move", "body:foot", "--out", str(tmp_path)]) == 0
    columns = list(pd.read_csv(tmp_path / "sweep-what-if" / "what-if.csv").columns)
    written |= set(columns)
    check(sorted(written), listed["`sweep-<preset>/<preset>.csv` of `analyse sweep`"])


@pytest.mark.slow
def test_a_batchs_tables(tmp_path, samples):
    listed = dictionary()
    payload = ["--robot", str(samples / "payload.robot.toml"), "--fps", "1000"]
    (tmp_path / "trials.toml").write_text(
        f'[[trial]]\nvideo = "{samples / "demonstrator.mp4"}"\nlabel = "baseline"\n'
        f'[[trial]]\nvideo = "{samples / "payload.mp4"}"\nlabel = "payload"\n'
        f'robot = "{payload[1]}"\nfps = 1000\n')
    assert main(["--manifest", str(tmp_path / "trials.toml"), "--out", str(tmp_path / "out"),
                 "--jobs", "1"]) == 0
    table = pd.read_csv(tmp_path / "out" / "batch_summary.csv")
    check(list(table.columns), listed["`batch_summary.csv`"], every_listed=False)
    fixed = [n for n in listed["`batch_summary.csv`"] if "<" not in n]
    assert [c for c in table.columns if c in fixed] == fixed
    groups = pd.read_csv(tmp_path / "out" / "batch_groups.csv")
    check(list(groups.columns), listed["`batch_groups.csv`"], every_listed=False)
