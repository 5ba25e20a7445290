from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import PipelineWarning

from pipeline.errors import TrackingError
from pipeline.importers import (DLC_LEVELS, parse_names, read_deeplabcut,
                                read_deeplabcut_table, read_dltdv_xypts, read_tracker_table)

NAMES = {"B": "mass A", "A": "mass B", "D": "mass C", "F": "mass D"}


@pytest.fixture(scope="module")
def truth(samples):
    return pd.read_csv(samples / "demonstrator.truth.csv").iloc[:60]


def tracker_text(truth, delim="\t", multi=True, scale=0.002, decimal="."):
    """A Tracker export of the truth: metres, y up, origin at the image's top-left."""
    names = list(NAMES.values())
    lines = ["#multi:"] if multi else []
    lines.append(delim.join(n + delim * 2 for n in names).rstrip(delim))
    lines.append(delim.join(["t", "x", "y"] * 4))
    for _, r in truth.iterrows():
        vals = []
        for j in "BADF":
            x, y = r[f"{j}_x_px"] * scale, -r[f"{j}_y_px"] * scale
            cells = [f"{r['t_s']:.4f}", f"{x:.6f}", f"{y:.6f}"]
            if j == "D" and 10 <= r["frame"] < 13:   # a point Tracker lost
                cells[1:] = ["", ""]
            vals += [c.replace(".", decimal) for c in cells]
        lines.append(delim.join(vals))
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("delim, decimal, multi", [("\t", ".", True), (",", ".", False),
                                                   (";", ",", True)])
def test_tracker_tables(tmp_path, truth, delim, decimal, multi):
    path = tmp_path / "tracker.txt"
    path.write_text(tracker_text(truth, delim, multi, decimal=decimal))
    tracks = read_tracker_table(path, names=NAMES)
    assert tracks.n_frames == 60 and tracks.fps == pytest.approx(1000.0)
    pos = tracks.positions()
    np.testing.assert_allclose(pos[:, 0, 0], truth["B_x_px"] * 0.002, atol=1e-6)
    np.testing.assert_allclose(pos[:, 3, 1], truth["F_y_px"] * 0.002, atol=1e-6)
    assert np.isnan(pos[10:13, 2]).all() and np.isfinite(pos[13, 2]).all()
    assert ("D", 10, 12, "missing in the file") in tracks.gaps
    assert tracks.link_length_px == pytest.approx(0.15 * 450 * 0.002, rel=0.01)


def tracker_export_text(truth, delim="\t", multi=True, scale=0.002, decimal=".", clock="t",
                        extra=()):
    """Tracker's own export (ExportDataDialog): ONE clock column (t, or the frame number),
    then x, y (and the ``extra`` columns chosen in Tracker's table) of every mass; the name row
    starts with the delimiter (nothing over the clock) and names each mass once, over its
    first column."""
    names = list(NAMES.values())
    lines = ["#multi:"] if multi else []
    lines.append(delim.join([""] + [c for n in names for c in (n, "", *[""] * len(extra))]))
    lines.append(delim.join([clock] + ["x", "y", *extra] * 4))
    for _, r in truth.iterrows():
        cells = [f"{r['t_s']:.4f}" if clock == "t" else str(int(r["frame"]))]
        for j in "BADF":
            x, y = r[f"{j}_x_px"] * scale, -r[f"{j}_y_px"] * scale
            pair = [f"{x:.6f}", f"{y:.6f}"]
            if j == "D" and 10 <= r["frame"] < 13:   # a point Tracker lost
                pair = ["", ""]
            cells += pair + ["1.5"] * len(extra)
        lines.append(delim.join(c.replace(".", decimal) for c in cells))
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("delim, decimal, multi, clock, extra", [
    ("\t", ".", True, "t", ()), ("\t", ",", False, "t", ()), (",", ".", True, "t", ()),
    (";", ",", False, "t", ()), ("\t", ".", True, "frame", ()),
    ("\t", ".", True, "t", ("v", "pixelx", "pixely"))])
def test_tracker_export_with_one_shared_time_column(tmp_path, truth, delim, decimal, multi,
                                                    clock, extra):
    """Tracker's real export layout, tab, comma or semicolon separated, with and without the
    #multi: line, decimal commas where the delimiter allows them, time or frame number first
    (then the capture rate must be given)."""
    path = tmp_path / "export.txt"
    path.write_text(tracker_export_text(truth, delim, multi, decimal=decimal, clock=clock,
                                        extra=extra))
    if clock == "frame":
        with pytest.raises(TrackingError, match="counts frames, not time; pass the capture"):
            read_tracker_table(path, names=NAMES)
    tracks = read_tracker_table(path, names=NAMES, fps=1000.0 if clock == "frame" else None)
    assert tracks.n_frames == 60 and tracks.fps == pytest.approx(1000.0)
    pos = tracks.positions()
    for k, j in enumerate("BADF"):
        ok = np.isfinite(pos[:, k, 0])
        np.testing.assert_allclose(pos[ok, k, 0], truth[f"{j}_x_px"][ok] * 0.002, atol=1e-6)
        np.testing.assert_allclose(pos[ok, k, 1], truth[f"{j}_y_px"][ok] * 0.002, atol=1e-6)
    assert np.isnan(pos[10:13, 2]).all() and ("D", 10, 12, "missing in the file") in tracks.gaps
    assert tracks.link_length_px == pytest.approx(0.15 * 450 * 0.002, rel=0.01)


