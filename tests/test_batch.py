"""Batches: manifests, group statistics, the batch report, failures, resume, Dask."""

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.manifest import ManifestError, load_manifest
from pipeline.output import OWNER_FILE, staged_dir
from pipeline.synthetic.clips import render_trial
from pipeline.synthetic.raster import Sensor, default_camera
from pipeline.synthetic.samples import payload_robot

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
GROUPS = {"baseline": ["t1", "t2", "t3"], "payload 150 g body": ["p1", "p2", "p3"]}
METRICS = {"takeoff.knee_angle_deg": ("takeoff", "knee_angle_deg"),
           "takeoff.com_vertical_velocity_mps": ("takeoff", "com_vertical_velocity_mps"),
           "efficiency": ("efficiency",), "jump_height_m": ("jump_height_m",)}


@pytest.fixture(scope="module")
def clips(tmp_path_factory, demonstrator):
    """Six small rendered trials: three of the demonstrator and three with a payload, at
    slightly different charged angles, and a manifest of them."""
    folder = tmp_path_factory.mktemp("clips")
    cam = default_camera(320, 400, scale_px_per_m=360.0, focal_px=640.0)
    heavy = payload_robot()
    (folder / "payload.toml").write_text(heavy.to_toml())
    entries = []
    for k, (name, angle) in enumerate(zip(GROUPS["baseline"] + GROUPS["payload 150 g body"],
                                          (24.0, 25.0, 26.0, 24.5, 25.0, 25.5))):
        spec = demonstrator if name.startswith("t") else heavy
        render_trial(spec, folder / f"{name}.mp4", camera=cam, sensor=Sensor(exposure_s=1e-3),
                     charged_angle_rad=math.radians(angle), flight_frames=30, seed=k,
                     codec="mp4v")
        group = "baseline" if name.startswith("t") else "payload 150 g body"
        robot = "" if name.startswith("t") else 'robot = "payload.toml"\n'
        entries.append(f'[[trial]]\nvideo = "{name}.mp4"\nlabel = "{group}"\n{robot}')
    (folder / "trials.toml").write_text("[defaults]\nfps = 1000\n\n" + "\n".join(entries))
    return folder


@pytest.fixture(scope="module")
def batch(clips, tmp_path_factory):
    out = tmp_path_factory.mktemp("batch")
    assert main(["--manifest", str(clips / "trials.toml"), "--out", str(out),
                 "--jobs", "2"]) == 0
    return out


def _get(summary, path):
    for key in path:
        summary = summary[key]
    return summary


@pytest.mark.slow
def test_group_means_and_sds_equal_the_trial_summaries(batch):
    table = pd.read_csv(batch / "batch_summary.csv")
    groups = pd.read_csv(batch / "batch_groups.csv")
    assert sorted(table["trial"]) == sorted(GROUPS["baseline"] + GROUPS["payload 150 g body"])
    assert (table["status"] == "ok").all()
    assert len(groups) == 2
    for label, names in GROUPS.items():
        row = groups[groups["group"].str.startswith(label)]
        assert len(row) == 1 and row["ok"].item() == 3
        for column, path in METRICS.items():
            values = [_get(json.loads((batch / n / "summary.json").read_text()), path)
                      for n in names]
            assert row[f"{column}.mean"].item() == pytest.approx(np.mean(values), rel=1e-12)
            assert row[f"{column}.sd"].item() == pytest.approx(np.std(values, ddof=1),
                                                               rel=1e-9)
        # the rows of the table are the trials' summaries
        for n in names:
            s = json.loads((batch / n / "summary.json").read_text())
            r = table[table["trial"] == n].iloc[0]
            assert r["efficiency"] == pytest.approx(s["efficiency"], rel=1e-12)
            assert r["label.label"] == label
    # the payload group is heavier at the body, so the report plots efficiency against it
    assert (batch / "batch_mass_fraction.png").stat().st_size > 0
    assert groups["body_mass_fraction"].nunique() == 2


