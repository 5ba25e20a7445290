"""What the program may replace: only folders and files it can prove it wrote.

Each case is a user's folder or file in the way of an output, or another run holding the
output folder; each must be one line naming it, exit code 1, and nothing touched.
"""

import json
import os
import socket
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.manifest import ManifestError, load_manifest
from pipeline.output import (LOCK_FILE, OWNER_FILE, OutputError, clean_stale, locked, owned,
                             staged_dir, staged_files)


def snapshot(folder):
    return {str(p.relative_to(folder)): (p.stat().st_mtime_ns, p.is_dir())
            for p in sorted(folder.rglob("*"))}


def one_line_error(capsys, *names):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("analyse: error: "), err
    for name in names:
        assert str(name) in err[0], err[0]
    return err[0]


def test_the_input_frames_folder_inside_out_is_not_replaced(tmp_path, capsys):
    """``analyse shot/ --out .`` where ``./shot/`` holds the input frames."""
    shot = tmp_path / "shot"
    assert main(["render", str(shot), "--hold-frames", "5", "--flight-frames", "2"]) == 0
    before = snapshot(tmp_path)
    capsys.readouterr()
    assert main([str(shot), "--fps", "1000", "--out", str(tmp_path)]) == 1
    assert "nothing was changed" in one_line_error(capsys, shot)
    after = snapshot(tmp_path)
    assert {k: v for k, v in after.items() if k != LOCK_FILE} == before


def test_a_users_file_where_the_result_folder_goes(tmp_path, samples, capsys):
    (tmp_path / "r").mkdir()
    mine = tmp_path / "r" / "demonstrator"
    mine.write_text("x")
    assert main([str(samples / "demonstrator.mp4"), "--out", str(tmp_path / "r")]) == 1
    one_line_error(capsys, mine)
    assert mine.read_text() == "x"


def test_out_an_existing_file_is_one_line(tmp_path, samples, capsys):
    out = tmp_path / "out.txt"
    out.write_text("mine")
    for argv in ([str(samples / "demonstrator.mp4"), "--out", str(out)],
                 ["simulate", "--out", str(out)],
                 ["track", str(samples / "demonstrator.mp4"), "--out", str(out)]):
        assert main(argv) == 1
        one_line_error(capsys, out)
        assert out.read_text() == "mine"


def test_staged_files_replace_only_their_own_files(tmp_path):
    (tmp_path / "tracks.csv").write_text("the user's")
    with pytest.raises(OutputError, match="tracks.csv"):
        with staged_files(tmp_path) as tmp:
            (tmp / "tracks.csv").write_text("new")
    assert (tmp_path / "tracks.csv").read_text() == "the user's"
    assert not (tmp_path / OWNER_FILE).exists()
    (tmp_path / "tracks.csv").unlink()
    for text in ("first", "second"):                       # its own file: replaced
        with staged_files(tmp_path) as tmp:
            (tmp / "tracks.csv").write_text(text)
    assert (tmp_path / "tracks.csv").read_text() == "second"
    # a folder of the same name is never replaced by a file
    (tmp_path / "energy.png").mkdir()
    with pytest.raises(OutputError, match="energy.png"):
        with staged_files(tmp_path) as tmp:
            (tmp / "energy.png").write_bytes(b"png")
    assert (tmp_path / "energy.png").is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == [OWNER_FILE, "energy.png",
                                                          "tracks.csv"]


def test_a_result_folder_with_a_users_file_in_it_is_kept(tmp_path):
    final = tmp_path / "trial"
    with staged_dir(final) as tmp:
        (tmp / "summary.json").write_text("{}")
    assert owned(final)
    (final / "notes.txt").write_text("mine")
    assert not owned(final)
    with pytest.raises(OutputError, match="trial"):
        with staged_dir(final) as tmp:
            (tmp / "summary.json").write_text('{"new": 1}')
    assert (final / "notes.txt").read_text() == "mine"
    assert (final / "summary.json").read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trial"]