def test_tracker_with_capture_rate_and_bad_names(tmp_path, truth):
    path = tmp_path / "t.txt"
    path.write_text(tracker_text(truth))
    with pytest.warns(PipelineWarning, match="t column runs at 1000 fps, but --fps says 500"):
        assert read_tracker_table(path, names=NAMES, fps=500.0).fps == 500.0
    with pytest.raises(TrackingError, match=r"t.txt: no point called 'knee'.*mass A"):
        read_tracker_table(path, names={**NAMES, "A": "knee"})
    with pytest.raises(TrackingError, match="no point called 'B'"):
        read_tracker_table(path)
    (tmp_path / "junk.txt").write_text("a\nb\nc\nd\n")
    with pytest.raises(TrackingError, match=r"junk.txt: expected a t \(or frame\) column"):
        read_tracker_table(tmp_path / "junk.txt")


@pytest.mark.parametrize("origin", ["upper-left", "lower-left"])
def test_dltdv_xypts(tmp_path, truth, origin):
    """DLTdv8 (image rows, origin at the upper left) and DLTdv7 (origin at the lower left):
    the pixels come back exactly; read with the wrong origin, B would be below F, which is
    an error naming the other origin."""
    cols = {}
    for j, name in zip("BADF", ("body", "kneeL", "kneeR", "foot")):
        cols[f"{name}_cam1_X"] = truth[f"{j}_x_px"]
        cols[f"{name}_cam1_Y"] = (truth[f"{j}_y_px"] if origin == "upper-left"
                                  else 480 - truth[f"{j}_y_px"])
    table = pd.DataFrame(cols)
    table.loc[5, "kneeR_cam1_X"] = np.nan
    path = tmp_path / "trialxypts.csv"
    table.to_csv(path, index=False, na_rep="NaN")
    names = parse_names("B=body,A=kneeL,D=kneeR,F=foot")
    tracks = read_dltdv_xypts(path, fps=1000.0, names=names, height=480, origin=origin)
    pos = tracks.positions()
    np.testing.assert_allclose(pos[:, 1, 0], truth["A_x_px"], atol=1e-9)
    np.testing.assert_allclose(pos[:, 1, 1], truth["A_y_px"], atol=1e-9)
    assert np.isnan(pos[5, 2]).all()
    wrong = "lower-left" if origin == "upper-left" else "upper-left"
    with pytest.raises(TrackingError, match=f"B comes out below the foot F with the {wrong}"):
        read_dltdv_xypts(path, fps=1000.0, names=names, height=480, origin=wrong)
    with pytest.raises(TrackingError, match="not one of B, A, D, F"):
        parse_names("Q=body")
    with pytest.raises(TrackingError, match="no <name>_cam2_X"):
        read_dltdv_xypts(path, fps=1000.0, names=names, camera=2)


REAL_TRACKER = Path(__file__).parent / "data" / "tracker"       # Tracker's own projects
CAR_TRK = next((p for p in (REAL_TRACKER / "car.trk",
                            Path(__file__).resolve().parents[2] / "shared" / "real" / "tracker"
                            / "car.trk") if p.is_file()), None)


def trk_text(points: dict[str, dict[int, tuple[float, float]]], *, delta_t_ms: float,
             start: int = 0, step: int = 1) -> str:
    """A Tracker project as Tracker saves it (the layout of the real files in
    shared/real/tracker: a TrackerPanel; its VideoClip's startframe and stepsize; the clip
    control's delta_t in ms; each PointMass's framedata array, one entry "[n]" per marked
    video frame n with the image position x, y in pixels)."""
    masses = []
    for name, steps in points.items():
        items = "".join(
            f'<property name="[{n}]" type="object"><object class="org.opensourcephysics.'
            f'cabrillo.tracker.PointMass$FrameData"><property name="x" type="double">{float(x)!r}'
            f'</property><property name="y" type="double">{float(y)!r}</property></object>'
            f'</property>\n' for n, (x, y) in sorted(steps.items()))
        masses.append(
            '<property name="item" type="object"><object class="org.opensourcephysics.'
            f'cabrillo.tracker.PointMass"><property name="mass" type="double">1.0</property>'
            f'<property name="name" type="string">{name}</property><property name='
            '"framedata" type="array" class="[Lorg.opensourcephysics.cabrillo.tracker.'
            f'PointMass$FrameData;">\n{items}</property></object></property>\n')
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<object class="org.opensourcephysics.'
        'cabrillo.tracker.TrackerPanel">\n<property name="videoclip" type="object"><object '
        'class="org.opensourcephysics.media.core.VideoClip"><property name="startframe" '
        f'type="int">{start}</property><property name="stepsize" type="int">{step}</property>'
        '</object></property>\n<property name="clipcontrol" type="object"><object class="org.'
        'opensourcephysics.media.core.StepperClipControl"><property name="rate" type="double">'
        f'1.0</property><property name="delta_t" type="double">{delta_t_ms!r}</property>'
        '</object></property>\n<property name="tracks" type="collection" class="java.util.'
        f'ArrayList">\n{"".join(masses)}</property>\n</object>\n')