@pytest.mark.slow
def test_each_group_gets_a_joint_fit_and_its_loss_budget(batch, clips, demonstrator):
    """The trials of a group fitted together, from their folders: the batch's columns are that
    fit's; the trials, rendered to their spec, give its stiffness within 3 sd; one spring for
    three strokes leaves the natural angle narrower than one stroke does; the group's budget
    adds up to the trials' mean gap from the nominal model."""
    from pipeline.fit import KneeData
    from pipeline.groupfit import joint_fit, knee_data_from
    from pipeline.report.text import group_line

    groups = pd.read_csv(batch / "batch_groups.csv")
    row = groups[groups["group"].str.startswith("baseline")].iloc[0]
    data = [knee_data_from(batch / n, demonstrator)[0] for n in GROUPS["baseline"]]
    direct = joint_fit(data, demonstrator)
    assert row["joint.trials"] == 3
    assert row["joint.stiffness_per_knee_Nm_per_rad"] == pytest.approx(
        direct.stiffness_per_knee.value, rel=1e-9)
    assert abs(row["joint.stiffness_per_knee_Nm_per_rad"] - 0.7) <= \
        3 * row["joint.stiffness_per_knee_sd_Nm_per_rad"]
    assert row["joint.natural_angle_sd_deg"] < row["single.natural_angle_sd_deg.median"]
    assert row["joint.natural_angle_narrowed"] > 1
    parts = ("spring", "damping", "charge", "residual")
    budget = {p: row[f"joint.loss_budget.efficiency.{p}"] for p in parts}
    effs = [json.loads((batch / n / "summary.json").read_text())["efficiency"]
            for n in GROUPS["baseline"]]
    assert row["joint.loss_budget.efficiency.measured"] == pytest.approx(np.mean(effs))
    assert row["joint.loss_budget.efficiency.nominal"] + sum(budget.values()) == \
        pytest.approx(np.mean(effs), abs=1e-9)
    assert "joint fit of 3" in group_line(row)
    html = (batch / "batch_report.html").read_text()
    assert "One spring per group: the joint fit" in html and "narrower than one trial" in html
    # what the folder holds is what the analysis fitted
    from pipeline.analysis import analyse_video
    first = GROUPS["baseline"][0]
    kin = analyse_video(clips / f"{first}.mp4", spec=demonstrator, fps=1000.0).kinematics
    mine = KneeData.of(kin)
    assert np.array_equal(mine.t, data[0].t) and np.allclose(mine.theta, data[0].theta,
                                                             rtol=0, atol=1e-12)
    assert mine.noise_rad == pytest.approx(data[0].noise_rad, rel=1e-9)
    assert mine.release_s == pytest.approx(data[0].release_s, abs=1e-12)


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (installed by .ci/run)")
def test_batch_report_renders_in_chromium(batch):
    html = (batch / "batch_report.html").read_text()
    for name in GROUPS["baseline"]:
        assert f"href='{name}/report.html'" in html
    dom = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                          "--dump-dom", (batch / "batch_report.html").as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    assert 'data-images-loaded="2"' in dom
    assert "payload 150 g body" in dom and "Groups" in dom


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (installed by .ci/run)")
def test_the_reports_read_at_1280_px_with_every_column_labelled_and_values_by_their_sd(
        batch, page_layout):
    """The batch report and a trial's report fit 1280 px without scrolling sideways; the
    groups are named by their labels; every column of the trials' table has a head; each
    value ± sd shows the sd to two significant figures and the value to the same place."""
    import re

    for page in (batch / "batch_report.html", batch / "t1" / "report.html"):
        scroll, client, sideways = page_layout(page, 1280)
        assert scroll <= client and not sideways, (page.name, scroll, client, sideways)
    html = (batch / "batch_report.html").read_text()
    groups = html.split("<h2>Groups</h2>")[1].split("<h2>")[0]
    assert re.findall(r"<tr><th>group</th><th>([^<]*)</th><th>([^<]*)</th></tr>", groups) == \
        [tuple(GROUPS)]
    trials = html.split("<h2>Trials</h2>")[1].split("</tr>")[0]
    heads = re.findall(r"<th>([^<]*)</th>", trials)
    assert heads[-2:] == ["class", "status"] and all(h.strip() for h in heads)
    shown = re.findall(r"(-?\d+\.?\d*) ± (\d+\.?\d*)", html)
    assert len(shown) > 20
    for value, sd in shown:
        if sd == "0":                                 # identical values: no spread to show
            continue
        places = len(sd.partition(".")[2])
        assert len(value.partition(".")[2]) == places, (value, sd)
        digits = sd.replace(".", "").lstrip("0")
        assert len(digits) == 2 or float(sd) >= 10, (value, sd)


