"""``analyse VIDEO ...``, ``--manifest`` and ``--tracks``: the main job."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from ..calibrate import GRAVITY
from ..capture import READOUTS
from ..frames.writer import VIEWING_FPS
from .args import EXIT_FAILED, EXIT_OK, Parser, number, path
from .track import StageLines, add_tracking_options, check_overlay, check_points, progress_bar

if TYPE_CHECKING:
    from ..trial import TrialOptions


def parser() -> argparse.ArgumentParser:
    from ..importers import FORMATS          # (pandas: not for the top-level help)

    p = Parser(
        prog="analyse",
        description="Measure the take-off of a spring-driven jumping robot from high-speed "
                    "video: writes DIR/<video stem>/summary.json, timeseries.csv, tracks.csv, "
                    "figures and report.html.")
    p.add_argument("videos", nargs="*", type=path, metavar="VIDEO",
                   help="video files (or folders of numbered images); more than one is a "
                        "batch")
    p.add_argument("--manifest", type=path, default=None, metavar="TRIALS.toml|csv",
                   help="a batch: each trial's video, robot spec, camera file, fps and labels")
    p.add_argument("--robot", type=path, default=None, metavar="ROBOT.toml",
                   help="robot spec (default: the shipped demonstrator)")
    p.add_argument("--camera", type=path, default=None, metavar="CAMERA.toml",
                   help="camera calibration from 'analyse calibrate'")
    p.add_argument("--flight", type=path, default=None, metavar="FLIGHT_CLIP",
                   help="the same jump from a flight camera (120-240 fps, wide): its apex is "
                        "measured and put beside the predicted v^2/2g, the clips aligned by "
                        "the take-off both show (one video; a manifest's trials: flight = "
                        "\"...\")")
    p.add_argument("--flight-camera", type=path, default=None, metavar="C.toml",
                   help="the flight camera's file (analyse calibrate --lens fisheye --plane "
                        "...)")
    p.add_argument("--out", type=path, default=Path("results"), metavar="DIR",
                   help="output folder (default: results)")
    p.add_argument("--jobs", type=_positive_int, default=None, metavar="N",
                   help="batch: trials analysed in parallel, one core each (default: one "
                        "per core)")
    p.add_argument("--scheduler", type=_address, default=None, metavar="ADDRESS",
                   help="batch: run the trials on this Dask distributed scheduler (e.g. "
                        "tcp://host:8786; the workers must see the same paths)")
    p.add_argument("--force", action="store_true",
                   help="batch: analyse again trials whose results are complete and "
                        "whose inputs are unchanged (default: skip them)")
    p.add_argument("--exposure-ms", type=number(0, 1000), default=None,
                   help="exposure time (default: measured from the motion blur)")
    p.add_argument("--rolling-shutter-ms", type=number(0, 1000), default=None, metavar="T",
                   help="the camera's rolling shutter reads a frame's rows over T ms: each "
                        "marker is timed by its row (default: the camera file's, else a "
                        "global shutter)")
    p.add_argument("--readout", choices=READOUTS, default=None,
                   help="the order the rolling shutter reads the rows (default top-down)")
    p.add_argument("--gravity", choices=GRAVITY, default=GRAVITY[0],
                   help="where gravity points: standing (the camera file's roll_deg, else "
                        "the standing robot's B-F axis; the default) or flight (the centre "
                        "of mass's fall in the flight: for a robot that leans or stands on "
                        "a slope)")
    g = p.add_argument_group("tracks digitised by another tool (instead of a video)")
    g.add_argument("--tracks", type=path, default=None, metavar="FILE",
                   help="analyse these tracks: a Tracker export table or .trk project, a "
                        "DLTdv xypts.csv or a CSV of pixel positions (see --format)")
    g.add_argument("--format", choices=FORMATS, default=None, dest="tracks_format",
                   help="what --tracks is: tracker (export table), trk (project), dltdv8 "
                        "(upper-left origin), dltdv7 (lower-left), dlc (DeepLabCut's .csv "
                        "or .h5), csv (pixels)")
    g.add_argument("--names", default=None, metavar="B=NAME,A=NAME,D=NAME,F=NAME",
                   help="the file's names of the joints (default: B, A, D, F)")
    g.add_argument("--height", type=number(1, 1e6, integer=True), default=None, metavar="PX",
                   help="dltdv7: the image height the lower-left origin counts from")
    g.add_argument("--units", choices=("px", "mm", "cm", "m"), default=None,
                   help="the file's length unit (default: found from the robot's link "
                        "length; m and cm are told from pixels, mm read as pixels)")
    g.add_argument("--min-likelihood", type=number(0, 1), default=None, metavar="P",
                   help="dlc: points less likely than this are gaps (default 0.9)")
    add_tracking_options(p)
    return p


def _address(text: str) -> str:
    """A Dask scheduler's address: ``tcp://host:port`` (or another Dask protocol), or
    ``host:port``."""
    if not text.strip() or any(c.isspace() for c in text):
        raise argparse.ArgumentTypeError(f"expected a scheduler's address like "
                                          f"tcp://host:8786, got {text!r}")
    return text


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _options(args) -> "TrialOptions":
    from ..trial import TrialOptions

    return TrialOptions(frames=args.frames, markers=args.markers,
                        marker_diameter_px=args.marker_diameter, exposure_ms=args.exposure_ms,
                        backend=args.backend, allow_gaps=args.allow_gaps, roi=args.roi,
                        rolling_shutter_ms=args.rolling_shutter_ms,
                        marker_colour=args.marker_colour,
                        readout=args.readout, gravity=args.gravity)


def run(argv: Sequence[str]) -> int:
    p = parser()
    args = p.parse_args(argv)
    check_points(p, args)
    if args.readout is not None and args.rolling_shutter_ms is None and args.camera is None:
        p.error("--readout is the order of a rolling shutter's rows: give "
                "--rolling-shutter-ms T with it (or a camera file that gives its readout)")
    if args.tracks is not None and args.rolling_shutter_ms is not None:
        p.error("--rolling-shutter-ms times each marker by its row in the video: use it "
                "with a video, not --tracks")
    if args.flight_camera is not None and args.flight is None:
        p.error("--flight-camera is the file of --flight's camera: give --flight too")
    if args.flight is not None and (args.tracks is not None or args.manifest is not None
                                    or len(args.videos) != 1):
        p.error("--flight is one jump's flight clip: give it with one video (a manifest's "
                "trials give theirs as flight = \"...\")")
    if args.tracks is not None:
        return analyse_imported(args, p)
    if args.tracks_format or args.names or args.height or args.units or \
            args.min_likelihood is not None:
        p.error("--format, --names, --height, --units and --min-likelihood describe "
                "--tracks FILE")
    if args.manifest is not None and args.videos:
        p.error("give either videos or --manifest, not both")
    if args.manifest is None and not args.videos:
        p.error("give a video (or several, or --manifest)")
    if args.manifest is not None or len(args.videos) > 1 or args.scheduler:
        if args.overlay is not None:
            p.error("--overlay writes one video: use it with a single video")
        if args.points is not None:
            p.error("--points gives the markers' positions in one clip: use it with a "
                         "single video")
        return analyse_batch(args)
    from ..trial import Trial

    video = args.videos[0]
    trial = Trial(video, video.stem, robot=args.robot, camera=args.camera, fps=args.fps,
                  points=None if args.points is None else tuple(args.points.items()),
                  points_frame=args.points_frame, flight=args.flight,
                  flight_camera=args.flight_camera)
    check_overlay(args.overlay, [video, args.robot, args.camera, args.flight,
                                 args.flight_camera])
    return analyse_single(trial, _options(args), args.out, overlay=args.overlay,
                          overlay_fps=args.overlay_fps or VIEWING_FPS)


def analyse_imported(args, p: argparse.ArgumentParser) -> int:
    """``analyse --tracks FILE``: the whole analysis from digitised tracks."""
    from ..errors import PipelineError
    from ..importers import parse_names
    from ..trial import Trial

    if args.videos or args.manifest is not None:
        p.error("give either videos or --tracks FILE, not both")
    if args.tracks_format is None:
        from ..importers import FORMATS

        p.error(f"--tracks needs --format ({', '.join(FORMATS)})")
    video_only = [flag for flag, value in (("--overlay", args.overlay), ("--points", args.points),
                                           ("--points-frame", args.points_frame),
                                           ("--roi", args.roi), ("--markers", args.markers),
                                           ("--marker-diameter", args.marker_diameter),
                                           ("--marker-colour", args.marker_colour))
                  if value is not None]
    if video_only or args.frames != (0, None) or args.allow_gaps:
        p.error(f"{(video_only or ['--frames/--allow-gaps'])[0]} is for videos, not "
                     "--tracks")
    if args.min_likelihood is not None and args.tracks_format != "dlc":
        p.error("--min-likelihood is for DeepLabCut's files (--format dlc)")
    try:
        parse_names(args.names)                  # a bad --names is an error before any work
    except PipelineError as exc:
        p.error(f"--names: {exc}")
    trial = Trial(args.tracks, args.tracks.stem, robot=args.robot, camera=args.camera,
                  fps=args.fps, tracks_format=args.tracks_format, names=args.names,
                  units=args.units, height_px=args.height, min_likelihood=args.min_likelihood)
    return analyse_single(trial, _options(args), args.out)


def analyse_single(trial, options, out: Path, *, overlay: Path | None = None,
                   overlay_fps: float = VIEWING_FPS) -> int:
    """One trial (:func:`pipeline.trial.analyse_trial`, with a progress bar for a video),
    then its table on the terminal and its warnings; a failed robot search also leaves the
    picture of its candidates in ``out``."""
    from ..markers.detect import RobotNotFound
    from ..output import locked
    from ..progress import listening
    from ..report.first_frame import explain_search_failure
    from ..report.text import format_result
    from ..trial import analyse_trial

    bar = None if trial.tracks_format else progress_bar(f"tracking {trial.video.name}", None)
    with locked(out, inputs=[trial.video]), listening(StageLines(bar)):
        try:
            result = analyse_trial(trial, options, out, overlay=overlay,
                                   overlay_fps=overlay_fps, decode_threads=2,
                                   progress=None if bar is None else (lambda _: bar.update()))
        except RobotNotFound as exc:
            raise explain_search_failure(exc, out, trial.name) from None
        finally:
            if bar is not None:
                bar.close()
    print(format_result(result.summary, out / trial.name))
    return EXIT_OK


def eta(elapsed_s: float, analysed: int, left: int) -> str:
    """``"  (about 1:05 left)"``: the ``left`` trials at the pace of the ``analysed`` ones so
    far (results reused take no time and do not count); ``""`` with none left or no pace."""
    if left <= 0 or analysed <= 0:
        return ""
    seconds = round(elapsed_s / analysed * left)
    return f"  (about {seconds // 60}:{seconds % 60:02d} left)"


def analyse_batch(args) -> int:
    """The batch path: trials in parallel (or on Dask), batch_summary.csv and the report."""
    from ..batch import run_batch
    from ..manifest import load_manifest, trials_from_videos
    from ..report.text import group_line, trial_line

    if args.manifest is not None:
        trials = load_manifest(args.manifest, defaults={
            "robot": args.robot and args.robot.absolute(),
            "camera": args.camera and args.camera.absolute(), "fps": args.fps})
    else:
        trials = trials_from_videos(args.videos, robot=args.robot, camera=args.camera,
                                    fps=args.fps)
    options = _options(args)
    finished, analysed = [0], [0]
    began = [time.monotonic()]

    def report(outcome) -> None:
        finished[0] += 1
        analysed[0] += not outcome.reused
        line = trial_line(outcome.trial.name, outcome.status, outcome.summary,
                          reused=outcome.reused, error=outcome.error)
        left = eta(time.monotonic() - began[0], analysed[0], len(trials) - finished[0])
        print(f"[{finished[0]}/{len(trials)}] {line}{left}", flush=True)
        for w in outcome.warnings:
            print(f"    warning: {w}", flush=True)

    where = f"on {args.scheduler}" if args.scheduler else \
        f"{min(args.jobs or os.cpu_count() or 1, len(trials))} at a time"

    def started() -> None:
        began[0] = time.monotonic()
        print(f"analysing {len(trials)} trial{'s' if len(trials) != 1 else ''}, {where}",
              flush=True)

    done = run_batch(trials, args.out, options=options, jobs=args.jobs,
                     scheduler=args.scheduler, force=args.force, report=report,
                     started=started)
    for _, g in done.groups.iterrows():
        print(group_line(g))
    failed = sum(o.status == "failed" for o in done.outcomes)
    print(f"wrote {args.out}/batch_summary.csv, batch_groups.csv, batch_report.html"
          + (f"; {failed} of {len(trials)} trials failed" if failed else ""))
    return EXIT_FAILED if failed else EXIT_OK