def test_tracker_projects_give_the_marked_pixels_and_the_clip_timing(tmp_path, truth):
    """A .trk in Tracker's layout: every marked image position back (pixels, y down, no
    conversion), rows from the first frame with all four joints, every stepsize frames, the
    rate from delta_t unless --fps gives the capture rate; a joint marked later than the
    others starts a gap."""
    from pipeline.importers import read_trk

    points = {name: {int(r["frame"]) + 7: (r[f"{j}_x_px"], r[f"{j}_y_px"])
                     for _, r in truth.iterrows()} for j, name in NAMES.items()}
    del points["mass C"][7 + 20]                                    # D unmarked in one frame
    path = tmp_path / "trial.trk"
    path.write_text(trk_text(points, delta_t_ms=1.0, start=3))
    tracks = read_trk(path, names=NAMES)
    assert tracks.n_frames == 60 and tracks.fps == pytest.approx(1000.0)
    assert tracks.video["first_frame_number"] == 7
    pos = tracks.positions()
    np.testing.assert_allclose(pos[:, 0, 0], truth["B_x_px"], atol=1e-12)
    np.testing.assert_allclose(pos[:, 3, 1], truth["F_y_px"], atol=1e-12)
    assert np.isnan(pos[20, 2]).all() and ("D", 20, 20, "missing in the file") in tracks.gaps
    assert read_trk(path, names=NAMES, fps=4000.0).fps == 4000.0
    path.write_text(trk_text(points, delta_t_ms=1.0, step=2))
    assert read_trk(path, names=NAMES).fps == pytest.approx(500.0)     # every other frame
    with pytest.raises(TrackingError, match=r"no point called 'knee'.*mass A, mass B"):
        read_trk(path, names={**NAMES, "A": "knee"})
    (tmp_path / "junk.trk").write_text("<html/>")
    with pytest.raises(TrackingError, match="junk.trk: not a Tracker project"):
        read_trk(tmp_path / "junk.trk")


def test_real_tracker_projects_are_read():
    """Tracker's own example projects: every point mass with its marks (image pixels, as in
    the XML: cup 3's first mark in CupsClips is (203.92, 35.04), falling to y 151 by frame 8),
    its tape measures and axes passed over; the clip timing 99 ms per frame."""
    import xml.etree.ElementTree as ET

    from pipeline.importers import read_trk, trk_clock, trk_point_masses

    cups = trk_point_masses(ET.parse(REAL_TRACKER / "CupsClips_CupsClips.trk").getroot())
    assert set(cups) == {"cup 3", "cup 7"}
    assert cups["cup 3"][0] == (203.92075078206466, 35.03649635036496)
    assert cups["cup 3"][8] == (204.17101147028154, 151.15745568300315)
    assert sorted(cups["cup 3"]) == list(range(9))
    protractor = trk_point_masses(ET.parse(REAL_TRACKER / "protractor2ab.trk").getroot())
    assert {"mass A", "mass B"} <= set(protractor)
    with pytest.raises(TrackingError, match=r"no point called 'B'.*cup 3, cup 7"):
        read_trk(REAL_TRACKER / "CupsClips_CupsClips.trk")
    # two cups cannot stand for four joints
    with pytest.raises(TrackingError, match="'cup 3' is given for both A and D and F"):
        read_trk(REAL_TRACKER / "CupsClips_CupsClips.trk",
                 names={"B": "cup 7", "A": "cup 3", "D": "cup 3", "F": "cup 3"})
    root = ET.parse(REAL_TRACKER / "CupsClips_CupsClips.trk").getroot()
    start, step, delta_ms = trk_clock(root)
    assert (start, step) == (0, 1) and delta_ms == pytest.approx(99.0)


@pytest.mark.skipif(CAR_TRK is None, reason="car.trk is not shipped: put src2/test/osp/car.trk "
                    "of github.com/OpenSourcePhysics/tracker (commit cc88882) into "
                    "tests/data/tracker/")
def test_a_tracker_project_in_another_language_is_read():
    """Tracker's car.trk (a project made in Spanish): its point mass and its many marks."""
    import xml.etree.ElementTree as ET

    from pipeline.importers import trk_point_masses

    car = trk_point_masses(ET.parse(CAR_TRK).getroot())
    assert "masa A" in car and len(car["masa A"]) > 10


@pytest.fixture(scope="module")
def analysed_video(samples, tmp_path_factory):
    """The demonstrator clip analysed from its video: its summary and its tracks."""
    import json

    from pipeline.cli import main

    out = tmp_path_factory.mktemp("video")
    assert main([str(samples / "demonstrator.mp4"), "--out", str(out)]) == 0
    folder = out / "demonstrator"
    return json.loads((folder / "summary.json").read_text()), \
        pd.read_csv(folder / "tracks.csv")