@pytest.mark.slow
def test_a_failed_trial_does_not_stop_the_others(clips, tmp_path, capsys):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes((clips / "t1.mp4").read_bytes()[:20_000])
    videos = [clips / "t1.mp4", bad, tmp_path / "absent.mp4", clips / "t2.mp4"]
    assert main([*map(str, videos), "--out", str(tmp_path / "out"), "--fps", "1000"]) == 1
    out = capsys.readouterr().out
    table = pd.read_csv(tmp_path / "out" / "batch_summary.csv").set_index("trial")
    assert table.loc["t1", "status"] == "ok" and table.loc["t2", "status"] == "ok"
    assert table.loc["broken", "status"] == "failed" and str(bad) in table.loc["broken", "error"]
    assert "file not found" in table.loc["absent", "error"]
    assert not (tmp_path / "out" / "broken").exists()
    assert not (tmp_path / "out" / "absent").exists()
    assert "2 of 4 trials failed" in out
    assert "failed: " in (tmp_path / "out" / "batch_report.html").read_text()


PARALLEL_AFTER_SERIAL = """
import sys
from pathlib import Path
import pipeline
clips, out = Path(sys.argv[1]), Path(sys.argv[2])
trials = pipeline.trials_from_videos([clips / "t1.mp4", clips / "t2.mp4"], fps=1000.0)
pipeline.run_batch(trials, out / "serial", jobs=1)
print(*(o.status for o in pipeline.run_batch(trials, out / "parallel", jobs=2).outcomes))
"""


def test_a_parallel_batch_after_a_serial_one_in_the_same_session_finishes(clips, tmp_path):
    """A Python session that ran a batch of one job (its trials analysed in the session
    itself, the decoder's colour conversion run there) and then one of two jobs: the
    workers forked from it finish (they once waited forever on the colour converter's
    threads, which a fork does not copy)."""
    try:
        done = subprocess.run([sys.executable, "-c", PARALLEL_AFTER_SERIAL, str(clips),
                               str(tmp_path)], capture_output=True, text=True, timeout=240)
    except subprocess.TimeoutExpired:
        pytest.fail("the batch of two jobs did not finish within 240 s")
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["ok", "ok"]


@pytest.mark.slow
def test_rerun_skips_unchanged_trials_and_redoes_changed_ones(clips, tmp_path, capsys):
    work = tmp_path / "clips"
    shutil.copytree(clips, work)
    manifest = work / "trials.toml"
    out = tmp_path / "out"
    assert main(["--manifest", str(manifest), "--out", str(out)]) == 0
    first = {n: (out / n / "summary.json").read_text() for n in ("t1", "p1")}
    capsys.readouterr()
    assert main(["--manifest", str(manifest), "--out", str(out)]) == 0
    table = pd.read_csv(out / "batch_summary.csv")
    assert table["reused"].all()
    assert capsys.readouterr().out.count(": reused") == 6
    # a different spring in the payload spec: those three are analysed again
    spec = work / "payload.toml"
    spec.write_text(spec.read_text().replace("stiffness_per_knee_Nm_per_rad = 0.7",
                                             "stiffness_per_knee_Nm_per_rad = 0.72"))
    assert main(["--manifest", str(manifest), "--out", str(out)]) == 0
    table = pd.read_csv(out / "batch_summary.csv").set_index("trial")
    assert not table.loc[["p1", "p2", "p3"], "reused"].any()
    assert table.loc[["t1", "t2", "t3"], "reused"].all()
    assert (out / "t1" / "summary.json").read_text() == first["t1"]
    assert (out / "p1" / "summary.json").read_text() != first["p1"]
    # --force analyses everything again
    assert main(["--manifest", str(manifest), "--out", str(out), "--force"]) == 0
    assert not pd.read_csv(out / "batch_summary.csv")["reused"].any()


