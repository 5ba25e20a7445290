"""`analyse VIDEO` end to end: the summary against the truth, the report, bad input."""

import contextlib
import dataclasses
import glob
import io
import json
import math
import os
import re
import shlex
import shutil
import subprocess
import warnings

import pandas as pd
import pytest

from pipeline.analysis import MISFIT_RESIDUAL, UNPINNED_ANGLE_SD_DEG, analyse_video
from pipeline.cli import main
from pipeline.output import LOCK_FILE, staged_dir
from pipeline.summary import TrialSummary

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
REQUIRED = {"trial", "video", "charged_knee_angle_deg", "stored_energy_J", "release_time_s",
            "takeoff", "efficiency", "efficiency_sd", "jump_height_m", "normalised_jump_height",
            "model", "fit"}


def run_sample(samples, tmp_path, name, extra=()):
    args = [str(samples / f"{name}.mp4"), "--out", str(tmp_path / "out"), *extra]
    if name == "payload":
        args += ["--robot", str(samples / "payload.robot.toml"), "--fps", "1000"]
    if name == "distorted":
        args += ["--camera", str(samples.parent / "calibration" / "distorted_camera.toml")]
    return main(args)


def sample_commands(samples):
    """The commands ``sample_videos/README.md`` lists (its indented lines), as arguments."""
    text = (samples / "README.md").read_text(encoding="utf-8")
    return [shlex.split(line) for line in text.splitlines() if line.startswith("    analyse ")]


@pytest.fixture(scope="module")
def results(samples, tmp_path_factory):
    """Each sample analysed by the command its README gives, run as written from a copy of
    the repository's root (the shell's globs expanded): no warning, results in results/."""
    tmp = tmp_path_factory.mktemp("analyse")
    for folder in ("sample_videos", "calibration"):
        (tmp / folder).symlink_to(samples.parent / folder)
    commands = sample_commands(samples)
    assert [c[1] for c in commands if c[1] not in ("calibrate", "flight")] == [
        f"sample_videos/{name}.mp4" for name in ("demonstrator", "payload", "distorted",
                                                 "hopper", "baton", "demonstrator", "jump")]
    assert [c[2] for c in commands if c[1] == "flight"] == ["sample_videos/jump_flight.mp4"]
    here = os.getcwd()
    os.chdir(tmp)
    try:
        for command in commands:
            argv = [a for arg in command[1:] for a in (sorted(glob.glob(arg)) or [arg])]
            said = io.StringIO()
            with contextlib.redirect_stderr(said):
                assert main(argv) == 0, said.getvalue()
            assert "warning" not in said.getvalue(), (command, said.getvalue())
    finally:
        os.chdir(here)
    assert (tmp / "distorted_camera.toml").is_file()
    return {**{name: tmp / "results" / name for name in ("demonstrator", "payload", "distorted",
                                                          "hopper", "baton", "jump",
                                                          "jump_flight")},
            "markers": tmp / "results" / "markers" / "demonstrator"}


def test_the_readme_points_to_the_samples_commands(samples):
    readme = (samples.parent / "README.md").read_text(encoding="utf-8")
    assert "sample_videos/README.md" in readme
    assert ["analyse", "sample_videos/demonstrator.mp4"] in sample_commands(samples)


@pytest.mark.slow
@pytest.mark.parametrize("name, clip, stroke", [
    ("hopper", "hopper", "spring_length_m"), ("baton", "baton", "rod_angle_deg"),
    ("markers", "demonstrator", None)])
def test_each_kinds_worked_example_against_its_truth(results, samples, name, clip, stroke):
    """The other kinds' worked examples of sample_videos/README.md, run as written: the
    take-off within 0.15 frame, the CoM velocity within 0.5 %, the efficiency within 0.005,
    the kind's stroke and class as the truth's."""
    s = json.loads((results[name] / "summary.json").read_text())
    truth = json.loads((samples / f"{clip}.truth.json").read_text())
    to, tt = s["takeoff"], truth["takeoff"]
    assert s["robot"]["kind"] == {"hopper": "prismatic", "baton": "baton",
                                  "markers": "markers"}[name]
    assert abs(to["frame"] - tt["frame"]) <= 0.15
    assert abs(to["com_vertical_velocity_mps"] / tt["com_vertical_velocity_mps"] - 1) <= 0.005
    assert abs(s["efficiency"] - truth["efficiency"]) <= 0.005
    if stroke is None:
        assert to["classification"] == "unclassified" and s["fit"] is None
    else:
        sd_key = stroke.replace("_m", "_sd_m") if stroke.endswith("_m") else \
            stroke.replace("_deg", "_sd_deg")
        assert abs(to[stroke] - tt[stroke]) <= 3 * to[sd_key]
        assert to["classification"] == tt["classification"]
    assert_valid_summary(s)


@pytest.mark.slow
def test_the_jumps_worked_examples_against_their_truth(results, samples):
    """The sample jump of sample_videos/README.md, run as written: the flight alone (B's apex
    within 0.5 % and 3 sd, its time within 5 ms, the gravity within 1 %) and with both
    cameras (the take-off velocity within 0.5 % and 3 sd, the shortfall from v²/2g within its
    sd of the truth, the same flight)."""
    alone = json.loads((results["jump_flight"] / "summary.json").read_text())["flight"]
    both = json.loads((results["jump"] / "summary.json").read_text())
    truth = json.loads((samples / "jump_flight.truth.json").read_text())["flight"]
    high = json.loads((samples / "jump.truth.json").read_text())
    for f in (alone, both["flight"]):
        err = f["top_apex_clearance_m"] - truth["top_apex_clearance_m"]
        assert abs(err) <= 0.005 * truth["top_apex_clearance_m"]
        assert abs(err) <= 3 * f["top_apex_clearance_sd_m"]
        assert abs(f["top_apex_time_s"] - truth["top_apex_time_s"]) <= 5e-3
        assert abs(f["gravity_mps2"] / 9.81 - 1) <= 0.01
    v, v_truth = both["takeoff"]["com_vertical_velocity_mps"], \
        high["takeoff"]["com_vertical_velocity_mps"]
    assert abs(v / v_truth - 1) <= 0.005
    assert abs(v - v_truth) <= 3 * both["takeoff"]["com_vertical_velocity_sd_mps"]
    f = both["flight"]
    short = high["jump_height_m"] - truth["com_apex_gain_m"]
    assert abs(f["apex_gain_shortfall_m"] - short) <= f["apex_gain_shortfall_sd_m"]
    assert_valid_summary(both)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["demonstrator", "payload", "distorted"])