def _exports(tracks: pd.DataFrame, folder: Path) -> dict[str, tuple[Path, list[str]]]:
    """The video's tracks written in each importer's layout: path and the options it needs."""
    wide = tracks.pivot(index="frame", columns="marker", values=["x_px", "y_px"])
    frames = wide.index.to_numpy()
    xy = {j: (wide[("x_px", j)].to_numpy(), wide[("y_px", j)].to_numpy()) for j in "BADF"}
    out = {}
    # Tracker's export: shared t, then x, y per mass; its default coordinates (origin at the
    # image centre, y up, pixels)
    lines = ["#multi:", "\t" + "\t".join(f"{n}\t" for n in NAMES.values()).rstrip("\t"),
             "t\t" + "\t".join(["x", "y"] * 4)]
    for i, f in enumerate(frames):
        cells = [f"{f / 1000:.4f}"]
        for j in "BADF":
            x, y = xy[j][0][i] - 200.0, 240.0 - xy[j][1][i]
            cells += ["", ""] if np.isnan(x) else [f"{x:.6f}", f"{y:.6f}"]
        lines.append("\t".join(cells))
    (folder / "export.txt").write_text("\n".join(lines) + "\n")
    names = ",".join(f"{j}={n}" for j, n in NAMES.items())
    out["tracker"] = (folder / "export.txt", ["--names", names])
    points = {NAMES[j]: {int(f): (xy[j][0][i], xy[j][1][i]) for i, f in enumerate(frames)
                         if np.isfinite(xy[j][0][i])} for j in "BADF"}
    (folder / "project.trk").write_text(trk_text(points, delta_t_ms=1.0))
    out["trk"] = (folder / "project.trk", ["--names", names])
    cols8 = {f"{n}_cam1_{a}": xy[j][k] for j, n in zip("BADF", ("body", "kL", "kR", "foot"))
             for k, a in enumerate("XY")}
    pd.DataFrame(cols8).to_csv(folder / "dltdv8xypts.csv", index=False, na_rep="NaN")
    out["dltdv8"] = (folder / "dltdv8xypts.csv",
                     ["--fps", "1000", "--names", "B=body,A=kL,D=kR,F=foot"])
    cols7 = {f"pt{k + 1}_cam1_{a}": (xy[j][0] if a == "X" else 480 - xy[j][1])
             for k, j in enumerate("BADF") for a in "XY"}
    pd.DataFrame(cols7).to_csv(folder / "dltdv7xypts.csv", index=False, na_rep="NaN")
    out["dltdv7"] = (folder / "dltdv7xypts.csv",
                     ["--fps", "1000", "--height", "480", "--names", "B=pt1,A=pt2,D=pt3,F=pt4"])
    tracks.to_csv(folder / "long.csv", index=False)
    out["csv"] = (folder / "long.csv", [])
    # DeepLabCut: one animal in CSV, its joints named B, A, D, F; two individuals in H5 (the
    # robot and a marker on the floor), named individual/bodypart. A few points of knee D are
    # unlikely: gaps.
    likelihood = {j: np.where(np.isfinite(xy[j][0]), 0.99, np.nan) for j in "BADF"}
    likelihood["D"][10:13] = 0.4
    single = dlc_table(frames, {("", j): (xy[j][0], xy[j][1], likelihood[j]) for j in "BADF"})
    single.to_csv(folder / "trialDLC_resnet50_robotDec24shuffle1_100000.csv")
    out["dlc"] = (folder / "trialDLC_resnet50_robotDec24shuffle1_100000.csv", ["--fps", "1000"])
    parts = {("robot", n): (xy[j][0], xy[j][1], likelihood[j])
             for j, n in zip("BADF", ("body", "knee", "knee2", "foot"))}
    parts[("floor", "knee")] = (np.full(len(frames), 20.0), np.full(len(frames), 400.0),
                                np.full(len(frames), 0.95))
    dlc_table(frames, parts).to_hdf(folder / "trialDLC_dlcrnetms5.h5", key="df_with_missing",
                                    format="table", mode="w")
    out["dlc-h5"] = (folder / "trialDLC_dlcrnetms5.h5",
                     ["--fps", "1000", "--names", "B=body,A=robot/knee,D=knee2,F=foot"])
    return out