def test_stale_staging_is_cleaned_but_a_live_runs_is_not(tmp_path):
    def stage(name, pid):
        folder = tmp_path / name
        folder.mkdir()
        (folder / OWNER_FILE).write_text(json.dumps({
            "program": "analyse", "pid": pid, "host": socket.gethostname(), "files": []}))
        return folder

    dead_pid = os.fork()
    if dead_pid == 0:
        os._exit(0)
    os.waitpid(dead_pid, 0)
    dead = stage(".t1.partial-abc", dead_pid)
    live = stage(".t2.partial-def", os.getpid())
    users = tmp_path / ".t3.partial-ghi"            # not marked: not the program's
    users.mkdir()
    clean_stale(tmp_path)
    assert not dead.exists() and live.exists() and users.exists()


def test_reserved_names_are_refused_as_trial_names(tmp_path):
    (tmp_path / "a.mp4").write_bytes(b"")
    for name in ("batch_report.html", "batch_summary.csv", OWNER_FILE, LOCK_FILE):
        manifest = tmp_path / "m.toml"
        manifest.write_text(f'[[trial]]\nvideo = "a.mp4"\nname = "{name}"\nfps = 1000\n')
        with pytest.raises(ManifestError, match="name"):
            load_manifest(manifest)


def test_a_manifest_fps_must_be_a_number_not_a_boolean(tmp_path):
    (tmp_path / "a.mp4").write_bytes(b"")
    manifest = tmp_path / "m.toml"
    manifest.write_text('[[trial]]\nvideo = "a.mp4"\nfps = true\n')
    with pytest.raises(ManifestError, match="'fps' must be a number"):
        load_manifest(manifest)


def test_a_second_run_on_a_locked_out_fails_at_once(tmp_path, samples, capsys):
    out = tmp_path / "out"
    with locked(out):
        assert main([str(samples / "demonstrator.mp4"), "--out", str(out)]) == 1
        assert "another analyse run" in one_line_error(capsys, out)
        assert main([str(samples / "demonstrator.mp4"), str(samples / "payload.mp4"),
                     "--fps", "1000", "--out", str(out)]) == 1
        one_line_error(capsys, out)
        assert sorted(p.name for p in out.iterdir()) == [LOCK_FILE]
    assert not out.exists()              # the folder the lock made, empty, is removed again


def test_overlay_naming_a_folder_is_one_line_and_leaves_nothing(tmp_path, samples, capsys):
    folder = tmp_path / "ov"
    folder.mkdir()
    for argv in ([str(samples / "demonstrator.mp4"), "--out", str(tmp_path / "res")],
                 ["track", str(samples / "demonstrator.mp4"), "--out", str(tmp_path / "res")]):
        assert main([*argv, "--overlay", str(folder)]) == 1
        one_line_error(capsys, folder)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ov"]


def test_a_failed_run_leaves_no_overlay_behind(tmp_path, samples, capsys):
    """The demonstrator clip at a tenth of its frame rate: tracked (the overlay written),
    then refused (its flight is no free fall); the overlay the run made is removed."""
    overlay = tmp_path / "ov.mp4"
    assert main([str(samples / "demonstrator.mp4"), "--fps", "100", "--out",
                 str(tmp_path / "res"), "--overlay", str(overlay)]) == 1
    one_line_error(capsys, "free fall")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_an_out_folder_that_cannot_be_written_is_one_line(tmp_path, samples, capsys,
                                                          monkeypatch):
    """A read-only --out (as a read-only mount or another user's folder shows it: no write
    permission): one line naming it before any work, nothing written."""
    import pipeline.output as output

    out = tmp_path / "ro"
    out.mkdir()
    monkeypatch.setattr(output.os, "access", lambda path, mode: Path(path) != out)
    assert main([str(samples / "demonstrator.mp4"), "--out", str(out)]) == 1
    assert "permission denied" in one_line_error(capsys, out)
    assert list(out.iterdir()) == []


