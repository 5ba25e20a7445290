"""Property-based checks of the input edge (hypothesis): random and mutated robot specs,
camera files, manifests (TOML and CSV) and option values.

Whatever comes in, the parsers return a value or raise the program's own error naming the
file, and the command line ends with exit code 0, 1 or 2, its messages one line each and
never a traceback, and no file written outside ``--out``.
"""

import re
import string
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.batch import load_manifest
from pipeline.calibrate import load_camera
from pipeline.cli import main
from pipeline.errors import PipelineError
from pipeline.robot import default_robot_path

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])
SPEC = default_robot_path().read_text()
CAMERA = ("image_width_px = 640\nimage_height_px = 480\n"
          "camera_matrix = [[800.0, 0, 320.0], [0, 800.0, 240.0], [0, 0, 1]]\n"
          "distortion = [-0.1, 0.01, 0, 0, 0]\nrms_reprojection_px = 0.2\nboards_used = 8\n")
MANIFEST_TOML = ('[defaults]\nfps = 1000\n\n[[trial]]\nvideo = "a.mp4"\nlabel = "base"\n\n'
                 '[[trial]]\nvideo = "b.mp4"\nname = "bee"\nfps = 500\n')
MANIFEST_CSV = "video,name,fps,label\na.mp4,,1000,base\nb.mp4,bee,500,\n"

values = st.one_of(
    st.integers(-10**12, 10**12).map(str), st.floats(allow_nan=True, allow_infinity=True).map(
        lambda v: repr(v).replace("inf", "inf").replace("nan", "nan")),
    st.sampled_from(["nan", "inf", "-inf", "1e309", "-0.0", "true", "false", '"x"', "[]",
                     "[1, 2]", "{}", '""', "1e-320", "0"]),
    st.text(string.printable, max_size=12).map(lambda t: '"' + t.replace('"', "")
                                               .replace("\\", "") + '"'))


def mutate(text: str, data) -> str:
    """One of: a value replaced, a line dropped, a line duplicated, an unknown key added,
    random characters spliced in."""
    lines = text.splitlines()
    kind = data.draw(st.sampled_from(["value", "drop", "duplicate", "unknown", "splice"]))
    i = data.draw(st.integers(0, len(lines) - 1))
    if kind == "value" and "=" in lines[i]:
        key = lines[i].split("=", 1)[0]
        lines[i] = f"{key}= {data.draw(values)}"
    elif kind == "drop":
        del lines[i]
    elif kind == "duplicate":
        lines.insert(i, lines[i])
    elif kind == "unknown":
        lines.insert(i, f"surprise_{data.draw(st.integers(0, 9))} = {data.draw(values)}")
    else:
        at = data.draw(st.integers(0, len(text)))
        return text[:at] + data.draw(st.text(max_size=8)) + text[at:]
    return "\n".join(lines) + "\n"


def one_line_each(err: str) -> list[str]:
    lines = err.strip().splitlines()
    assert "Traceback" not in err
    assert all(line.startswith("analyse: ") for line in lines), lines
    return lines


def files_in(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.mark.slow
@SETTINGS
@given(data=st.data())
def test_mutated_robot_specs(tmp_path_factory, capsys, data):
    folder = tmp_path_factory.mktemp("spec")
    spec = folder / "robot.toml"
    spec.write_text(mutate(SPEC, data), encoding="utf-8")
    rc = main(["simulate", "--robot", str(spec)])
    captured = capsys.readouterr()
    lines = one_line_each(captured.err)
    assert rc in (0, 1)
    if rc == 1:
        assert len(lines) == 1 and str(spec) in lines[0]
    assert files_in(folder) == {"robot.toml"}


@SETTINGS
@given(data=st.data())
def test_mutated_camera_files(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("camera") / "camera.toml"
    path.write_text(mutate(CAMERA, data), encoding="utf-8")
    try:
        cam = load_camera(path)
    except PipelineError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
    else:
        assert cam.matrix.shape == (3, 3)


@SETTINGS
@given(data=st.data(), csv=st.booleans())
def test_mutated_manifests(tmp_path_factory, data, csv):
    folder = tmp_path_factory.mktemp("manifest")
    path = folder / ("trials.csv" if csv else "trials.toml")
    if csv:
        lines = MANIFEST_CSV.splitlines()
        i = data.draw(st.integers(0, len(lines) - 1))
        cells = lines[i].split(",")
        j = data.draw(st.integers(0, len(cells) - 1))
        cells[j] = data.draw(st.text(string.printable.replace("\n", "").replace("\r", ""),
                                     max_size=10))
        lines[i] = ",".join(cells)
        if data.draw(st.booleans()):
            lines.insert(data.draw(st.integers(0, len(lines))), data.draw(st.text(max_size=10)))
        text = "\n".join(lines) + "\n"
    else:
        text = mutate(MANIFEST_TOML, data)
    path.write_text(text, encoding="utf-8")
    try:
        trials = load_manifest(path)
    except PipelineError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
    else:
        names = [t.name for t in trials]
        assert len(set(names)) == len(names)
        for t in trials:
            assert "/" not in t.name and not t.name.startswith(".") and "\0" not in t.name
            assert t.fps is None or (t.fps > 0 and t.fps == t.fps)


OPTIONS = ("--fps", "--marker-diameter", "--frames")


@SETTINGS
@given(option=st.sampled_from(OPTIONS),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                       st.integers(-10**9, 10**9).map(str),
                       st.text(string.printable, min_size=1, max_size=8)))
def test_random_option_values(tmp_path_factory, capsys, option, value):
    """``analyse track`` of a video that is not there, with a random value for one option:
    a usage error (2) naming the option, or the missing video (1); one line, nothing
    written."""
    folder = tmp_path_factory.mktemp("options")
    video = folder / "none.mp4"
    rc = main(["track", str(video), "--out", str(folder / "out"), f"{option}={value}"])
    lines = one_line_each(capsys.readouterr().err)
    assert rc in (1, 2) and len(lines) == 1
    assert (option in lines[0]) if rc == 2 else (str(video) in lines[0])
    assert files_in(folder) == set()


@pytest.mark.parametrize("argv", [["sim\0ulate"], ["simulate", "--robot", "a\0b.toml"],
                                  ["vid\0eo.mp4"]])
def test_a_nul_character_is_one_line(capsys, argv):
    assert main(argv) in (1, 2)
    lines = one_line_each(capsys.readouterr().err)
    assert len(lines) == 1 and re.search("NUL", lines[0])