def dlc_table(frames, points, scorer="DLC_resnet50_robotDec24shuffle1_100000"):
    """A table as DeepLabCut writes its predictions: columns (scorer, [individuals,] bodyparts,
    coords), rows the frames. ``points``: (individual or "", bodypart) → (x, y, likelihood)."""
    several = any(ind for ind, _ in points)
    columns, data = [], []
    for (ind, part), (x, y, p) in points.items():
        for coord, values in zip(("x", "y", "likelihood"), (x, y, p)):
            columns.append((scorer, ind, part, coord) if several else (scorer, part, coord))
            data.append(values)
    names = list(DLC_LEVELS) if several else ["scorer", "bodyparts", "coords"]
    return pd.DataFrame(np.array(data).T, index=frames,
                        columns=pd.MultiIndex.from_tuples(columns, names=names))


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["tracker", "trk", "dltdv8", "dltdv7", "dlc", "dlc-h5", "csv"])
def test_a_trial_from_its_exported_tracks_measures_as_from_its_video(analysed_video, tmp_path,
                                                                     fmt, capsys):
    """The same trial from its video and from its tracks exported in each tool's layout
    (`analyse --tracks FILE --format …`, with the exposure the video showed): the take-off
    values agree within their sds."""
    import json

    from pipeline.cli import main

    video, tracks = analysed_video
    path, options = _exports(tracks, tmp_path)[fmt]
    out = tmp_path / "out"
    args = ["--tracks", str(path), "--format", fmt.split("-")[0], "--out", str(out),
            "--exposure-ms",
            f"{video['tracking']['exposure_s'] * 1e3:.6f}", *options]
    assert main(args) == 0, capsys.readouterr().err
    s = json.loads((out / path.stem / "summary.json").read_text())
    assert (out / path.stem / "report.html").is_file()
    a, b = video["takeoff"], s["takeoff"]
    assert abs(a["time_s"] - b["time_s"]) <= a["time_sd_s"]
    for key, sd in (("knee_angle_deg", "knee_angle_sd_deg"),
                    ("com_vertical_velocity_mps", "com_vertical_velocity_sd_mps")):
        assert abs(a[key] - b[key]) <= a[sd], key
    assert abs(video["efficiency"] - s["efficiency"]) <= video["efficiency_sd"]
    assert abs(video["release_time_s"] - s["release_time_s"]) <= video["release_sd_s"]


@pytest.mark.slow
def test_a_manifest_of_digitised_trials(analysed_video, tmp_path, capsys):
    """Manifest trials may give tracks (with their format and names) instead of a video; a
    trial that gives both, or tracks without a format, is an error naming it."""
    import json

    from pipeline.cli import main

    video, tracks = analysed_video
    exports = _exports(tracks, tmp_path)
    names = exports["trk"][1][1]
    (tmp_path / "trials.toml").write_text(
        '[defaults]\nfps = 1000\n'
        f'[[trial]]\ntracks = "{exports["csv"][0].name}"\nformat = "csv"\n'
        f'[[trial]]\ntracks = "{exports["trk"][0].name}"\nformat = "trk"\nnames = "{names}"\n'
        f'[[trial]]\ntracks = "{exports["dltdv7"][0].name}"\nformat = "dltdv7"\nheight = 480\n'
        'names = "B=pt1,A=pt2,D=pt3,F=pt4"\n')
    out = tmp_path / "out"
    assert main(["--manifest", str(tmp_path / "trials.toml"), "--out", str(out), "--jobs", "1",
                 "--exposure-ms", f"{video['tracking']['exposure_s'] * 1e3:.6f}"]) == 0
    table = pd.read_csv(out / "batch_summary.csv")
    assert list(table["status"]) == ["ok", "ok", "ok"]
    for stem in ("long", "project", "dltdv7xypts"):
        s = json.loads((out / stem / "summary.json").read_text())
        assert abs(s["takeoff"]["knee_angle_deg"] - video["takeoff"]["knee_angle_deg"]) \
            <= video["takeoff"]["knee_angle_sd_deg"]
    capsys.readouterr()
    (tmp_path / "bad.toml").write_text('[[trial]]\nvideo = "a.mp4"\ntracks = "long.csv"\n')
    assert main(["--manifest", str(tmp_path / "bad.toml"), "--out", str(out)]) == 1
    assert "trial 1: give either 'video' or 'tracks', not both" in capsys.readouterr().err
    (tmp_path / "bad.toml").write_text('[[trial]]\ntracks = "long.csv"\n')
    assert main(["--manifest", str(tmp_path / "bad.toml"), "--out", str(out)]) == 1
    assert "'tracks' needs 'format', one of tracker, trk" in capsys.readouterr().err
    (tmp_path / "bad.toml").write_text('[[trial]]\ntracks = "long.csv"\nformat = "dltdv7"\n'
                                       'height = 480.5\n')
    assert main(["--manifest", str(tmp_path / "bad.toml"), "--out", str(out)]) == 1
    assert "trial 1: 'height' must be the image height in pixels, a whole number, got 480.5" \
        in capsys.readouterr().err