def test_result_folders_get_the_usual_permissions(tmp_path):
    """Staging folders are made private (mkdtemp); the result is not: as mkdir would make it
    under the process's umask."""
    final = tmp_path / "trial"
    with staged_dir(final) as tmp:
        (tmp / "summary.json").write_text("{}")
    umask = os.umask(0)
    os.umask(umask)
    assert final.stat().st_mode & 0o777 == 0o777 & ~umask


def test_a_killed_runs_partial_overlay_is_cleaned_by_the_next(tmp_path, samples, capsys):
    """The overlay is written in a staging folder beside it: a dead run's is removed by the
    next run writing there, a live run's and the user's own folders stay."""
    dead_pid = os.fork()
    if dead_pid == 0:
        os._exit(0)
    os.waitpid(dead_pid, 0)

    def stage(name, pid):
        folder = tmp_path / name
        folder.mkdir()
        (folder / OWNER_FILE).write_text(json.dumps({
            "program": "analyse", "pid": pid, "host": socket.gethostname(), "files": []}))
        (folder / "ov.mp4").write_bytes(b"half a video")
        return folder

    dead, live = stage(".partial-dead", dead_pid), stage(".partial-live", os.getpid())
    mine = tmp_path / ".partial-mine"                         # not marked: the user's
    mine.mkdir()
    assert main(["track", str(samples / "demonstrator.mp4"), "--out", str(tmp_path / "res"),
                 "--frames", "0:20", "--overlay", str(tmp_path / "ov.mp4")]) == 0
    assert not dead.exists() and live.exists() and mine.exists()
    assert (tmp_path / "ov.mp4").stat().st_size > 1000


def test_the_reports_escape_what_they_show():
    """The HTML templates escape every value (a trial or group named with markup shows as
    text)."""
    from pipeline.report.trial import TEMPLATES, Row

    page = TEMPLATES.get_template("trial.html.j2").render(
        title="<b>t</b>", heading="a<script>x()</script>", note="n & m",
        headline=[Row("<i>label</i>", "1 < 2", note=" & more")], before=[], figs=[],
        after=[])
    assert "<script>x()" not in page and "a&lt;script&gt;x()&lt;/script&gt;" in page
    assert "&lt;i&gt;label&lt;/i&gt;" in page and "1 &lt; 2 &amp; more" in page
    assert "n &amp; m" in page


# -- inputs are never outputs -------------------------------------------------------------
def digest(path):
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.mark.parametrize("verb", ["analyse", "track"])
@pytest.mark.parametrize("how", ["same", "symlink", "hardlink"])
def test_the_overlay_is_never_the_footage(tmp_path, samples, capsys, verb, how):
    """``analyse clip.mp4 --overlay clip.mp4`` (or a link to it) is refused before any work:
    the footage is kept byte for byte and no result is written."""
    clip = tmp_path / "clip.mp4"
    clip.write_bytes((samples / "demonstrator.mp4").read_bytes())
    before = digest(clip)
    overlay = clip
    if how == "symlink":
        overlay = tmp_path / "link.mp4"
        overlay.symlink_to(clip)
    elif how == "hardlink":
        overlay = tmp_path / "hard.mp4"
        os.link(clip, overlay)
    argv = ["track"] if verb == "track" else []
    assert main([*argv, str(clip), "--out", str(tmp_path / "res"), "--overlay",
                 str(overlay)]) == 1
    assert "is an input" in one_line_error(capsys, overlay)
    assert digest(clip) == before
    assert not (tmp_path / "res").exists()


def test_the_overlay_must_be_a_video_name(tmp_path, samples, capsys):
    notes = tmp_path / "notes.txt"
    notes.write_text("mine")
    assert main([str(samples / "demonstrator.mp4"), "--out", str(tmp_path / "res"),
                 "--overlay", str(notes)]) == 1
    one_line_error(capsys, notes, ".mp4")
    assert notes.read_text() == "mine"