@pytest.mark.slow
def test_killed_batch_resumes_without_loss_or_duplicates(clips, tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "pipeline.cli", "--manifest", str(clips / "trials.toml"),
           "--out", str(out), "--jobs", "1"]

    def finished():          # renamed into place; staging folders (".name.partial-*") excluded
        return [p for p in out.glob("*/inputs.json") if not p.parent.name.startswith(".")]

    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not finished() and time.monotonic() < deadline:
            assert proc.poll() is None, "the batch ended before it could be killed"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    done_before = {p.parent.name: p.parent.joinpath("summary.json").read_text()
                   for p in finished()}
    assert 1 <= len(done_before) < 6
    # what a kill can leave behind: the killed run's staging folder (marked with its process),
    # and a result folder of the program's without all its files
    stage = out / ".p3.partial-x1y2"
    stage.mkdir()
    (stage / "summary.json").write_text("{}")
    (stage / OWNER_FILE).write_text(json.dumps({"program": "analyse", "pid": proc.pid,
                                                "host": socket.gethostname(), "files": []}))
    half = next(n for n in ("p3", "p2", "p1") if n not in done_before)
    shutil.rmtree(out / half, ignore_errors=True)
    with staged_dir(out / half) as tmp:
        (tmp / "summary.json").write_text('{"half": true}')
    assert main(["--manifest", str(clips / "trials.toml"), "--out", str(out)]) == 0
    table = pd.read_csv(out / "batch_summary.csv")
    assert sorted(table["trial"]) == ["p1", "p2", "p3", "t1", "t2", "t3"]   # no duplicates
    assert (table["status"] == "ok").all()
    reused = set(table.loc[table["reused"], "trial"])
    assert reused == set(done_before)          # finished trials kept, nothing else taken
    for name, text in done_before.items():
        assert (out / name / "summary.json").read_text() == text
    assert "half" not in json.loads((out / half / "summary.json").read_text())
    folders = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert folders == ["p1", "p2", "p3", "t1", "t2", "t3"]       # no staging folders left


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_parallel_batch_stops_at_once(clips, tmp_path, sig, code):
    """SIGINT or SIGTERM to a batch of six trials running two at a time, once the first has
    finished: it exits within 10 s with 130 or 143, starts no queued trial, leaves no staging
    folder and no half-written result; a rerun completes the rest, nothing lost or doubled."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "pipeline.cli", "--manifest", str(clips / "trials.toml"),
           "--out", str(out), "--jobs", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)

    def finished():
        return [p.parent for p in out.glob("*/summary.json")
                if not p.parent.name.startswith(".")]
    deadline = time.monotonic() + 120
    while not finished() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.02)
    assert proc.poll() is None, "the batch ended before it could be interrupted"
    proc.send_signal(sig)
    sent = time.monotonic()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code and time.monotonic() - sent < 10, err
    assert err.strip().splitlines()[-1] in ("analyse: interrupted", "analyse: terminated"), err
    done = {p.name for p in finished()}
    assert 1 <= len(done) < 6, (done, err)
    assert not [p for p in out.iterdir() if ".partial-" in p.name or ".old-" in p.name]
    assert not (out / "batch_summary.csv").exists()
    for name in done:                                        # each one complete
        assert {"summary.json", "report.html", "tracks.csv"} <= {p.name for p in
                                                                 (out / name).iterdir()}
    assert main(["--manifest", str(clips / "trials.toml"), "--out", str(out)]) == 0
    table = pd.read_csv(out / "batch_summary.csv")
    assert sorted(table["trial"]) == ["p1", "p2", "p3", "t1", "t2", "t3"]
    assert (table["status"] == "ok").all() and set(table.loc[table["reused"], "trial"]) == done


@pytest.mark.slow
def test_two_batches_on_one_out_the_second_fails_at_once(clips, tmp_path, capsys):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "pipeline.cli", "--manifest", str(clips / "trials.toml"),
           "--out", str(out), "--jobs", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not list(out.glob(".*.partial-*")) and time.monotonic() < deadline:
            time.sleep(0.02)
        start = time.monotonic()
        assert main(["--manifest", str(clips / "trials.toml"), "--out", str(out)]) == 1
        assert time.monotonic() - start < 5
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "another analyse run" in err[0]
    finally:
        assert proc.wait(timeout=300) == 0                   # the first is undisturbed
    table = pd.read_csv(out / "batch_summary.csv")
    assert sorted(table["trial"]) == ["p1", "p2", "p3", "t1", "t2", "t3"]
    assert (table["status"] == "ok").all()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_dask_cluster_gives_the_same_batch_summary(clips, batch, tmp_path):
    distributed = pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                                  "--host", "127.0.0.1", "--port", str(port),
                                  "--no-dashboard"], **quiet)
    worker = None
    try:
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker",
                                   address, "--nthreads", "1", "--nworkers", "1",
                                   "--no-dashboard", "--host", "127.0.0.1"], **quiet)
        deadline = time.monotonic() + 60
        while True:
            try:
                with distributed.Client(address, timeout="5s") as client:
                    client.wait_for_workers(1, timeout=60)
                break
            except OSError:
                assert time.monotonic() < deadline, "the Dask scheduler did not start"
                time.sleep(0.5)
        out = tmp_path / "dask"
        assert main(["--manifest", str(clips / "trials.toml"), "--out", str(out),
                     "--scheduler", address]) == 0
        # interrupted once the first trial is written: the cluster drops the queued trials
        stopped = tmp_path / "stopped"
        proc = subprocess.Popen([sys.executable, "-m", "pipeline.cli", "--manifest",
                                 str(clips / "trials.toml"), "--out", str(stopped),
                                 "--scheduler", address], **quiet)
        deadline = time.monotonic() + 120
        while not _trial_folders(stopped) and time.monotonic() < deadline:
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 130
        time.sleep(5)                      # what the worker would have done meanwhile
        written = _trial_folders(stopped)
        assert len(written) == 1            # the first; the one running is not written
    finally:
        for p in (worker, scheduler):
            if p is not None:
                p.terminate()
        for p in (worker, scheduler):
            if p is not None:
                p.wait(timeout=30)
    local = pd.read_csv(batch / "batch_summary.csv").set_index("trial").sort_index()
    remote = pd.read_csv(out / "batch_summary.csv").set_index("trial").sort_index()
    assert list(local.columns) == list(remote.columns)
    skip = {"seconds", "reused"}
    for column in local.columns:
        if column in skip:
            continue
        a, b = local[column], remote[column]
        if pd.api.types.is_numeric_dtype(a) and pd.api.types.is_numeric_dtype(b):
            np.testing.assert_allclose(a.to_numpy(float), b.to_numpy(float), rtol=1e-9,
                                       equal_nan=True, err_msg=column)
        else:
            assert a.fillna("").astype(str).tolist() == b.fillna("").astype(str).tolist(), column
    for name in local.index:
        assert (out / name / "report.html").is_file()


def test_csv_manifest_with_labels(tmp_path):
    (tmp_path / "m.csv").write_text("video,fps,payload_g,position\n"
                                    "a.mp4,1000,150,body\nsub/b.mp4,,0,\n")
    trials = load_manifest(tmp_path / "m.csv")
    assert [t.name for t in trials] == ["a", "b"]
    assert trials[0].fps == 1000.0 and trials[1].fps is None
    assert trials[0].labels == (("payload_g", "150"), ("position", "body"))
    assert trials[1].labels == (("payload_g", "0"),)
    assert trials[1].video == (tmp_path / "sub" / "b.mp4").absolute()


@pytest.mark.parametrize("name, text, message", [
    # CSV, read strictly: an unclosed quote would swallow the rows after it into one cell
    ("trials.csv", 'video,fps\na.mp4,1000\n"b.mp4,1000\nc.mp4,1000\n', "line 3: not valid CSV"),
    ("trials.csv", "video,fps,label\na.mp4,1000\n", "line 2: 2 cells for 3 columns"),
    ("trials.csv", "video,fps\na.mp4,1000,x\n", "line 2: 3 cells for 2 columns"),
    ("trials.csv", "vid,fps\na.mp4,1000\n", "needs a header row with a 'video' column"),
    ("trials.csv", "video,fps\n", "one row per trial"),
    ("trials.toml", '[[trial]]\nvidoe = "a.mp4"\n', "trial 1: unknown key 'vidoe'"),
    ("trials.toml", '[[trial]]\nlabel = "x"\n', "trial 1: missing key 'video'"),
    ("trials.toml", '[[trial]]\nvideo = "a.mp4"\nfps = -5\n', "'fps' must be > 0"),
    ("trials.toml", '[[trial]]\nvideo = "a.mp4"\n[[trial]]\nvideo = "x/a.mp4"\n',
     "would both write 'a/'"),
    ("trials.toml", '[defaults]\ncolour = 1\n[[trial]]\nvideo = "a.mp4"\n',
     "[defaults]: unknown key"),
    ("trials.toml", "[[trial]\n", "not valid TOML"),
    ("trials.toml", "", "no [[trial]] tables"),
])
def test_bad_manifests_name_the_file_and_the_problem(tmp_path, capsys, name, text, message):
    """A bad manifest is an error naming the file (and, for CSV, the line where the bad row
    starts) and the problem; the command line says so in one line and runs nothing."""
    manifest = tmp_path / name
    manifest.write_text(text)
    with pytest.raises(ManifestError) as info:
        load_manifest(manifest)
    assert str(manifest) in str(info.value) and message in str(info.value)
    assert main(["--manifest", str(manifest), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_trials_name_is_its_identity_everywhere(clips, tmp_path, demonstrator):
    """Three days' ``t01.mp4``, two named in the manifest: each trial's name is its folder,
    its summary's ``trial``, its row of batch_summary.csv and its link in the report, and
    the joint fit reads each trial's own folder (never one by the video's stem)."""
    from pipeline.groupfit import joint_fit, knee_data_from

    for day, source in (("day1", "t1"), ("day2", "t2"), ("day3", "t3")):
        (tmp_path / day).mkdir()
        shutil.copy(clips / f"{source}.mp4", tmp_path / day / "t01.mp4")
    (tmp_path / "trials.toml").write_text(
        '[defaults]\nfps = 1000\nlabel = "baseline"\n'
        '[[trial]]\nvideo = "day1/t01.mp4"\nname = "run1"\n'
        '[[trial]]\nvideo = "day2/t01.mp4"\nname = "d2-t01"\n'
        '[[trial]]\nvideo = "day3/t01.mp4"\n')
    out = tmp_path / "out"
    assert main(["--manifest", str(tmp_path / "trials.toml"), "--out", str(out),
                 "--jobs", "1"]) == 0
    names = ["run1", "d2-t01", "t01"]
    table = pd.read_csv(out / "batch_summary.csv")
    assert list(table["trial"]) == names and set(table["group"]) == {"baseline"}
    html = (out / "batch_report.html").read_text()
    for name, day in zip(names, ("day1", "day2", "day3")):
        s = json.loads((out / name / "summary.json").read_text())
        assert s["trial"] == name and s["video"]["path"].endswith(f"{day}/t01.mp4")
        assert f"href='{name}/report.html'" in html
    groups = pd.read_csv(out / "batch_groups.csv")
    direct = joint_fit([knee_data_from(out / n, demonstrator)[0] for n in names],
                       demonstrator)
    assert groups.loc[0, "joint.trials"] == 3
    assert groups.loc[0, "joint.stiffness_per_knee_Nm_per_rad"] == pytest.approx(
        direct.stiffness_per_knee.value, rel=1e-9)


@pytest.mark.slow
def test_the_same_clip_twice_in_a_batch_is_refused(clips, tmp_path, capsys):
    """A clip listed twice (or a copy of it), analysed the same way, would count as two
    trials: refused before any work, naming both."""
    shutil.copy(clips / "t1.mp4", tmp_path / "copy.mp4")
    for videos in ([clips / "t1.mp4", clips / "t2.mp4", tmp_path / "copy.mp4"],):
        assert main([*map(str, videos), "--out", str(tmp_path / "out"), "--fps", "1000"]) == 1
        err = capsys.readouterr().err.strip()
        assert err.startswith("analyse: error: trials t1 (") and "copy (" in err
        assert "the same clip" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()
    (tmp_path / "twice.toml").write_text(
        f'[[trial]]\nvideo = "{clips / "t1.mp4"}"\nname = "a"\n'
        f'[[trial]]\nvideo = "{clips / "t1.mp4"}"\nname = "b"\n')
    assert main(["--manifest", str(tmp_path / "twice.toml"), "--out", str(tmp_path / "out"),
                 "--fps", "1000"]) == 1
    assert "trials a (" in capsys.readouterr().err


def test_groups_are_named_by_their_labels(tmp_path):
    """Labels name a group ("unlabelled" without); specs that differ under one label add the
    spec file's name (its path where two share a name); a trial that failed before it was
    hashed is in its group all the same, never a hash or "None"."""
    from pipeline.report.tables import _group_names
    from pipeline.trial import Outcome, Trial

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    heavy = tmp_path / "a" / "spec.toml"
    heavy.write_text("x = 1\n")
    other = tmp_path / "b" / "spec.toml"
    other.write_text("x = 2\n")
    trials = [Trial(tmp_path / "t1.mp4", "t1"), Trial(tmp_path / "t2.mp4", "t2"),
              Trial(tmp_path / "t3.mp4", "t3", labels=(("label", "base"),)),
              Trial(tmp_path / "t4.mp4", "t4", robot=heavy, labels=(("label", "base"),)),
              Trial(tmp_path / "t5.mp4", "t5", robot=other, labels=(("label", "base"),))]
    outcomes = [Outcome(t, "failed", error="never hashed") for t in trials]
    names = _group_names(outcomes)
    assert names[:2] == ["unlabelled", "unlabelled"]
    assert names[2] == "base · demonstrator.toml"
    assert names[3] == f"base · {heavy}" and names[4] == f"base · {other}"
    assert not any("None" in n or "[" in n for n in names)


@pytest.mark.parametrize("single", [True, False])
def test_a_fifo_or_a_device_is_refused_before_it_is_read(tmp_path, samples, capsys, single):
    """Reading a FIFO waits for ever and /dev/zero never ends: refused at once, one line."""
    fifo = tmp_path / "pipe.mp4"
    os.mkfifo(fifo)
    for bad, kind in ((fifo, "a FIFO"), (Path("/dev/zero"), "a device")):
        videos = [bad] if single else [samples / "demonstrator.mp4", bad]
        assert main([*map(str, videos), "--out", str(tmp_path / "out")]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"analyse: error: video {bad}: is {kind}, not a file"]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143),
                                       (signal.SIGHUP, 129)])
def test_ctrl_c_to_the_whole_batch_says_one_line(clips, tmp_path, sig, code):
    """Ctrl-C in a terminal signals the batch's whole process group (the parent and its
    workers), as does a closed terminal (SIGHUP): one line, no worker's traceback."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "pipeline.cli", "--manifest", str(clips / "trials.toml"),
           "--out", str(out), "--jobs", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while not list(out.glob("*/summary.json")) and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)                          # the next trials under way
    os.killpg(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    lines = err.strip().splitlines()
    assert proc.returncode == code, err
    assert lines == [{130: "analyse: interrupted", 143: "analyse: terminated",
                      129: "analyse: hung up"}[code]], err
    assert not [p for p in out.iterdir() if ".partial-" in p.name or ".old-" in p.name]


def _trial_folders(out: Path) -> set[str]:
    return {p.parent.name for p in out.glob("*/summary.json") if not p.parent.name[0] == "."}


@pytest.mark.slow
def test_the_workers_of_a_killed_batch_stop_and_write_nothing_more(clips, tmp_path):
    """SIGKILL of a parallel batch's own process: its workers notice within a second, stop
    without writing (their staging removed), and a rerun finishes the rest."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "pipeline.cli", "--manifest", str(clips / "trials.toml"),
           "--out", str(out), "--jobs", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while not _trial_folders(out) and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)
    proc.kill()
    proc.wait()
    time.sleep(3)
    alive = subprocess.run(["pgrep", "-g", str(proc.pid), "-f", "pipeline"],
                           capture_output=True, text=True).stdout.split()
    assert alive == [], alive
    written = _trial_folders(out)
    time.sleep(5)
    assert _trial_folders(out) == written and len(written) < 6
    assert not [p for p in out.iterdir() if ".partial-" in p.name]
    assert main(["--manifest", str(clips / "trials.toml"), "--out", str(out)]) == 0
    assert len(_trial_folders(out)) == 6


@pytest.mark.slow
def test_a_lost_dask_scheduler_stops_the_batch_in_one_line(clips, tmp_path):
    """The scheduler killed mid-batch: one line naming it, exit 1, the unfinished trials
    "not run" in batch_summary.csv, and nothing written after the command exits (the worker
    finishing its trial does not write it)."""
    distributed = pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                                  "--host", "127.0.0.1", "--port", str(port),
                                  "--no-dashboard"], **quiet)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                               "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                               "--host", "127.0.0.1"], **quiet)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with distributed.Client(address, timeout="5s") as client:
                    client.wait_for_workers(1, timeout=60)
                break
            except OSError:
                assert time.monotonic() < deadline, "the Dask scheduler did not start"
                time.sleep(0.5)
        out = tmp_path / "out"
        proc = subprocess.Popen([sys.executable, "-m", "pipeline.cli", "--manifest",
                                 str(clips / "trials.toml"), "--out", str(out), "--scheduler",
                                 address], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                text=True)
        deadline = time.monotonic() + 120
        while not _trial_folders(out) and time.monotonic() < deadline:
            time.sleep(0.02)
        scheduler.kill()
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 1, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"analyse: error: --scheduler {address}: "
                                                       "lost the Dask scheduler"), err
        table = pd.read_csv(out / "batch_summary.csv")
        done = set(table.loc[table["status"] == "ok", "trial"])
        assert set(table["status"]) <= {"ok", "not run"} and (table["status"] == "not run").any()
        assert _trial_folders(out) == done
        time.sleep(8)                      # what the worker would have done meanwhile
        assert _trial_folders(out) == done
    finally:
        for p in (worker, scheduler):
            p.kill()
            p.wait(timeout=30)


def test_a_bad_clip_fails_its_own_trial_and_a_copy_is_found_past_others(tmp_path, capsys):
    """An MRAW without its header fails as its trial (the batch goes on); a folder of frames
    copied, with another clip between the two, is still the same clip twice."""
    from pipeline.batch import check_trials
    from pipeline.trial import Trial

    (tmp_path / "a.mraw").write_bytes(b"")
    check_trials([Trial(tmp_path / "a.mraw", "a"), Trial(tmp_path / "missing.mp4", "m")])
    for name, level in (("A", 1), ("B", 2), ("C", 1)):
        (tmp_path / name).mkdir()
        for k in range(3):
            (tmp_path / name / f"frame_{k}.png").write_bytes(bytes([level + k]) * 64)
    with pytest.raises(ManifestError, match="trials A .* and C .* are the same clip"):
        check_trials([Trial(tmp_path / n, n) for n in "ABC"])
