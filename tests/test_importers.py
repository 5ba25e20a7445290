import numpy as np
import pandas as pd
import pytest

from pipeline.errors import TrackingError
from pipeline.importers import parse_names, read_dltdv_xypts, read_tracker_table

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