def test_every_sample_video_against_its_truth(results, samples, name):
    s = json.loads((results[name] / "summary.json").read_text())
    truth = json.loads((samples / f"{name}.truth.json").read_text())
    assert REQUIRED <= set(s)
    assert {"path", "fps", "frames", "width", "height"} <= set(s["video"])
    assert {"time_s", "frame", "knee_angle_deg", "knee_angle_sd_deg", "com_vertical_velocity_mps",
            "com_vertical_velocity_sd_mps", "classification"} <= set(s["takeoff"])
    assert {"takeoff_knee_angle_deg", "com_vertical_velocity_mps", "efficiency",
            "energy_fractions"} <= set(s["model"])
    assert {"gpe", "ke_y_com", "epe_residual", "ke_x", "ke_y_relative",
            "ke_rot"} <= set(s["model"]["energy_fractions"])
    assert {"parameters", "rms_residual_deg"} <= set(s["fit"])
    # every fitted parameter has a finite standard error (also a damping fitted at zero)
    assert all(math.isfinite(v) for v in s["fit"]["parameters"].values()), s["fit"]
    to, tt = s["takeoff"], truth["takeoff"]
    assert abs(to["knee_angle_deg"] - tt["knee_angle_deg"]) <= 1.0
    assert abs(to["com_vertical_velocity_mps"] / tt["com_vertical_velocity_mps"] - 1) <= 0.01
    assert abs(s["efficiency"] - truth["efficiency"]) <= 0.01
    assert abs(to["frame"] - tt["frame"]) <= 1.0
    assert to["classification"] == tt["classification"]
    assert s["video"]["frames"] == truth["frames"] and s["video"]["fps"] == 1000.0
    # the nominal model is the spec from the measured charged angle: the truth's own model
    assert s["model"]["com_vertical_velocity_mps"] == pytest.approx(
        tt["com_vertical_velocity_mps"], rel=2e-3)
    # the loss budget: each value from the nominal model's to the measured, by part
    budget = s["loss_budget"]
    assert budget["nominal_charge_given"] is False and "loss_budget_reason" not in s
    for key, measured in (("efficiency", s["efficiency"]),
                          ("com_vertical_velocity_mps", to["com_vertical_velocity_mps"]),
                          ("takeoff_knee_angle_deg", to["knee_angle_deg"])):
        line = budget[key]
        parts = ("spring", "damping", "charge", "residual")
        assert {*parts, *(f"{p}_sd" for p in parts), "nominal", "measured"} == set(line)
        assert line["measured"] == measured
        assert line["nominal"] + sum(line[p] for p in parts) == pytest.approx(measured,
                                                                             abs=1e-9)
        assert all(line[f"{p}_sd"] > 0 for p in parts)
    assert budget["efficiency"]["nominal"] == pytest.approx(s["model"]["efficiency"],
                                                            rel=1e-6)
    for f in ("timeseries.csv", "tracks.csv", "report.html", "kinematics.png", "energy.png",
              "budget.png", "frames.png"):
        assert (results[name] / f).stat().st_size > 0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["demonstrator", "payload", "distorted"])
def test_a_summary_reads_back_as_it_was_written(results, name):
    """``TrialSummary.from_dict`` is ``to_dict``'s inverse: the file read back and written
    again is the same text, and every number in it is a plain float, int or bool."""
    text = (results[name] / "summary.json").read_text()
    s = TrialSummary.from_dict(json.loads(text))
    assert json.dumps(s.to_dict(), indent=2) + "\n" == text
    assert type(s.takeoff.knee_angle.value) is float and s.takeoff.knee_angle.unit == "deg"
    assert type(s.calibration.scale_change.frame) is int
    assert set(s.loss_budget.lines) == {"efficiency", "com_vertical_velocity_mps",
                                        "takeoff_knee_angle_deg"}
    assert all(type(v) in (float, int, bool, str) or v is None for v in _leaves(s))


def _leaves(obj):
    """Every value held in a summary's dataclasses, lists and mappings."""
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            yield from _leaves(getattr(obj, f.name))
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            yield from _leaves(v)
    elif isinstance(obj, dict):
        for v in obj.values():
            yield from _leaves(v)
    else:
        yield obj


def test_a_mapping_that_is_no_summary_is_a_value_error():
    with pytest.raises(ValueError, match="not a trial summary"):
        TrialSummary.from_dict({"half": True})
    with pytest.raises(ValueError, match="not a trial summary"):
        TrialSummary.from_dict([])