@pytest.mark.slow
def test_tracks_in_any_length_unit_measure_the_same(analysed_video, tmp_path, capsys):
    """The video's tracks as Tracker tables in pixels, mm, cm and m (y up): the unit is
    found from the link length (or given), and every take-off value and sd is the same
    (values within 1 % of their sd, sds within 1 %: the files round each unit its own way)."""
    import json

    from pipeline.cli import main

    _, tracks = analysed_video
    wide = tracks.pivot(index="frame", columns="marker", values=["x_px", "y_px"])
    metres_per_px = 0.15 / 67.5                       # the sample: 450 px/m
    results = {}
    for unit, per_px in (("px", 1.0), ("mm", 1e3 * metres_per_px),
                         ("cm", 1e2 * metres_per_px), ("m", metres_per_px)):
        lines = ["\t" + "\t".join(f"{n}\t" for n in NAMES.values()).rstrip("\t"),
                 "t\t" + "\t".join(["x", "y"] * 4)]
        for f in wide.index:
            cells = [f"{f / 1000:.4f}"]
            for j in "BADF":
                x, y = wide.loc[f, ("x_px", j)], wide.loc[f, ("y_px", j)]
                cells += ["", ""] if np.isnan(x) else [f"{x * per_px:.9g}", f"{-y * per_px:.9g}"]
            lines.append("\t".join(cells))
        path = tmp_path / f"in_{unit}.txt"
        path.write_text("\n".join(lines) + "\n")
        out = tmp_path / "out"
        given = ["--units", "mm"] if unit == "mm" else []    # mm cannot be told from pixels
        names = ",".join(f"{j}={n}" for j, n in NAMES.items())
        assert main(["--tracks", str(path), "--format", "tracker", "--names", names, "--out",
                     str(out), *given]) == 0, capsys.readouterr().err
        results[unit] = json.loads((out / path.stem / "summary.json").read_text())
        header = (out / path.stem / "tracks.csv").read_text().splitlines()[0]
        assert f"x_{unit}" in header
    ref = results["px"]
    pairs = [("takeoff", "time_s", "time_sd_s"), ("takeoff", "knee_angle_deg", "knee_angle_sd_deg"),
             ("takeoff", "com_vertical_velocity_mps", "com_vertical_velocity_sd_mps"),
             ("", "efficiency", "efficiency_sd"), ("", "release_time_s", "release_sd_s")]
    for unit, s in results.items():
        assert s["tracking"]["units"] == unit
        for block, key, sd in pairs:
            got, want = (s[block], ref[block]) if block else (s, ref)
            assert abs(got[key] - want[key]) <= 0.01 * want[sd], (unit, key)
            assert got[sd] == pytest.approx(want[sd], rel=0.01), (unit, sd)


def test_a_unit_no_link_length_fits_is_refused(tmp_path, truth):
    """Links of 0.05 units for a 0.15 m link: too short for pixels, no length in mm, cm or m."""
    from pipeline.importers import read_tracks

    path = tmp_path / "t.txt"
    path.write_text(tracker_text(truth, scale=0.05 / 67.5))
    with pytest.raises(TrackingError, match=r"t.txt: the links measure 0.05.*--units"):
        read_tracks(path, fmt="tracker", names=NAMES, link_length_m=0.15)
    assert read_tracks(path, fmt="tracker", names=NAMES, link_length_m=0.15,
                       units="m").units == "m"


@pytest.mark.parametrize("names, message", [
    ({**NAMES, "B": NAMES["F"], "F": NAMES["B"]}, "are the names of B and F swapped"),
    ({**NAMES, "B": NAMES["A"], "A": NAMES["B"]}, "not a rhombus of equal links; are the names "
                                                  "right"),
    ({**NAMES, "D": NAMES["A"]}, "'mass B' is given for both A and D"),
])
def test_wrong_names_say_what_is_wrong(tmp_path, truth, names, message):
    path = tmp_path / "t.txt"
    path.write_text(tracker_text(truth))
    with pytest.raises(TrackingError, match=f"t.txt: .*{message}"):
        read_tracker_table(path, names=names)


def test_conflicting_rows_infinite_coordinates_and_a_rate_against_fps(tmp_path, truth):
    from pipeline.importers import read_pixel_csv

    rows = []
    for _, r in truth.iterrows():
        for j in "BADF":
            rows.append({"frame": int(r["frame"]), "t_s": r["t_s"], "marker": j,
                         "x_px": r[f"{j}_x_px"], "y_px": r[f"{j}_y_px"]})
    table = pd.DataFrame(rows)
    fast = tmp_path / "fast.csv"
    table.assign(t_s=table["t_s"] / 2).to_csv(fast, index=False)
    with pytest.warns(PipelineWarning, match=r"t_s column runs at 2000 fps, but --fps says "
                                             "1000"):
        assert read_pixel_csv(fast, fps=1000.0).fps == 1000.0
    clash = pd.concat([table, table.iloc[[8]].assign(x_px=table.iloc[8]["x_px"] + 3)])
    clash.to_csv(tmp_path / "clash.csv", index=False)
    with pytest.raises(TrackingError, match="two rows for frame 2, marker B give different"):
        read_pixel_csv(tmp_path / "clash.csv", fps=1000.0)
    same = pd.concat([table, table.iloc[[8]]])            # the same row twice is one row
    same.to_csv(tmp_path / "same.csv", index=False)
    assert read_pixel_csv(tmp_path / "same.csv", fps=1000.0).n_frames == 60
    table.loc[13, "y_px"] = np.inf
    table.to_csv(tmp_path / "inf.csv", index=False)
    with pytest.raises(TrackingError, match="an infinite coordinate for A in row 4"):
        read_pixel_csv(tmp_path / "inf.csv", fps=1000.0)


def test_rows_the_file_skips_are_gaps_on_its_clock(tmp_path, truth):
    """A Tracker table whose t column skips two frames: gaps there, every later row on its
    own time, never shifted onto the frames before."""
    path = tmp_path / "t.txt"
    path.write_text(tracker_text(truth.drop(index=[20, 21])))
    tracks = read_tracker_table(path, names=NAMES)
    assert tracks.n_frames == 60
    pos = tracks.positions()
    assert np.isnan(pos[20:22]).all()
    np.testing.assert_allclose(pos[22:, 0, 0], truth["B_x_px"][22:] * 0.002, atol=1e-6)