def test_an_overlay_over_a_users_video_is_refused_but_its_own_is_replaced(tmp_path, samples,
                                                                           capsys):
    """A file where the overlay goes is replaced only if the program wrote it there (and
    nobody changed it since)."""
    theirs = tmp_path / "theirs.mp4"
    theirs.write_bytes(b"the user's video")
    argv = ["track", str(samples / "demonstrator.mp4"), "--frames", "0:10", "--out",
            str(tmp_path / "res")]
    assert main([*argv, "--overlay", str(theirs)]) == 1
    one_line_error(capsys, theirs)
    assert theirs.read_bytes() == b"the user's video"
    ours = tmp_path / "ours.mp4"
    assert main([*argv, "--overlay", str(ours)]) == 0
    first = ours.stat().st_mtime_ns
    assert main([*argv, "--overlay", str(ours)]) == 0          # its own: replaced
    assert ours.stat().st_mtime_ns != first
    ours.write_bytes(b"edited by the user")                      # changed since: kept
    assert main([*argv, "--overlay", str(ours)]) == 1
    one_line_error(capsys, ours)
    assert ours.read_bytes() == b"edited by the user"


def test_calibrate_never_writes_over_a_photo(tmp_path, capsys):
    """``calibrate cb/board_*.png -o cb/board_00.png`` (as ``-o *.png`` expands): refused
    before any work; so is a camera file the user wrote by hand."""
    from pipeline.synthetic.boards import render_checkerboards
    from pipeline.synthetic.raster import default_camera

    boards = render_checkerboards(default_camera(320, 240), tmp_path / "cb", n_images=4,
                                  seed=1)
    photo = boards.paths[0]
    before = digest(photo)
    images = [str(p) for p in boards.paths]
    assert main(["calibrate", *images, "--pattern", "9x6", "--square-mm", "25", "-o",
                 str(photo)]) == 2
    one_line_error(capsys, photo, ".toml")
    assert digest(photo) == before
    hand = tmp_path / "camera.toml"
    hand.write_text("# my own camera file\n")
    assert main(["calibrate", *images, "--pattern", "9x6", "--square-mm", "25", "-o",
                 str(hand)]) == 1
    one_line_error(capsys, hand)
    assert hand.read_text() == "# my own camera file\n"
    link = tmp_path / "cb" / "plane.toml"
    link.symlink_to(photo)
    assert main(["calibrate", *images, "--pattern", "9x6", "--square-mm", "25", "-o",
                 str(link)]) == 1
    one_line_error(capsys, link)
    assert digest(photo) == before


def test_render_never_replaces_the_users_side_files(tmp_path, capsys):
    """``render rv/t1.mp4`` where ``rv/t1.robot.toml`` and ``rv/t1.truth.json`` are the
    user's, ``--checkerboards`` where ``board_00.png`` is, and a spec that is one of the
    outputs: refused before any work, each file kept."""
    rv = tmp_path / "rv"
    rv.mkdir()
    spec = rv / "t1.robot.toml"
    spec.write_text((Path(__file__).parents[1] / "pipeline" / "data"
                     / "demonstrator.toml").read_text())
    (rv / "t1.truth.json").write_text("{}")
    short = ["--hold-frames", "3", "--flight-frames", "2", "--size", "160x120"]
    before = snapshot(rv)
    assert main(["render", str(rv / "t1.mp4"), *short]) == 1
    one_line_error(capsys, "t1.")
    assert main(["render", str(rv / "t1.mp4"), "--robot", str(spec), *short]) == 1
    assert "is an input" in one_line_error(capsys, spec)
    assert snapshot(rv) == before
    boards = rv / "t2_checkerboards"
    boards.mkdir()
    (boards / "board_00.png").write_bytes(b"my photo")
    before = snapshot(rv)
    assert main(["render", str(rv / "t2.mp4"), "--checkerboards", "2", *short]) == 1
    one_line_error(capsys, boards / "board_00.png")
    assert snapshot(rv) == before
    # the program's own outputs are replaced on a second run
    for _ in range(2):
        assert main(["render", str(rv / "t3.mp4"), "--checkerboards", "2", *short]) == 0
    capsys.readouterr()


