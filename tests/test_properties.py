"""Property-based checks of the input edge (hypothesis): random and mutated robot specs,
camera files, manifests (TOML and CSV) and option values.

Whatever comes in, the parsers return a value or raise the program's own error naming the
file, and the command line ends with exit code 0, 1 or 2, its messages one line each and
never a traceback, and no file written outside ``--out``.
"""

import math
import re
import string
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.calibrate import load_camera
from pipeline.cli import main
from pipeline.errors import PipelineError
from pipeline.manifest import load_manifest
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


# -- imported tracks: units and timestamps ----------------------------------------------------
RHOMBUS_PX = [(100.0, 40.0), (60.0, 110.0), (140.0, 110.0), (100.0, 180.0)]   # B, A, D, F


def tracker_table(rows: list[tuple[float, list[tuple[float, float]]]], per_px: float) -> str:
    """A Tracker export (shared t column, y up) of ``rows``: (time, the four joints' pixel
    positions), in a unit of ``per_px`` per pixel."""
    lines = ["\tB\t\tA\t\tD\t\tF", "t\t" + "\t".join(["x", "y"] * 4)]
    for t, joints in rows:
        lines.append("\t".join([f"{t:.9g}"] + [f"{v:.12g}" for x, y in joints
                                                for v in (x * per_px, -y * per_px)]))
    return "\n".join(lines) + "\n"


@SETTINGS
@given(unit=st.sampled_from(["px", "mm", "cm", "m"]),
       px_per_m=st.floats(300, 3000), given_unit=st.booleans(),
       skipped=st.lists(st.integers(1, 38), max_size=4, unique=True),
       rate=st.sampled_from([240.0, 500.0, 1000.0, 2000.0, 5000.0]),
       offset_s=st.floats(0, 10))
def test_imported_units_and_clocks(tmp_path_factory, unit, px_per_m, given_unit, skipped,
                                   rate, offset_s):
    """Any unit and scale, rows skipped on the file's clock, any start time: the positions
    come back in the file's unit on their places (the rows skipped: gaps), the rate from the
    times, the unit found from the link (m and cm) or as given."""
    from pipeline.importers import UNITS, read_tracks

    scale = 1.0 if unit == "px" else 1.0 / px_per_m / UNITS[unit]     # file units per px
    rows = [(offset_s + i / rate, [(x + 0.01 * i, y - 0.02 * i) for x, y in RHOMBUS_PX])
            for i in range(40) if i not in skipped]
    link_px = math.hypot(40, 70)
    spec_link = link_px / px_per_m                      # the robot the file shows
    path = tmp_path_factory.mktemp("units") / "t.txt"
    path.write_text(tracker_table(rows, scale))
    tracks = read_tracks(path, fmt="tracker", names={j: j for j in "BADF"},
                         link_length_m=spec_link, units=unit if given_unit else None)
    found = unit if given_unit or unit in ("m", "cm") else "px"
    assert tracks.units == found
    assert tracks.fps == pytest.approx(rate, rel=1e-6)
    assert tracks.n_frames == 40
    pos = tracks.positions()
    for i in range(40):
        if i in skipped:
            assert np.isnan(pos[i]).all()
        else:
            want = np.array([(x + 0.01 * i, y - 0.02 * i) for x, y in RHOMBUS_PX]) * scale
            np.testing.assert_allclose(pos[i], want, rtol=1e-8, atol=1e-12 + 1e-9 * scale)
    assert tracks.pixel_size == pytest.approx(tracks.link_length_px / 150.0)


@SETTINGS
@given(tick=st.sampled_from([1e-6, 1 / 90000, 1 / 15360, 1 / 600, 1e-3]),
       ticks=st.one_of(st.integers(1, 3).map(float), st.floats(4.0, 5e4)),
       skipped=st.lists(st.integers(1, 198), max_size=6, unique=True),
       repeated=st.lists(st.integers(1, 198), max_size=3, unique=True),
       offset_s=st.floats(0, 100))
def test_container_clocks(tick, ticks, skipped, repeated, offset_s):
    """Timestamps rounded to the container's time base (a whole number of ticks to a frame,
    or at least 4), frames skipped and timestamps repeated: each frame's place comes back
    exactly, the repeats marked, the interval the rate's."""
    from pipeline.frames.source import clock_from_timestamps

    interval = ticks * tick
    places = [i for i in range(200) if i not in skipped]
    times, want = [], []
    for i in places:
        times.append(round((offset_s + i * interval) / tick) * tick)
        want.append(i)
        if i in repeated:
            times.append(times[-1])
            want.append(None)
    clock = clock_from_timestamps(times, path="c.mp4", tick_s=tick)
    first = want[0]
    assert list(clock.places) == [None if w is None else w - first for w in want]
    assert clock.interval_s == pytest.approx(interval, rel=1e-3)


@SETTINGS
@given(ticks=st.floats(0.3, 3.95).filter(lambda v: abs(v - round(v)) > 0.05 and
                                          not 1.0 < v < 1.3))
def test_a_time_base_too_coarse_to_place_frames_is_said_so(ticks):
    """Fewer than 4 ticks to a frame, and no whole number: the clock places the frames right
    or says that the time base is too coarse to — it never reads them wrong. (Between 1 and
    1.3 ticks a frame the timestamps are those of a clock of one tick a frame that skipped a
    frame now and then, and they are read so: 993 fps in 1 ms ticks is 1000 fps with gaps.)"""
    from pipeline.frames.source import CoarseClock, clock_from_timestamps

    times = [round(i * ticks) * 1e-3 for i in range(200)]
    try:
        clock = clock_from_timestamps(times, path="c.mp4", tick_s=1e-3)
    except CoarseClock as exc:
        assert "too coarse" in str(exc)
        return
    assert clock.places == tuple(range(200))
