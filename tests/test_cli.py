import json
import math

import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.model.linkage import simulate
from pipeline.output import OWNER_FILE
from pipeline.robot import default_robot_path


def test_help_lists_every_verb(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    verbs = [line.split()[0] for line in out.split("verbs:")[1].splitlines() if line.strip()
             and line.startswith("  ") and not line.startswith("   ")]
    assert verbs == ["calibrate", "render", "track", "flight", "simulate", "sweep"]   # no
    #                                                                        pseudo-verb
    assert "analyse VIDEO ... measures the take-off" in out
    assert main(["VIDEO", "--help"]) == 0                   # as the help says
    assert "--overlay" in capsys.readouterr().out


def test_every_option_and_argument_has_help_text():
    import argparse

    from pipeline.cli import analyse, calibrate, flight, render, simulate, sweep, track

    for verb in (analyse, calibrate, flight, render, simulate, sweep, track):
        for action in verb.parser()._actions:
            assert action.help and action.help != argparse.SUPPRESS, \
                (verb.__name__, action.option_strings or action.dest)


@pytest.mark.parametrize("argv, meant", [
    (["calibrat"], "did you mean calibrate?"),
    (["simulat", "--help"], "did you mean simulate?"),
    (["VIDEO", "--help"], None),
    (["sample_videos/demonstrator.mp4", "--overaly", "o.mp4"], "did you mean --overlay?"),
    (["render", "o.mp4", "--sed", "3"], "did you mean --seed?"),
    (["simulate", "--charged-angel", "30"], "did you mean --charged-angle?"),
    (["frobnicate"], ""),
])
def test_a_misspelt_verb_or_option_is_named_with_its_likely_meaning(argv, meant, capsys,
                                                                      tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = main(argv)
    err = capsys.readouterr().err.strip()
    if meant is None:              # asks for help on a word that is no verb: the video's options
        assert code == 0
        return
    assert code == 2 and len(err.splitlines()) == 1
    if meant:
        assert meant in err
    else:
        assert "did you mean" not in err and "neither a verb nor an existing video" in err


def test_version_is_the_installed_distributions(capsys):
    """The version comes from the distribution ``takeoff-analysis`` (the name ``pipeline`` on
    the package index belongs to an unrelated project)."""
    from importlib.metadata import version

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"analyse {version('takeoff-analysis')}"


def test_simulate_prints_the_table_and_writes_outputs(tmp_path, capsys, demonstrator):
    keep = tmp_path / "notes.txt"
    keep.write_text("mine")
    assert main(["simulate", "--charged-angle", "25", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    model = simulate(demonstrator, charged_angle_rad=math.radians(25)).takeoff
    assert f"{model.com_vy_mps:.3f} m/s" in out and "premature" in out
    assert "vertical KE of CoM" in out
    summary = json.loads((tmp_path / "simulate.json").read_text())
    assert summary["takeoff"]["com_vertical_velocity_mps"] == pytest.approx(model.com_vy_mps)
    assert sum(summary["energy_fractions"].values()) == pytest.approx(1.0, abs=1e-6)
    ts = pd.read_csv(tmp_path / "timeseries.csv")
    assert ts["t_s"].iloc[-1] == pytest.approx(model.time_s)
    for png in ("kinematics.png", "energy.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert keep.read_text() == "mine"
    # no staging left; the ownership file lists what the program wrote, not the user's file
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == [OWNER_FILE]
    listed = json.loads((tmp_path / OWNER_FILE).read_text())["files"]
    assert listed == sorted(["simulate.json", "timeseries.csv", "kinematics.png", "energy.png"])


def test_simulate_no_takeoff_is_an_error_without_outputs(tmp_path, capsys):
    spec = tmp_path / "foot.toml"
    spec.write_text("""name = "all at the foot"
segment_length_m = 0.15
[spring]
stiffness_per_knee_Nm_per_rad = 0.7
natural_angle_deg = 178.0
[masses_kg]
body = 0.0
upper_links = 0.0
knees = 0.0
lower_links = 0.0
foot = 0.2
""")
    out = tmp_path / "out"
    assert main(["simulate", "--robot", str(spec), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(spec) in err and "no take-off" in err
    assert not out.exists()


def test_simulate_bad_spec_and_bad_angle(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n")
    assert main(["simulate", "--robot", str(bad)]) == 1
    err = capsys.readouterr().err
    assert str(bad) in err and "masses_kg is missing" in err
    assert main(["simulate", "--charged-angle", "190"]) == 2          # out of (0, 180)
    assert "--charged-angle" in capsys.readouterr().err
    assert main(["simulate", "--charged-angle", "179"]) == 1          # beyond the natural angle
    assert "--charged-angle" in capsys.readouterr().err


@pytest.mark.parametrize("argv, option", [
    (["render", "OUT.mp4", "--fps", "0"], "--fps"),
    (["render", "OUT.mp4", "--noise", "-1"], "--noise"),
    (["render", "OUT.mp4", "--exposure-ms", "inf"], "--exposure-ms"),
    (["render", "OUT.mp4", "--crf", "2.5"], "--crf"),
    (["VIDEO.mp4", "--exposure-ms", "-1"], "--exposure-ms"),
    (["VIDEO.mp4", "--exposure-ms", "nan"], "--exposure-ms"),
    (["VIDEO.mp4", "--fps", "1e300"], "--fps"),
    (["VIDEO.mp4", "--fps", "1e-300"], "--fps"),
    (["VIDEO.mp4", "--marker-diameter", "1e6"], "--marker-diameter"),
    (["VIDEO.mp4", "--marker-diameter", "-5"], "--marker-diameter"),
    (["track", "VIDEO.mp4", "--marker-diameter", "nan"], "--marker-diameter"),
    (["calibrate", "a.png", "--pattern", "9x6", "--square-mm", "0", "-o", "c.toml"],
     "--square-mm"),
    (["sweep", "payload", "--payload-g", "-3"], "--payload-g"),
    (["VIDEO.mp4", "--rolling-shutter-ms", "-0.5"], "--rolling-shutter-ms"),
    (["VIDEO.mp4", "--readout", "bottom-up"], "--rolling-shutter-ms"),
    (["VIDEO.mp4", "--readout", "left-right", "--rolling-shutter-ms", "1"], "--readout"),
    (["--tracks", "VIDEO.mp4", "--format", "csv", "--rolling-shutter-ms", "1"],
     "--rolling-shutter-ms"),
    (["VIDEO.mp4", "--marker-colour", "greenish"], "--marker-colour"),
    (["--tracks", "VIDEO.mp4", "--format", "csv", "--marker-colour", "red"], "--marker-colour"),
])
def test_bad_option_values_are_one_line_usage_errors(tmp_path, capsys, monkeypatch, argv,
                                                     option):
    """Each numeric option is checked for finiteness and range before any work: one line
    naming the option and the allowed range, exit code 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "VIDEO.mp4").write_bytes(b"")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and option in err[0] and "--help" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["VIDEO.mp4"]


def test_an_internal_error_is_one_line_and_debug_shows_the_traceback(monkeypatch, capsys):
    import pipeline.cli as cli

    def broken(argv):
        raise ZeroDivisionError("division by zero")
    monkeypatch.setitem(cli.VERBS, "simulate", (broken, "broken"))
    assert main(["simulate"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["analyse: internal error: ZeroDivisionError: division by zero (run again "
                   "with --debug for the traceback)"]
    with pytest.raises(ZeroDivisionError):
        main(["simulate", "--debug"])


def test_track_writes_tracks_csv(tmp_path, capsys, samples):
    out = tmp_path / "res"
    assert main(["track", str(samples / "payload.mp4"), "--out", str(out), "--fps", "1000",
                 "--frames", "0:50", "--overlay", str(tmp_path / "ov.mp4")]) == 0
    table = pd.read_csv(out / "payload" / "tracks.csv")
    assert list(table.columns) == ["frame", "t_s", "marker", "x_px", "y_px", "detected",
                                   "quality"]
    assert len(table) == 200 and table["t_s"].max() == pytest.approx(0.049)
    assert (tmp_path / "ov.mp4").exists()
    assert "wrote" in capsys.readouterr().out
    # a later range keeps the video's frame numbers and clock
    assert main(["track", str(samples / "payload.mp4"), "--out", str(out), "--fps", "1000",
                 "--frames", "10:50"]) == 0
    later = pd.read_csv(out / "payload" / "tracks.csv")
    assert later["frame"].min() == 10 and later["frame"].max() == 49
    assert later["t_s"].min() == pytest.approx(0.010)
    # the same positions, up to what differs when the markers' looks and the background are
    # measured on frame 10 instead of frame 0 (hundredths of the still-frame target, 0.05 px)
    same = table[table["frame"] >= 10].reset_index(drop=True)
    pd.testing.assert_series_equal(later["x_px"], same["x_px"], check_exact=False, atol=0.01,
                                   rtol=0.0)


def test_render_draws_the_scene_asked_for_and_track_measures_it(tmp_path, capsys):
    """``analyse render`` with bare markers on bright wide links, the foot on a ground line,
    no body parts and 120 Hz flicker: the truth records that scene, and ``analyse track``
    finds every marker on the still frames within the still-frame target (0.05 px RMS)."""
    clip = tmp_path / "bare.mkv"
    assert main(["render", str(clip), "--backing-ratio", "1", "--link-level", "0.4",
                 "--link-width", "0.6", "--ground-line", "--no-body", "--flicker", "0.1",
                 "--flicker-hz", "120", "--hold-frames", "20", "--flight-frames", "5"]) == 0
    scene = json.loads((tmp_path / "bare.truth.json").read_text())["scene"]
    assert scene["backing_ratio"] == 1.0 and scene["link_level"] == 0.4
    assert scene["link_width_ratio"] == 0.6 and scene["ground"] == "line"
    assert not scene["body_parts"] and scene["flicker_amplitude"] == 0.1
    assert scene["flicker_hz"] == 120.0
    assert main(["track", str(clip), "--out", str(tmp_path / "res")]) == 0
    tracks = pd.read_csv(tmp_path / "res" / "bare" / "tracks.csv")
    truth = pd.read_csv(tmp_path / "bare.truth.csv")
    still = tracks[tracks["frame"] < 20]
    err = [math.hypot(r.x_px - truth.at[r.frame, f"{r.marker}_x_px"],
                      r.y_px - truth.at[r.frame, f"{r.marker}_y_px"])
           for r in still.itertuples()]
    assert len(err) == 80 and math.sqrt(sum(e * e for e in err) / len(err)) <= 0.05


def test_track_warns_about_a_playback_rate(tmp_path, capsys, samples):
    assert main(["track", str(samples / "payload.mp4"), "--out", str(tmp_path),
                 "--frames", "0:5"]) == 0
    err = capsys.readouterr().err
    assert "30 fps" in err and "--fps" in err


@pytest.mark.parametrize("content", [b"", b"not a video at all", None])
def test_track_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, samples, content):
    bad = tmp_path / "clip.mp4"
    if content is None:  # truncated
        content = (samples / "demonstrator.mp4").read_bytes()[:200_000]
    bad.write_bytes(content)
    out = tmp_path / "res"
    assert main(["track", str(bad), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(bad) in err
    assert not (out / "clip" / "tracks.csv").exists()


def test_values_no_robot_or_camera_has_are_one_line_errors(tmp_path, capsys):
    """A spring of 1e300 N m/rad (the model's integration fails) and an exposure longer than
    the frame interval: one line naming the spec or the options, exit 1, nothing written."""
    spec = tmp_path / "stiff.toml"
    spec.write_text(default_robot_path().read_text().replace(
        "stiffness_per_knee_Nm_per_rad = 0.7", "stiffness_per_knee_Nm_per_rad = 1e300"))
    assert main(["simulate", "--robot", str(spec), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(spec) in err[0] and "cannot be integrated" in err[0]
    assert main(["render", str(tmp_path / "r.mp4"), "--exposure-ms", "5"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--exposure-ms 5" in err[0] and "frame interval" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stiff.toml"]


def test_an_error_gets_its_file_once_at_the_boundary():
    """A stage raises with what went wrong; the boundary that knows the input names it, and
    an outer boundary leaves a named error as it is."""
    from pipeline.errors import MeasurementError, located

    with pytest.raises(MeasurementError) as info:
        with located("trials/t1"), located("video clip.mp4"):
            raise MeasurementError("the robot never moves")
    assert str(info.value) == "video clip.mp4: the robot never moves"
    assert info.value.where == "video clip.mp4"


@pytest.mark.parametrize("value, sd, shown", [
    (4.975930, 0.00007, "4.975930 ± 0.000070"),     # the sd to two significant figures
    (111.08212, 0.036, "111.082 ± 0.036"),
    (177.53, 3.4, "177.5 ± 3.4"),
    (5.0, 0.0996, "5.00 ± 0.10"),                    # 0.0996 rounds to 0.10, not 0.100
    (2.0, 9.96, "2 ± 10"),
    (331.4, 1205.3, "331 ± 1205"),
    (3.51, 0.0, "3.510 ± 0"),                         # identical trials: digits, no spread
    (0.5, 3.2e-9, "0.5000000000 ± 0.0000000032"),
    (0.51, None, "0.510"),
    (float("nan"), 0.1, "—"),
])
def test_values_are_rounded_by_their_sd(value, sd, shown):
    from pipeline.report import plus_minus, sd_text

    assert plus_minus(value, sd, 3) == shown
    if sd and value == value:
        assert sd_text(sd) == shown.split(" ± ")[1]


def test_preview_draws_the_search_without_tracking(tmp_path, capsys, samples):
    """``track --preview``: the first frame's search drawn into DIR/<stem>.first_frame.png
    (the robot found, its positions printed; or the candidates of a failed search in --roi,
    exit 1), and no tracks.csv."""
    import cv2

    out = tmp_path / "res"
    assert main(["track", str(samples / "demonstrator.mp4"), "--preview", "--out", str(out),
                 "--roi", "50,150,350,470"]) == 0
    said = capsys.readouterr().out
    picture = out / "demonstrator.first_frame.png"
    assert f"wrote {picture}" in said and "B 199.5,410.0" in said
    image = cv2.imread(str(picture))
    assert image.shape == (480, 400, 3)
    assert (image[150, 50:350] > 250).all()               # the --roi's white edge
    assert not (out / "demonstrator").exists()            # nothing tracked
    assert main(["track", str(samples / "demonstrator.mp4"), "--preview", "--out", str(out),
                 "--roi", "0,0,100,100"]) == 1
    err = capsys.readouterr().err
    assert "search region (0, 0, 100, 100)" in err and str(picture) in err
    assert main(["track", str(samples / "demonstrator.mp4"), "--points-frame", "40"]) == 2
    assert "give --points too" in capsys.readouterr().err
    for extra, said in ((["--overlay", str(tmp_path / "o.mp4")], "leave out --overlay"),
                        (["--points", "B=1,2 A=3,4 D=5,6 F=7,8", "--points-frame", "9"],
                         "use --frames N: to preview frame N")):
        assert main(["track", str(samples / "demonstrator.mp4"), "--preview", *extra]) == 2
        assert said in capsys.readouterr().err
    assert main([str(samples / "demonstrator.mp4"), "--overlay-fps", "25"]) == 2
    assert "give --overlay too" in capsys.readouterr().err


@pytest.mark.slow
def test_tracks_corrected_by_hand_are_analysed_from_tracks_csv(tmp_path, capsys, samples):
    """The guide's route for correcting frames: track, blank a marker's rows in tracks.csv,
    analyse the file with --tracks --format csv: the take-off as from the video."""
    out = tmp_path / "res"
    assert main(["track", str(samples / "demonstrator.mp4"), "--out", str(out)]) == 0
    table = pd.read_csv(out / "demonstrator" / "tracks.csv")
    wrong = (table["marker"] == "A") & table["frame"].between(30, 32)
    table.loc[wrong, ["x_px", "y_px"]] = float("nan")
    table.to_csv(tmp_path / "corrected.csv", index=False)
    assert main([str(samples / "demonstrator.mp4"), "--out", str(tmp_path / "video")]) == 0
    assert main(["--tracks", str(tmp_path / "corrected.csv"), "--format", "csv", "--out",
                 str(tmp_path / "fixed"), "--exposure-ms", "1"]) == 0
    video = json.loads((tmp_path / "video" / "demonstrator" / "summary.json").read_text())
    fixed = json.loads((tmp_path / "fixed" / "corrected" / "summary.json").read_text())
    gaps = [(g["first"], g["last"]) for g in fixed["tracking"]["gaps"] if g["marker"] == "A"]
    assert (30, 32) in gaps and (30, 32) not in [
        (g["first"], g["last"]) for g in video["tracking"]["gaps"] if g["marker"] == "A"]
    a, b = video["takeoff"], fixed["takeoff"]
    assert abs(a["knee_angle_deg"] - b["knee_angle_deg"]) <= 2 * a["knee_angle_sd_deg"]
    assert abs(a["com_vertical_velocity_mps"] - b["com_vertical_velocity_mps"]) <= \
        2 * a["com_vertical_velocity_sd_mps"]


def test_a_trials_stages_are_told_in_order_and_a_batch_says_what_is_left(tmp_path, samples):
    """The stages a trial passes reach pipeline.progress's listener in order (a trial of
    imported tracks has no tracking); a batch's lines say the time left at the pace so far."""
    from pipeline.cli.analyse import eta
    from pipeline.progress import STAGES, listening
    from pipeline.trial import Trial, TrialOptions, analyse_trial

    seen: list[str] = []
    with listening(seen.append):
        analyse_trial(Trial(samples / "demonstrator.mp4", "d"), TrialOptions(), tmp_path)
    assert seen == list(STAGES)
    seen.clear()
    with listening(seen.append):
        analyse_trial(Trial(tmp_path / "d" / "tracks.csv", "t", tracks_format="csv"),
                      TrialOptions(), tmp_path)
    assert seen == list(STAGES[1:])
    assert eta(30.0, 2, 3) == "  (about 0:45 left)"
    assert eta(100.0, 1, 1) == "  (about 1:40 left)"
    assert eta(10.0, 5, 0) == "" and eta(0.1, 0, 4) == ""        # all done; all reused


def test_empty_and_over_long_names_are_one_line_errors(tmp_path, capsys, samples, monkeypatch):
    """An empty name is a usage error (it would be the current folder); a name longer than
    the file system allows is one line naming it, wherever it is given."""
    monkeypatch.chdir(tmp_path)
    for argv in ([""], ["track", str(samples / "demonstrator.mp4"), "--out", ""],
                 ["--tracks", "", "--format", "csv"]):
        assert main(argv) == 2
        assert "an empty name" in capsys.readouterr().err
    long = "q" * 300
    for argv in ([f"{long}.mp4"], [str(samples / "demonstrator.mp4"), f"{long}.mp4"],
                 ["track", str(samples / "demonstrator.mp4"), "--out", str(tmp_path / long)]):
        assert main(argv) == 1, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "the name is too long for its file system" in err[0], err
    assert not list(tmp_path.iterdir())