def test_the_overlay_is_h264_at_the_viewing_rate_with_rings_the_markers_size(samples,
                                                                              tmp_path):
    """``--overlay`` writes H.264 playing at ``--overlay-fps``, one picture per frame tracked;
    each marker's ring is drawn at its tracked position, its radius from the marker's; and
    Chromium plays the file (the MPEG-4 Part 2 it once was, it refuses)."""
    import av
    import numpy as np

    overlay = tmp_path / "ov.mp4"
    out = tmp_path / "res"
    assert main([str(samples / "demonstrator.mp4"), "--out", str(out), "--overlay",
                 str(overlay), "--overlay-fps", "25"]) == 0
    table = pd.read_csv(out / "demonstrator" / "tracks.csv")
    summary = json.loads((out / "demonstrator" / "summary.json").read_text())
    frames = summary["video"]["frames"]
    with av.open(str(overlay)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == "h264" and stream.average_rate == 25
        assert stream.codec_context.pix_fmt == "yuv420p"
        pictures = [f.to_ndarray(format="bgr24") for f in container.decode(video=0)]
        assert container.duration / 1e6 == pytest.approx(frames / 25, abs=0.05)
    assert len(pictures) == frames
    # B's ring (red) beside its marker: 1.6 marker radii from the tracked centre
    b = table[(table["marker"] == "B") & (table["frame"] == 5)].iloc[0]
    radius = summary["tracking"]["marker_diameter_px"] / 2
    ring = max(1.6 * radius, radius + 3)
    blue, green, red = pictures[5][int(round(b["y_px"])), int(round(b["x_px"] + ring))].astype(
        int)
    assert red > green + 60 and red > blue + 60, (blue, green, red)
    inside = pictures[5][int(round(b["y_px"])), int(round(b["x_px"] + ring + 4))].astype(int)
    assert np.ptp(inside) < 40                       # grey beyond the ring
    if CHROMIUM is None:
        pytest.skip("the browser's check needs Debian's chromium (installed by .ci/run)")
    page = tmp_path / "play.html"
    page.write_text(f"""<!doctype html><title>waiting</title>
<video id="v" src="{overlay.name}" muted preload="auto"></video><script>
const v = document.getElementById("v");
v.addEventListener("loadeddata", () => {{ document.title = "played " + v.duration; }});
v.addEventListener("error", () => {{ document.title = "refused " + v.error.code; }});
</script>""")
    dom = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--allow-file-access-from-files", f"--user-data-dir={tmp_path / 'profile'}",
         "--virtual-time-budget=5000", "--dump-dom", page.as_uri()], capture_output=True,
        text=True, timeout=120).stdout
    title = re.search(r"<title>([^<]*)</title>", dom).group(1)
    assert title.startswith("played "), title
    assert float(title.split()[1]) == pytest.approx(frames / 25, abs=0.05)


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (installed by .ci/run)")
def test_report_renders_with_its_images_in_chromium(results, tmp_path):
    report = results["demonstrator"] / "report.html"
    text = report.read_text()
    assert "src='data:image/png;base64," in text and "<img" in text
    assert "http://" not in text and "https://" not in text   # self-contained
    dom = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000",
         "--dump-dom", report.as_uri()], capture_output=True, text=True, timeout=120).stdout
    assert 'data-images-loaded="4"' in dom
    assert "Why it falls short of the model: the loss budget" in text
    shot = tmp_path / "report.png"
    subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                    "--disable-background-networking", "--disable-component-update",
                    "--disable-sync", f"--user-data-dir={tmp_path / 'profile2'}",
                    "--window-size=1100,2400", f"--screenshot={shot}", report.as_uri()],
                   capture_output=True, timeout=120)
    assert shot.stat().st_size > 50_000


@pytest.mark.slow
def test_result_table_and_rerun_replaces_outputs(samples, tmp_path, capsys):
    """A rerun replaces the program's own result folder; a file the user put into it makes
    the rerun an error naming the folder, and nothing is touched."""
    assert run_sample(samples, tmp_path, "demonstrator") == 0
    out = capsys.readouterr().out
    assert "take-off" in out and "CoM velocity" in out and "efficiency" in out
    assert "loss budget" in out and "residual" in out
    folder = tmp_path / "out" / "demonstrator"
    first = (folder / "summary.json").stat().st_mtime_ns
    assert run_sample(samples, tmp_path, "demonstrator") == 0
    assert (folder / "summary.json").stat().st_mtime_ns != first
    assert {p.name for p in folder.parent.iterdir()} == {"demonstrator", LOCK_FILE}
    (folder / "notes.txt").write_text("mine")
    before = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    capsys.readouterr()
    assert run_sample(samples, tmp_path, "demonstrator") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(folder) in err[0] and "nothing was changed" in err[0]
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == before
    assert {p.name for p in folder.parent.iterdir()} == {"demonstrator", LOCK_FILE}


@pytest.fixture(scope="module")
def weak_trial(demonstrator, tmp_path_factory):
    """A robot whose springs (0.05 N m/rad) cannot lift it, filmed for 0.3 s after release."""
    from pipeline.synthetic.clips import render_trial

    folder = tmp_path_factory.mktemp("weak")
    weak = demonstrator.replace(stiffness_per_knee_Nm_per_rad=0.05, name="weak robot")
    truth = render_trial(weak, folder / "weak.mp4", n_frames=330, seed=0)
    return folder, truth