def test_a_per_mass_table_places_each_mass_by_its_own_clock(tmp_path, truth):
    """A DataTool copy: each mass its own t, x, y; B's columns end early (ragged) and the
    other masses start a frame later: each row on its own mass's clock."""
    names = list(NAMES.values())
    lines = ["\t".join(n + "\t\t" for n in names).rstrip("\t"), "\t".join(["t", "x", "y"] * 4)]
    for k, (_, r) in enumerate(truth.iterrows()):
        cells = []
        for j in "BADF":
            if (j == "B" and k >= 50) or (j != "B" and k == 0):
                cells += ["", "", ""]
            else:
                cells += [f"{r['t_s']:.4f}", f"{r[f'{j}_x_px'] * 0.002:.6f}",
                          f"{-r[f'{j}_y_px'] * 0.002:.6f}"]
        lines.append("\t".join(cells))
    path = tmp_path / "datatool.txt"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(TrackingError, match="every joint needs a position in the first frame"):
        read_tracker_table(path, names=NAMES)
    lines[2] = "\t".join(f"{truth['t_s'][0]:.4f}\t{truth[f'{j}_x_px'][0] * 0.002:.6f}\t"
                         f"{-truth[f'{j}_y_px'][0] * 0.002:.6f}" for j in "BADF")
    path.write_text("\n".join(lines) + "\n")
    tracks = read_tracker_table(path, names=NAMES)
    pos = tracks.positions()
    assert tracks.n_frames == 60 and np.isnan(pos[50:, 0]).all()
    np.testing.assert_allclose(pos[:50, 0, 0], truth["B_x_px"][:50] * 0.002, atol=1e-6)
    np.testing.assert_allclose(pos[:, 3, 1], truth["F_y_px"] * 0.002, atol=1e-6)


def test_times_printed_to_a_millisecond_at_240_fps(tmp_path, truth):
    """Tracker's t column rounded to 3 decimals at 240 fps (4.17 ms a frame): read on an
    even clock at 240 fps, not refused as uneven."""
    lines = ["\t" + "\t".join(f"{n}\t" for n in NAMES.values()).rstrip("\t"),
             "t\t" + "\t".join(["x", "y"] * 4)]
    for i, (_, r) in enumerate(truth.iterrows()):
        lines.append("\t".join([f"{i / 240:.3f}"] + [f"{v:.6f}" for j in "BADF" for v in (
            r[f"{j}_x_px"] * 0.002, -r[f"{j}_y_px"] * 0.002)]))
    path = tmp_path / "t.txt"
    path.write_text("\n".join(lines) + "\n")
    tracks = read_tracker_table(path, names=NAMES)
    assert tracks.fps == pytest.approx(240.0, rel=1e-3) and tracks.n_frames == 60
    assert np.isfinite(tracks.positions()).all()


DLC_FILES = Path(__file__).parent / "data" / "deeplabcut"
DLC_SINGLE = "reachingvideo1shortDLC_resnet50_TESTNov4shuffle1_10"
DLC_MULTI = "m3v1mp4shortDLC_effnet_b0_multi_mouseApr12shuffle1_5_el_filtered"


@pytest.mark.parametrize("stem, individuals, parts, rows", [
    (DLC_SINGLE, [""], ["bodypart1", "bodypart2", "bodypart3", "objectA"], 12),
    (DLC_MULTI, ["individual1", "individual2", "individual3", "single"],
     ["bodypart1", "bodypart2", "bodypart3", "corner1", "corner2"], 31),
])
def test_deeplabcuts_own_files_are_read_as_written(stem, individuals, parts, rows):
    """DeepLabCut's own outputs (one animal; several, with empty cells): the CSV's cells as
    printed, and its H5 twin the same table."""
    import csv

    table = read_deeplabcut_table(DLC_FILES / f"{stem}.csv")
    assert sorted(set(table.columns.get_level_values("individuals"))) == individuals
    assert sorted(set(table.columns.get_level_values("bodyparts"))) == parts
    assert set(table.columns.get_level_values("coords")) == {"x", "y", "likelihood"}
    assert list(table.index) == list(range(rows))
    text = (DLC_FILES / f"{stem}.csv").read_text()
    printed = [r for r in csv.reader(text.splitlines()) if r and r[0] not in DLC_LEVELS]
    assert len(printed) == rows
    for r, row in zip(printed, table.itertuples(index=False)):
        assert [float(c) if c else None for c in r[1:]] == \
            [None if np.isnan(v) else v for v in row]
    h5 = read_deeplabcut_table(DLC_FILES / f"{stem}.h5")
    pd.testing.assert_frame_equal(h5, table)


