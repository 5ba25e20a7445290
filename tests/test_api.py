"""The Python interface: the guide's worked example run as it stands, against the samples'
truth, and the names ``import pipeline`` gives."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import pipeline

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "guide.md"


def guide_example() -> str:
    """The code of the guide's "Using it from Python" section."""
    text = GUIDE.read_text()
    section = text.split("## Using it from Python", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert blocks, "the section has no python example"
    return "\n".join(blocks)


@pytest.mark.slow
def test_the_guides_example_runs_and_measures_the_samples(tmp_path, monkeypatch, capsys):
    (tmp_path / "sample_videos").symlink_to(ROOT / "sample_videos")
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(guide_example(), str(GUIDE), "exec"), scope)
    truth = json.loads((ROOT / "sample_videos" / "demonstrator.truth.json").read_text())
    s = scope["result"].summary
    to, tt = s.takeoff, truth["takeoff"]
    assert abs(to.knee_angle.value - tt["knee_angle_deg"]) <= 1.0
    assert abs(to.com_vertical_velocity.value / tt["com_vertical_velocity_mps"] - 1) <= 0.01
    assert abs(s.efficiency.value - truth["efficiency"]) <= 0.01
    assert (to.knee_angle.unit, to.com_vertical_velocity.unit) == ("deg", "mps")
    # what the batch wrote is what the analysis returns, read back
    saved = scope["saved"]
    assert saved.summary.to_dict() == json.loads((tmp_path / "results" / "demonstrator"
                                                  / "summary.json").read_text())
    written, returned = saved.summary.to_dict(), s.to_dict()
    assert Path(written["video"].pop("path")) == Path(returned["video"].pop("path")).absolute()
    assert json.dumps(written) == json.dumps(returned)      # the same clip, the same numbers
    assert list(saved.timeseries.columns) == list(scope["result"].timeseries.columns)
    assert saved.timeseries["com_vy_mps"].to_numpy() == pytest.approx(
        scope["result"].timeseries["com_vy_mps"].to_numpy(), nan_ok=True, rel=1e-12)
    assert [o.status for o in scope["done"].outcomes] == ["ok", "ok"]
    assert list(scope["done"].groups["trials"]) == [1, 1]      # two specs: two groups
    assert set(scope["batch"].trials) == {"demonstrator", "payload"}
    said = capsys.readouterr().out
    assert f"{to.knee_angle.value:.2f} ± {to.knee_angle.sd:.2f}°" in said


def test_the_public_names_are_there_and_imported_when_first_used():
    """Every name of ``pipeline.__all__`` resolves; ``import pipeline`` itself imports none
    of the heavy libraries (the command's ``--help`` stays fast)."""
    code = ("import sys, pipeline; heavy = [m for m in ('cv2', 'pandas', 'scipy', 'numpy') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
    for name in pipeline.__all__:
        assert getattr(pipeline, name) is not None, name
    assert callable(pipeline.analyse_video) and pipeline.Estimate(1, 0.1, "m").value == 1.0
    with pytest.raises(AttributeError, match="no attribute 'analyze_video'"):
        pipeline.analyze_video


def test_a_folder_that_holds_no_results_is_one_clear_error(tmp_path):
    with pytest.raises(pipeline.PipelineError, match=r"results folder .*: no summary.json"):
        pipeline.load_result(tmp_path)
    (tmp_path / "summary.json").write_text('{"trial": "x"}')
    with pytest.raises(pipeline.PipelineError, match="summary.json is not a trial summary"):
        pipeline.load_result(tmp_path)
    with pytest.raises(pipeline.PipelineError, match="batch folder .*: no batch_summary.csv"):
        pipeline.load_batch(tmp_path)
    with pytest.raises(pipeline.PipelineError, match="not a folder"):
        pipeline.load_result(tmp_path / "absent")