@pytest.mark.slow
def test_no_takeoff_is_a_result(weak_trial, tmp_path, capsys):
    folder, truth = weak_trial
    assert not truth["took_off"]
    out = tmp_path / "out"
    assert main([str(folder / "weak.mp4"), "--robot", str(folder / "weak.robot.toml"),
                 "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "no take-off: the foot never leaves the ground" in said
    s = json.loads((out / "weak" / "summary.json").read_text())
    assert s["takeoff"] is None and s["classification"] == "no take-off"
    assert s["efficiency"] is None and s["jump_height_m"] is None
    # a spring this weak opens the knees slowly: the release is known to about a frame
    assert abs(s["release_frame"] - truth["release_frame"]) <= 2 * s["release_sd_s"] * 1000
    assert s["release_sd_s"] * 1000 < 2.0
    assert s["stored_energy_J"] == pytest.approx(truth["stored_energy_J"], rel=0.01)
    rows = pd.read_csv(folder / "weak.truth.csv")
    assert s["no_takeoff"]["max_knee_angle_deg"] == pytest.approx(
        rows["knee_angle_deg"].max(), abs=0.5)
    assert s["no_takeoff"]["nominal_model"].startswith("does not take off")
    assert "no take-off" in (out / "weak" / "report.html").read_text()
    assert s["loss_budget"] is None and s["loss_budget_reason"] == "the robot does not take off"
    text = (out / "weak" / "summary.json").read_text()
    typed = TrialSummary.from_dict(json.loads(text))
    assert json.dumps(typed.to_dict(), indent=2) + "\n" == text
    assert typed.takeoff is None and typed.no_takeoff.max_knee_angle.unit == "deg"
    assert typed.model.no_takeoff_reason is not None
    assert_valid_summary(s)


def assert_valid_summary(summary: dict) -> None:
    """``summary`` is valid against the schema the package ships."""
    import jsonschema

    from pipeline.schema import shipped_schema

    jsonschema.Draft202012Validator(shipped_schema()).validate(summary)


def test_the_shipped_schema_is_the_typed_results_and_refuses_what_they_are_not():
    """pipeline/data/summary.schema.json is what the typed results make (regenerate with
    python -m pipeline.schema); it is a valid JSON Schema that holds a summary to its keys and
    types."""
    import jsonschema

    from pipeline.schema import shipped_schema, summary_schema

    assert shipped_schema() == summary_schema()
    jsonschema.Draft202012Validator.check_schema(shipped_schema())
    validator = jsonschema.Draft202012Validator(shipped_schema())
    required = shipped_schema()["required"]
    assert {"trial", "takeoff", "efficiency", "efficiency_sd", "jump_height_m", "model",
            "fit", "stored_energy_J", "release_time_s"} <= set(required)
    takeoff = shipped_schema()["properties"]["takeoff"]["anyOf"][0]
    assert {"time_s", "frame", "com_vertical_velocity_mps", "com_vertical_velocity_sd_mps",
            "classification"} <= set(takeoff["required"])
    assert not validator.is_valid({"trial": "t1"})
    # each kind's own keys are required of its summaries: the rhombus's knee angles
    rules = {r["if"]["properties"]["robot"]["properties"]["kind"]["const"]: r["then"]
             for r in shipped_schema()["allOf"]}
    assert {"charged_knee_angle_deg", "charged_knee_angle_sd_deg"} <= \
        set(rules["rhomboid"]["required"])
    assert {"knee_angle_deg", "knee_angle_sd_deg"} <= set(
        rules["rhomboid"]["properties"]["takeoff"]["anyOf"][1]["required"])
    assert {"charged_spring_length_m"} <= set(rules["prismatic"]["required"])
    assert {"spring_length_m", "spring_length_sd_m"} <= set(
        rules["prismatic"]["properties"]["takeoff"]["anyOf"][1]["required"])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["demonstrator", "payload", "distorted"])
def test_every_summary_written_is_valid_against_the_schema(results, name):
    summary = json.loads((results[name] / "summary.json").read_text())
    assert_valid_summary(summary)
    import jsonschema

    for broken in ({**summary, "takeoff": {**summary["takeoff"], "knee_angle_deg": "111"}},
                   {k: v for k, v in summary.items() if k != "efficiency_sd"},
                   {**summary, "extra_key": 1}):
        with pytest.raises(jsonschema.ValidationError):
            assert_valid_summary(broken)


@pytest.mark.slow
def test_no_takeoff_with_a_spec_that_would_jump_warns(weak_trial, tmp_path, capsys):
    folder, _ = weak_trial
    assert main([str(folder / "weak.mp4"), "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "never leaves the ground" in err and "does the default robot spec" in err
    assert f"{folder / 'weak.robot.toml'} lies beside the clip" in err


def test_a_clip_that_ends_before_the_takeoff_is_an_error(samples, tmp_path, capsys):
    """Cut 45 frames after the release, 30 frames before the take-off that is coming."""
    out = tmp_path / "out"
    assert main([str(samples / "demonstrator.mp4"), "--frames", "0:65", "--out",
                 str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ends" in err[0] and "before the take-off" in err[0]
    assert not (out / "demonstrator").exists()


@pytest.mark.parametrize("content, message", [
    (b"", "the file is empty"), (b"plain text, not a video", "cannot be opened"),
    (None, "cannot be opened")])
def test_bad_videos_keep_earlier_results(samples, tmp_path, capsys, content, message):
    bad = tmp_path / "demonstrator.mp4"
    bad.write_bytes(content if content is not None else
                    (samples / "demonstrator.mp4").read_bytes()[:300_000])
    out = tmp_path / "out" / "demonstrator"
    with staged_dir(out) as earlier:                      # an earlier result of the program
        (earlier / "summary.json").write_text('{"earlier": true}')
    assert main([str(bad), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and message in err[0]
    assert json.loads((out / "summary.json").read_text()) == {"earlier": True}


def test_a_video_without_markers(tmp_path, capsys):
    import cv2
    import numpy as np

    path = tmp_path / "blank.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 1000.0, (320, 240), False)
    rng = np.random.default_rng(0)
    for _ in range(20):
        w.write(np.clip(100 + rng.normal(0, 2, (240, 320)), 0, 255).astype(np.uint8))
    w.release()
    assert main([str(path), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert "blank.avi" in err and "no four markers" in err
    assert not (tmp_path / "out" / "blank").exists()


def test_bad_spec_and_camera_files(samples, tmp_path, capsys):
    spec = tmp_path / "r.toml"
    spec.write_text("name = 'x'\nsegment_length_m = -1\n")
    assert main([str(samples / "demonstrator.mp4"), "--robot", str(spec)]) == 1
    assert str(spec) in capsys.readouterr().err
    cam = tmp_path / "c.toml"
    cam.write_text("image_width_px = 640\nimage_height_px = 480\n"
                   "camera_matrix = [[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]]\n")
    assert main([str(samples / "demonstrator.mp4"), "--camera", str(cam),
                 "--out", str(tmp_path / "o")]) == 1
    assert "made for 640x480 images" in capsys.readouterr().err


@pytest.mark.slow
def test_a_spec_that_does_not_fit_the_robot_is_said_so(samples, results, tmp_path, capsys):
    """The payload clip with the plain demonstrator's spec (the robot is 200 g heavier), and
    the demonstrator clip with the payload's spec: the result's quality says "spec does not
    fit" with the numbers, in the terminal table, summary.json and the report; the samples
    with their own specs fit. The warning names the spec used, and the spec beside the clip
    with the option that gives it."""
    beside = f"{samples / 'payload.robot.toml'} lies beside the clip: analyse it with --robot"
    for clip, spec, says, used, hint in (
            ("payload", [], r"the fit cannot pin the spring \(stiffness [0-9.]+ ± [0-9.]+ "
                            r"N m/rad, natural angle [0-9.]+ ± [0-9.]+°; its residual "
                            r"[0-9.]+ times the knee angle's noise\)",
             "the default robot spec (the shipped demonstrator's) does not fit", beside),
            ("demonstrator", ["--robot", str(samples / "payload.robot.toml")],
             r"the efficiency 1\.0[0-9]+ ± 0\.0[0-9]+ is above 1",
             f"the robot spec {samples / 'payload.robot.toml'} does not fit",
             f"{samples / 'demonstrator.robot.toml'} lies beside the clip")):
        out = tmp_path / clip
        assert main([str(samples / f"{clip}.mp4"), "--fps", "1000", "--out", str(out),
                     *spec]) == 0
        captured = capsys.readouterr()
        assert "below the robot spec's model" in captured.err or \
            "above the robot spec's model" in captured.err
        warned = next(ln for ln in captured.err.splitlines() if "does not fit this" in ln)
        assert used in warned and hint in warned, warned
        line = next(ln for ln in captured.out.splitlines() if ln.strip().startswith("quality"))
        assert "spec does not fit" in line and re.search(says, line), line
        summary = json.loads((out / clip / "summary.json").read_text())
        assert summary["quality"]["spec"].startswith("spec does not fit")
        assert re.search(says, summary["quality"]["spec"])
        assert "spec does not fit" in (out / clip / "report.html").read_text()
        if clip == "payload":             # the same fit from a push of 12 frames (240 fps):
            import dataclasses            # no verdict on the spec, its sds say it all

            from pipeline.analysis import spec_verdict
            from pipeline.robot import load_robot
            from pipeline.summary import TrialSummary

            s = TrialSummary.from_dict(summary)
            fast = dataclasses.replace(s, video=dataclasses.replace(
                s.video, fps=12 / s.takeoff.acceleration_time_s))
            assert any("cannot pin" in v for v in spec_verdict(s, load_robot()))
            assert not any("cannot pin" in v for v in spec_verdict(fast, load_robot()))
            assert float(re.search(r"its residual ([0-9.]+) times", summary["quality"][
                "spec"]).group(1)) > MISFIT_RESIDUAL
    for name, folder in results.items():        # (a marker set is measured without one;
        if name == "jump_flight":               # a flight clip alone is no take-off)
            continue
        verdict = json.loads((folder / "summary.json").read_text())["quality"]["spec"]
        assert verdict == "fits" if name != "markers" else verdict.startswith("model-free")


@pytest.mark.slow
def test_a_wrong_frame_rate_is_an_error_or_a_warning(samples, tmp_path, capsys):
    """Time scaled by k scales the flight's acceleration by 1/k²: at half the true rate it is
    −g/4, an error that writes nothing; 10 % off it is −0.81 g, a warning."""
    assert main([str(samples / "demonstrator.mp4"), "--fps", "500", "--out",
                 str(tmp_path / "half")]) == 1
    err = capsys.readouterr().err
    said = re.search(r"demonstrator.mp4: after the take-off the centre of mass accelerates at "
                     r"(-[0-9.]+)", err)
    assert said and float(said.group(1)) == pytest.approx(-9.81 / 4, rel=0.05)
    assert "not −9.81 (free fall)" in err and "frame rate" in err
    assert not (tmp_path / "half").exists() or not any((tmp_path / "half").rglob("*.json"))
    assert main([str(samples / "demonstrator.mp4"), "--fps", "900", "--out",
                 str(tmp_path / "off")]) == 0
    err = capsys.readouterr().err
    said = re.search(r"warning: .*accelerates at (-[0-9.]+) ± [0-9.]+ m/s², ([0-9.]+) % off free "
                     r"fall", err)
    assert said and float(said.group(1)) == pytest.approx(-9.81 * 0.81, rel=0.02)
    assert float(said.group(2)) == pytest.approx(19, abs=2)
    assert main([str(samples / "demonstrator.mp4"), "--out", str(tmp_path / "right")]) == 0
    assert "free fall" not in capsys.readouterr().err


@pytest.mark.slow
def test_a_frame_range_keeps_the_videos_clock(results, samples, tmp_path):
    """With --frames 5:, every output counts frames and times from the video's first frame."""
    full = json.loads((results["demonstrator"] / "summary.json").read_text())
    assert main([str(samples / "demonstrator.mp4"), "--frames", "5:", "--out",
                 str(tmp_path)]) == 0
    part = json.loads((tmp_path / "demonstrator" / "summary.json").read_text())
    assert part["video"]["first_frame_analysed"] == 5
    assert part["takeoff"]["frame"] == pytest.approx(full["takeoff"]["frame"], abs=0.2)
    assert part["release_time_s"] == pytest.approx(full["release_time_s"], abs=5e-4)
    for name in ("tracks.csv", "timeseries.csv"):
        table = pd.read_csv(tmp_path / "demonstrator" / name)
        assert table["frame"].iloc[0] == 5 and table["t_s"].iloc[0] == pytest.approx(0.005)
        assert table["frame"].iloc[-1] == full["video"]["frames"] - 1


@pytest.mark.slow
def test_dropped_frames_of_an_image_sequence_are_gaps_on_the_right_clock(demonstrator, tmp_path,
                                                                          capsys):
    """A camera that dropped frames saves the rest under their frame numbers: without
    --allow-gaps that is an error naming the first missing frame; with it the missing frames
    are gaps in every track and the take-off values meet the accuracy targets against the
    truth (frame 0.15, knee angle 0.6°, velocity 0.5 %, efficiency 0.005)."""
    from pipeline.synthetic.clips import render_trial

    truth = render_trial(demonstrator, tmp_path / "seq", seed=3)
    release, takeoff = truth["release_frame"], truth["takeoff"]["frame"]
    dropped = [int((release + takeoff) / 2), int(takeoff) + 5]    # in the push, in flight
    for k in dropped:
        (tmp_path / "seq" / f"frame_{k:06d}.png").unlink()
    args = [str(tmp_path / "seq"), "--fps", "1000", "--out", str(tmp_path / "out")]
    assert main(args) == 1
    assert f"frame {dropped[0]} missing" in capsys.readouterr().err
    assert not (tmp_path / "out" / "seq").exists()
    assert main(args + ["--allow-gaps"]) == 0
    s = json.loads((tmp_path / "out" / "seq" / "summary.json").read_text())
    assert s["video"]["missing_frames"] == dropped
    tracks = pd.read_csv(tmp_path / "out" / "seq" / "tracks.csv")
    gone = tracks[tracks["frame"].isin(dropped)]
    assert len(gone) == 8 and gone["x_px"].isna().all() and not gone["detected"].any()
    assert tracks["frame"].max() == truth["frames"] - 1
    to, tt = s["takeoff"], truth["takeoff"]
    assert abs(to["frame"] - tt["frame"]) <= 0.15
    assert abs(to["knee_angle_deg"] - tt["knee_angle_deg"]) <= 0.6
    assert abs(to["com_vertical_velocity_mps"] / tt["com_vertical_velocity_mps"] - 1) <= 0.005
    assert abs(s["efficiency"] - truth["efficiency"]) <= 0.005


@pytest.fixture(scope="module")
def dim_marker(demonstrator, tmp_path_factory):
    """A trial whose marker B shows a quarter of the others' contrast in every frame (a worn
    or shaded marker): the automatic search, which wants four similar markers, finds no
    robot. Returns the folder of frames, its truth and the truth's rows."""
    import cv2
    import numpy as np

    from pipeline.synthetic.clips import render_trial

    tmp = tmp_path_factory.mktemp("dim")
    truth = render_trial(demonstrator, tmp / "dim", seed=4)
    rows = pd.read_csv(tmp / "dim.truth.csv")
    r = 12 / 2 + 1.5                       # the marker and its edge's blur
    for _, row in rows.iterrows():
        path = tmp / "dim" / f"frame_{int(row['frame']):06d}.png"
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE).astype(np.float32)
        yy, xx = np.mgrid[:img.shape[0], :img.shape[1]]
        d = np.hypot(xx - row["B_x_px"], yy - row["B_y_px"])
        ring = np.median(img[(d > r + 1) & (d < r + 3)])
        img -= np.clip(r + 0.5 - d, 0, 1) * 0.75 * (img - ring)
        cv2.imwrite(str(path), np.clip(np.rint(img), 0, 255).astype(np.uint8))
    return tmp / "dim", truth, rows


@pytest.mark.slow
def test_a_failed_search_writes_a_picture_and_points_get_in(dim_marker, tmp_path, capsys):
    """When the search fails the error says how to give the markers by hand and writes
    <trial>.first_frame.png with the candidate blobs numbered (pixel for pixel); the
    positions read off it to a couple of pixels (--points) then give the take-off within the
    accuracy targets against the truth."""
    import cv2

    folder, truth, rows = dim_marker
    out = tmp_path / "out"
    args = [str(folder), "--fps", "1000", "--out", str(out)]
    assert main(args) == 1
    err = capsys.readouterr().err
    picture = out / "dim.first_frame.png"
    assert f"numbered in {picture}" in err and "--points" in err and "--roi" in err
    assert err.count("\n") == 1 and not (out / "dim").exists()
    img = cv2.imread(str(picture))
    assert img.shape[:2] == (truth["height"], truth["width"])
    first = rows.iloc[0]
    read_off = " ".join(f"{j}={first[f'{j}_x_px'] + 1.7:.0f},{first[f'{j}_y_px'] - 1.2:.0f}"
                        for j in "BADF")
    assert main(args + ["--points", read_off]) == 0
    s = json.loads((out / "dim" / "summary.json").read_text())
    to, tt = s["takeoff"], truth["takeoff"]
    assert abs(to["frame"] - tt["frame"]) <= 0.15
    assert abs(to["knee_angle_deg"] - tt["knee_angle_deg"]) <= 0.6
    assert abs(to["com_vertical_velocity_mps"] / tt["com_vertical_velocity_mps"] - 1) <= 0.005
    assert abs(s["efficiency"] - truth["efficiency"]) <= 0.005


def test_points_that_are_not_the_robot_are_errors(dim_marker, tmp_path, capsys):
    folder, truth, rows = dim_marker
    first = rows.iloc[0]
    at = {j: (first[f"{j}_x_px"], first[f"{j}_y_px"]) for j in "BADF"}

    def run(points):
        code = main([str(folder), "--fps", "1000", "--out", str(tmp_path),
                     "--points", " ".join(f"{j}={x:.0f},{y:.0f}" for j, (x, y) in points)])
        return code, capsys.readouterr().err

    swapped = [("B", at["B"]), ("A", at["F"]), ("D", at["D"]), ("F", at["A"])]
    code, err = run(swapped)
    assert code == 1 and "do not form the robot's linkage" in err
    off = [("B", at["B"]), ("A", at["A"]), ("D", at["D"]), ("F", (at["F"][0], 20.0))]
    code, err = run(off)
    assert code == 1 and "no round or quadrant marker found within" in err and "F=" in err
    outside = [("B", at["B"]), ("A", (-5.0, 3.0)), ("D", at["D"]), ("F", at["F"])]
    code, err = run(outside)
    assert code == 1 and "A=-5,3 lies outside the 640x480 image" in err
    for bad, message in (("B=1,2 A=3,4 D=5,6 F=7", "expected NAME=x,y"),
                         ("B=1,2 B=3,4 D=5,6 F=7,8", "B is given twice")):
        assert main([str(folder), "--points", bad]) == 2
        assert message in capsys.readouterr().err
    # the markers the robot has: the demonstrator's four
    assert main([str(folder), "--points", "B=1,2 A=3,4 D=5,6", "--out", str(tmp_path)]) == 1
    assert "--points names A, B, D, but robot spec" in capsys.readouterr().err
    assert not list(tmp_path.glob("*/summary.json"))


@pytest.mark.slow        # a batch of two starts a process pool
def test_a_batch_writes_the_pictures_of_failed_searches(dim_marker, tmp_path, capsys):
    folder, _, _ = dim_marker
    for name in ("one", "two"):
        shutil.copytree(folder, tmp_path / "in" / name)
    max(tmp_path.glob("in/two/*.png")).unlink()       # two trials, not one clip twice
    out = tmp_path / "out"
    assert main([str(tmp_path / "in" / "one"), str(tmp_path / "in" / "two"), "--fps", "1000",
                 "--out", str(out)]) == 1
    printed = capsys.readouterr().out
    for name in ("one", "two"):
        assert (out / f"{name}.first_frame.png").is_file()
        assert f"numbered in {out / f'{name}.first_frame.png'}" in printed
    assert main([str(tmp_path / "in" / "one"), str(tmp_path / "in" / "two"), "--points",
                 "B=1,2 A=3,4 D=5,6 F=7,8"]) == 2
    assert "use it with a single video" in capsys.readouterr().err


@pytest.mark.slow
def test_a_12_bit_trial_from_tiffs_and_from_its_lossless_video(demonstrator, tmp_path):
    """A 12-bit trial (uint16 frames, never rounded to 8 bits) from a 16-bit TIFF sequence
    and from the same frames in FFV1: the take-off values agree within their sds and meet
    the accuracy targets against the truth; the noise is reported in the file's own grey
    levels (σ = 2 of 255 is 32 of 4095)."""
    from pipeline.synthetic.clips import render_trial
    from pipeline.synthetic.raster import Sensor

    sensor = Sensor(bit_depth=12, exposure_s=1e-3)
    summaries = {}
    for target in ("trial", "trial.mkv"):
        truth = render_trial(demonstrator, tmp_path / target, sensor=sensor, seed=5)
        out = tmp_path / f"out-{target}"
        assert main([str(tmp_path / target), "--fps", "1000", "--out", str(out)]) == 0
        summaries[target] = json.loads((out / "trial" / "summary.json").read_text())
    tiff, video = summaries["trial"], summaries["trial.mkv"]
    for s in (tiff, video):
        assert s["video"]["bit_depth"] == 12
        assert s["tracking"]["noise_sigma"] == pytest.approx(2 * 4095 / 255, rel=0.15)
        to, tt = s["takeoff"], truth["takeoff"]
        assert abs(to["frame"] - tt["frame"]) <= 0.15
        assert abs(to["knee_angle_deg"] - tt["knee_angle_deg"]) <= 0.6
        assert abs(to["com_vertical_velocity_mps"] / tt["com_vertical_velocity_mps"] - 1) <= 0.005
        assert abs(s["efficiency"] - truth["efficiency"]) <= 0.005
    for key, sd in (("frame", None), ("knee_angle_deg", "knee_angle_sd_deg"),
                    ("com_vertical_velocity_mps", "com_vertical_velocity_sd_mps")):
        spread = tiff["takeoff"]["time_sd_s"] * 1000 if sd is None else tiff["takeoff"][sd]
        assert abs(tiff["takeoff"][key] - video["takeoff"][key]) <= spread
    assert abs(tiff["efficiency"] - video["efficiency"]) <= tiff["efficiency_sd"]


@pytest.mark.slow
@pytest.mark.parametrize("change, says", [
    ({"scale_m_per_px": 1.03 / 450.0},
     r"at the scale of camera file .*cam.toml the links measure 0\.15[0-9]+ m, 3\.[0-9] ± "
     r"0\.[0-9] % longer than robot spec .*distorted.robot.toml's 0\.15 m"),
    ({"scale_m_per_px": 1.0 / 450.0, "segment_length_m": 0.1545},
     r"the links measure 0\.15[0-9]+ m, 2\.[0-9] ± 0\.[0-9] % shorter than robot spec "
     r".*spec.toml's 0\.1545 m"),
    ({"roll_deg": 8.0}, r"in flight the centre of mass falls [4-6]\.[0-9]+ ± [0-9.]+° .* of the "
                        r"vertical used \(a roll of 8\.00° from camera file .*cam.toml\)"),
])
def test_the_scale_and_the_vertical_are_cross_checked(samples, tmp_path, capsys, change, says):
    """A camera file whose scale is 3 % off, a spec whose link is 3 % off a right camera file's
    scale, a camera file rolled 5° from the clip's: a warning naming both files, in the terminal
    and in summary.json's warnings (the distorted sample: 450 px/m, rolled 3°)."""
    camera = (samples.parent / "calibration" / "distorted_camera.toml").read_text()
    camera += "".join(f"{k} = {v!r}\n" for k, v in change.items() if k != "segment_length_m")
    (tmp_path / "cam.toml").write_text(camera)
    spec = (samples / "distorted.robot.toml").read_text()
    if "segment_length_m" in change:
        spec = re.sub(r"segment_length_m = [0-9.]+", f"segment_length_m = "
                      f"{change['segment_length_m']}", spec)
    (tmp_path / "spec.toml").write_text(spec)
    robot = tmp_path / "spec.toml" if "segment_length_m" in change else \
        samples / "distorted.robot.toml"
    assert main([str(samples / "distorted.mp4"), "--camera", str(tmp_path / "cam.toml"),
                 "--robot", str(robot), "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert re.search(says, err), err
    summary = json.loads((tmp_path / "out" / "distorted" / "summary.json").read_text())
    assert any(re.search(says, w) for w in summary["warnings"]), summary["warnings"]


@pytest.mark.slow
def test_a_right_camera_file_draws_no_cross_check_warning(samples, tmp_path, capsys):
    camera = (samples.parent / "calibration" / "distorted_camera.toml").read_text()
    (tmp_path / "cam.toml").write_text(camera + "scale_m_per_px = 0.0022222222\nroll_deg = 3.0\n")
    assert main([str(samples / "distorted.mp4"), "--camera", str(tmp_path / "cam.toml"),
                 "--robot", str(samples / "distorted.robot.toml"), "--out",
                 str(tmp_path / "out")]) == 0
    assert "warning" not in capsys.readouterr().err
    assert json.loads((tmp_path / "out" / "distorted" / "summary.json").read_text())[
        "warnings"] == []


def test_the_strip_shows_each_frame_around_the_takeoff_from_the_crops_kept(samples):
    """frames.png: a row from the release into the flight and a row of each frame from two
    before the take-off to two after, the frame nearest the take-off in the middle; the crops
    kept while tracking hold those very frames (no second pass over the video)."""
    import numpy as np

    import pipeline
    from pipeline.report.trial import (frames_strip, read_frames, strip_frames,
                                       strip_from_crops)

    result = pipeline.analyse_video(samples / "demonstrator.mp4")
    at = round(result.summary.takeoff.frame)
    chosen = strip_frames(result)
    assert chosen.takeoff == tuple(range(at - 2, at + 3))
    assert chosen.wide[0] < result.kinematics.release_time.value * 1000 < chosen.wide[1]
    assert chosen.wide[-1] > at + 20
    kept = strip_from_crops(result)
    assert kept is not None and kept[0].takeoff == chosen.takeoff
    frames = kept[1]
    whole = read_frames(result.video, kept[0].all, fps=1000.0, backend="auto")
    x0, y0 = result.crops.origin
    for i, crop in frames.items():
        h, w = crop.shape[:2]
        np.testing.assert_array_equal(crop, whole[i][y0:y0 + h, x0:x0 + w])
    strip = frames_strip(result, frames, kept[0], result.crops.origin)
    assert strip.shape[0] > 2 * 260 and strip.shape[2] == 3


@pytest.mark.slow
def test_a_fit_the_knee_angle_s_noise_leaves_unpinned_is_no_verdict(tmp_path):
    """A hue-only colour scene of the matrix (seed 4's s17: MPEG-4 part 2, 16 px stickers), its
    robot true to its spec: the fit follows the knee angle to within a few times its noise
    (its RMS residual 1–5 times the knee-angle smoother's measurement sd), so the spec fits and
    nothing warns of it; and had the noise left the spring unpinned (the natural angle's sd
    widened past 45°, as it came out where the chroma pulled the markers' edges further), that
    is still no verdict on the spec, while a residual above 5 times the noise is."""
    import dataclasses

    from pipeline.analysis import _residual_over_noise, spec_verdict
    from pipeline.synthetic.scenes import scene_matrix

    case = scene_matrix(seed=4)[17]
    assert case.kind == "colour, hue only"
    path, _ = case.render(tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = analyse_video(path, spec=case.spec, fps=case.sensor.fps, decode_threads=1)
    s = result.summary
    ratio = _residual_over_noise(s)
    assert 1.0 < ratio <= MISFIT_RESIDUAL
    assert s.quality.spec == "fits"
    assert not [w for w in caught if "does not fit" in str(w.message)]

    def refitted(**fit):
        return dataclasses.replace(s, fit=dataclasses.replace(s.fit, **fit))

    p = s.fit.parameters
    wide = dataclasses.replace(p, natural_angle=dataclasses.replace(
        p.natural_angle, sd=UNPINNED_ANGLE_SD_DEG + 1.0))
    assert not any("cannot pin" in v for v in spec_verdict(refitted(parameters=wide), case.spec))
    worse = s.fit.rms_residual_deg * 1.01 * MISFIT_RESIDUAL / ratio
    assert any("cannot pin" in v for v in spec_verdict(
        refitted(parameters=wide, rms_residual_deg=worse), case.spec))