def test_deeplabcut_points_by_name_likelihood_and_what_is_refused(tmp_path, truth):
    """A file in DeepLabCut's layout: the joints' pixels come back exactly; unlikely points
    are gaps (or kept with a lower --min-likelihood); a body part two individuals have is
    named individual/bodypart; an unlikely first point, a missing name and a lost frame rate
    are errors saying so."""
    from pipeline.importers import read_tracks

    frames = truth["frame"].to_numpy()
    p = {j: np.full(len(frames), 0.97) for j in "BADF"}
    p["A"][20:23] = 0.5
    points = {("robot", n): (truth[f"{j}_x_px"], truth[f"{j}_y_px"], p[j])
              for j, n in zip("BADF", ("body", "knee", "kneeR", "foot"))}
    points[("cage", "knee")] = (truth["B_x_px"] + 500, truth["B_y_px"], p["B"])
    path = tmp_path / "trialDLC.csv"
    dlc_table(frames, points).to_csv(path)
    names = {"B": "body", "A": "robot/knee", "D": "kneeR", "F": "foot"}
    pos = read_deeplabcut(path, fps=1000.0, names=names).positions()
    np.testing.assert_allclose(pos[:, 3, 0], truth["F_x_px"], atol=1e-9)
    np.testing.assert_allclose(pos[:, 1, 1][:20], truth["A_y_px"][:20], atol=1e-9)
    assert np.isnan(pos[20:23, 1]).all() and np.isfinite(pos[23:, 1]).all()
    kept = read_deeplabcut(path, fps=1000.0, names=names, min_likelihood=0.4).positions()
    assert np.isfinite(kept).all()
    with pytest.raises(TrackingError, match="no point called 'knee'.*robot/knee"):
        read_deeplabcut(path, fps=1000.0, names={**names, "A": "knee"})
    p["D"][0] = 0.2
    dlc_table(frames, points).to_csv(path)
    with pytest.raises(TrackingError, match=r"first row 'kneeR' \(D\) has likelihood 0.2, "
                                            r"below 0.9 \(--min-likelihood\)"):
        read_deeplabcut(path, fps=1000.0, names=names)
    with pytest.raises(TrackingError, match="holds no frame rate; pass the capture rate"):
        read_tracks(path, fmt="dlc", names=names)
    with pytest.raises(TrackingError, match="a least likelihood is for DeepLabCut"):
        read_tracks(path, fmt="csv", fps=1000.0, min_likelihood=0.5)
    other = tmp_path / "other.csv"
    other.write_text("frame,B_x_px\n0,1\n")
    with pytest.raises(TrackingError, match="not a DeepLabCut file"):
        read_deeplabcut(other, fps=1000.0)
    from pipeline.cli import main
    from pipeline.manifest import ManifestError, load_manifest

    assert main(["--tracks", str(path), "--format", "csv", "--min-likelihood", "0.5"]) == 2
    assert main([str(path.with_suffix(".mp4")), "--min-likelihood", "0.5"]) == 2
    manifest = tmp_path / "trials.toml"
    manifest.write_text(f'[[trial]]\ntracks = "{path.name}"\nformat = "dlc"\n'
                        'min_likelihood = 0.5\n')
    assert load_manifest(manifest)[0].min_likelihood == 0.5
    manifest.write_text(f'[[trial]]\ntracks = "{path.name}"\nformat = "csv"\n'
                        'min_likelihood = 0.5\n')
    with pytest.raises(ManifestError, match="'min_likelihood' is for DeepLabCut's files"):
        load_manifest(manifest)
    twice = tmp_path / "twice.csv"
    twice.write_text("scorer,s,s\nscorer,s,s\nbodyparts,B,B\ncoords,x,y\n0,1,2\n")
    with pytest.raises(TrackingError, match="the header row 'scorer' comes twice"):
        read_deeplabcut(twice, fps=1000.0)
    empty = tmp_path / "empty.csv"
    empty.write_text("scorer,s,s\nbodyparts,B,B\ncoords,x,y\n")
    with pytest.raises(TrackingError, match="empty.csv: no rows of positions"):
        read_deeplabcut(empty, fps=1000.0)
    dup = tmp_path / "dup.csv"
    dup.write_text("scorer,s,s,s,s\nbodyparts,B,B,B,B\ncoords,x,y,x,y\n0,1,2,3,4\n")
    with pytest.raises(TrackingError, match="the body part 'B' has its x column twice"):
        read_deeplabcut(dup, fps=1000.0)
    (tmp_path / "folder.csv").mkdir()
    with pytest.raises(TrackingError, match="folder.csv: is a folder, not a file of tracks"):
        read_tracks(tmp_path / "folder.csv", fmt="dlc", fps=1000.0)
    text = tmp_path / "text.h5"
    text.write_text("not hdf5\n")
    with pytest.raises(TrackingError, match=r"text.h5: cannot be read as HDF5: not an HDF5 file, "
                                            r"or a damaged one \(\w+\)$"):
        read_deeplabcut(text, fps=1000.0)
    assert main(["--tracks", str(path), "--format", "dlc", "--fps", "1000", "--names",
                 "B:hip"]) == 2
    series = tmp_path / "series.h5"
    pd.Series([1.0, 2.0]).to_hdf(series, key="df_with_missing")
    with pytest.raises(TrackingError, match="series.h5: not a DeepLabCut table"):
        read_deeplabcut(series, fps=1000.0)
    broken = tmp_path / "broken.h5"
    broken.write_bytes(b"\x89HDF\r\n\x1a\nnot really")
    with pytest.raises(TrackingError, match="broken.h5: cannot be read as HDF5"):
        read_deeplabcut(broken, fps=1000.0)