def test_a_batch_never_replaces_a_folder_holding_another_trials_input(tmp_path, samples,
                                                                      capsys):
    """Trial ``a``'s video lies in ``res/b/`` where trial ``b``'s results would go."""
    res = tmp_path / "res"
    (res / "b").mkdir(parents=True)
    a = res / "b" / "a.mp4"
    a.write_bytes((samples / "demonstrator.mp4").read_bytes())
    b = tmp_path / "b.mp4"
    b.write_bytes((samples / "demonstrator.mp4").read_bytes())
    assert main([str(a), str(b), "--out", str(res), "--jobs", "1"]) == 1
    one_line_error(capsys, res / "b", a.name)
    assert a.is_file() and not (res / "a").exists()


# -- the messages of the second round of bad inputs -------------------------------------------
def test_a_full_disk_names_the_output_and_changes_nothing(tmp_path, samples, capsys,
                                                          monkeypatch):
    import errno

    import pipeline.report.trial as trial

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(trial, "report_html", full)
    out = tmp_path / "res"
    assert main([str(samples / "demonstrator.mp4"), "--out", str(out)]) == 1
    line = one_line_error(capsys, out / "demonstrator", "No space left on device")
    assert "internal error" not in line
    assert not out.exists() or not [p for p in out.iterdir() if p.name != LOCK_FILE]


def test_a_name_too_long_for_the_file_system_is_refused_before_any_work(tmp_path, samples,
                                                                        capsys):
    long = tmp_path / ("v" * 240 + ".mp4")
    long.symlink_to(samples / "demonstrator.mp4")
    assert main([str(long), "--out", str(tmp_path / "res")]) == 1
    assert "too long for its file system" in one_line_error(capsys, "v" * 240)
    assert not (tmp_path / "res").exists()


def test_a_link_loop_and_an_unreachable_out_are_one_line(tmp_path, samples, capsys,
                                                         monkeypatch):
    loop = tmp_path / "loop.mp4"
    loop.symlink_to(loop)
    assert main([str(loop), "--out", str(tmp_path / "res")]) == 1
    assert "symbolic link to nothing" in one_line_error(capsys, loop)
    hidden = tmp_path / "locked" / "res"
    real_exists = Path.exists

    def exists(self, **kw):               # as a folder without search permission shows it
        if str(self).startswith(str(tmp_path / "locked")):
            raise PermissionError(13, "Permission denied", str(self))
        return real_exists(self, **kw)

    monkeypatch.setattr(Path, "exists", exists)
    assert main([str(samples / "demonstrator.mp4"), "--out", str(hidden)]) == 1
    line = one_line_error(capsys, hidden)
    assert "internal error" not in line and "Permission denied" in line


@pytest.mark.parametrize("what", ["robot", "camera", "manifest"])
def test_deeply_nested_toml_is_one_line(tmp_path, samples, capsys, what):
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 3000 + "]" * 3000 + "\n")
    argv = {"robot": [str(samples / "demonstrator.mp4"), "--robot", str(deep)],
            "camera": [str(samples / "demonstrator.mp4"), "--camera", str(deep)],
            "manifest": ["--manifest", str(deep)]}[what]
    assert main([*argv, "--out", str(tmp_path / "res")]) == 1
    assert "nested too deeply" in one_line_error(capsys, deep)


def test_an_empty_scheduler_is_a_usage_error(tmp_path, samples, capsys):
    assert main([str(samples / "demonstrator.mp4"), str(samples / "payload.mp4"),
                 "--scheduler", "", "--out", str(tmp_path / "res")]) == 2
    assert "--scheduler" in capsys.readouterr().err


def test_the_missing_dask_hint_names_the_distribution(tmp_path, samples, capsys, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_dask(name, *args, **kwargs):
        if name.startswith("distributed"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    assert main([str(samples / "demonstrator.mp4"), "--scheduler", "tcp://127.0.0.1:1",
                 "--out", str(tmp_path / "res")]) == 1
    assert "pip install 'takeoff-analysis[cluster]'" in one_line_error(capsys)


def test_a_damaged_image_is_the_programs_one_line(tmp_path, capsys):
    """A damaged PNG in a folder of frames: the image libraries' own lines (libpng's, which
    it prints itself) do not reach the terminal, the program's line names the file."""
    import subprocess
    import sys

    import cv2
    import numpy as np

    frames = tmp_path / "frames"
    frames.mkdir()
    ok, png = cv2.imencode(".png", np.full((40, 40), 100, np.uint8))
    data = bytearray(png.tobytes())
    data[data.find(b"IDAT") + 10] ^= 0xFF
    (frames / "frame_000000.png").write_bytes(bytes(data))
    (frames / "frame_000001.png").write_bytes(png.tobytes())
    run = subprocess.run([sys.executable, "-m", "pipeline.cli", str(frames), "--fps", "1000",
                          "--out", str(tmp_path / "res")], capture_output=True, text=True)
    assert run.returncode == 1
    assert run.stderr.strip().splitlines() == [
        f"analyse: error: video {frames / 'frame_000000.png'}: not a readable image"]


def test_the_python_api_names_a_wrong_argument():
    from pipeline.analysis import analyse_tracks, analyse_video
    from pipeline.frames.video import open_video

    with pytest.raises(TypeError, match=r"analyse_video: fps must be a number > 0 .* '1000'"):
        analyse_video("clip.mp4", fps="1000")
    with pytest.raises(TypeError, match=r"analyse_video: spec must be a RobotSpec .* 'x'"):
        analyse_video("clip.mp4", spec="x")
    with pytest.raises(TypeError, match=r"analyse_tracks: camera must be a CameraCalibration"):
        analyse_tracks("t.csv", fmt="csv", camera="camera.toml")
    with pytest.raises(ValueError, match=r"analyse_tracks: fmt must be one of"):
        analyse_tracks("t.csv", fmt="excel")
    with pytest.raises(TypeError, match=r"open_video: threads must be a whole number >= 1"):
        open_video("clip.mp4", threads=0)


def test_a_result_folder_whose_files_were_edited_is_kept(tmp_path):
    """A file of a result folder the user edited since it was written keeps the folder."""
    import time

    final = tmp_path / "trial"
    with staged_dir(final) as tmp:
        (tmp / "summary.json").write_text("{}")
    assert owned(final)
    time.sleep(0.01)
    (final / "summary.json").write_text('{"my": "notes"}')
    assert not owned(final)
    with pytest.raises(OutputError, match="trial"):
        with staged_dir(final) as tmp:
            (tmp / "summary.json").write_text("{}")
    assert (final / "summary.json").read_text() == '{"my": "notes"}'


def test_no_lock_file_goes_into_an_input_folder(tmp_path, capsys):
    """``analyse frames --out frames``: refused, and the input folder gets no lock file."""
    frames = tmp_path / "frames"
    assert main(["render", str(frames), "--hold-frames", "3", "--flight-frames", "2",
                 "--size", "160x120"]) == 0
    capsys.readouterr()
    before = snapshot(frames)
    assert main([str(frames), "--fps", "1000", "--out", str(frames)]) == 1
    one_line_error(capsys, frames)
    assert snapshot(frames) == before


def test_a_failed_run_keeps_the_earlier_overlay(tmp_path, samples, capsys):
    """An overlay is moved into place only when the analysis succeeds: a run that fails
    (its flight no free fall at --fps 100) leaves the earlier run's overlay as it was."""
    overlay = tmp_path / "ov.mp4"
    assert main([str(samples / "demonstrator.mp4"), "--frames", "0:100", "--out",
                 str(tmp_path / "res"), "--overlay", str(overlay)]) == 0
    first = overlay.read_bytes()
    assert main([str(samples / "demonstrator.mp4"), "--fps", "100", "--out",
                 str(tmp_path / "res"), "--overlay", str(overlay)]) == 1
    capsys.readouterr()
    assert overlay.read_bytes() == first
