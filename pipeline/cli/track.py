"""``analyse track``, and the tracking options every video command shares."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from tqdm import tqdm

from ..frames.writer import VIEWING_FPS
from .args import EXIT_OK, Parser, number, path, points, region


def progress_bar(label: str, total: int | None) -> tqdm:
    """A progress bar of frames on stderr, shown only when it is a terminal."""
    return tqdm(total=total, desc=label, unit=" frames", leave=False, mininterval=0.25,
                disable=not (hasattr(sys.stderr, "isatty") and sys.stderr.isatty()))


class StageLines:
    """The stages of a run on the terminal (stderr, only on a terminal): the tracking's bar
    closes when the next stage begins, and each later stage is a line with the seconds the
    one before it took (:mod:`pipeline.progress`)."""

    def __init__(self, bar: tqdm | None) -> None:
        import time

        self.bar, self.clock = bar, time.perf_counter
        self.shown = hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
        self.since = self.clock()

    def __call__(self, name: str) -> None:
        if name == "tracking":
            return
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        if self.shown:
            now = self.clock()
            print(f"  {name} ({now - self.since:.1f} s since the last stage began)",
                  file=sys.stderr, flush=True)
            self.since = now


def _frame_range(text: str) -> tuple[int, int | None]:
    try:
        a, _, b = text.partition(":")
        start = int(a) if a else 0
        stop = int(b) if b else None
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:STOP frames, got {text!r}") from None
    if start < 0 or (stop is not None and stop <= start):
        raise argparse.ArgumentTypeError(f"bad frame range {text!r}")
    return start, stop


def _polarity(text: str) -> int:
    from ..markers.detect import MARKER_KINDS

    if text not in MARKER_KINDS:
        raise argparse.ArgumentTypeError(f"expected {', '.join(MARKER_KINDS)}")
    return MARKER_KINDS[text]


def _colour(text: str) -> str:
    """A marker colour: a name the program knows, or ``RRGGBB``."""
    from ..markers.colour import COLOURS

    known = text.lower() in COLOURS or (len(text.lstrip("#")) == 6 and all(
        c in "0123456789abcdef" for c in text.lower().lstrip("#")))
    if not known:
        raise argparse.ArgumentTypeError(f"expected one of {', '.join(COLOURS)} or RRGGBB "
                                          f"(hex), got {text!r}")
    return text


def add_tracking_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("video and tracking")
    g.add_argument("--fps", type=number(1, 1e6), default=None,
                   help="capture rate, overriding the container's (e.g. 1000 for a clip "
                        "exported at 30 fps)")
    g.add_argument("--frames", type=_frame_range, default=(0, None), metavar="START:STOP",
                   help="frame range to analyse (0-based, STOP exclusive)")
    g.add_argument("--markers", type=_polarity, default=None, metavar="light|dark|quadrant",
                   help="the markers: light or dark discs, or quadrant (black and white "
                        "quarters) (default: detected)")
    g.add_argument("--marker-diameter", type=number(2, 1000), default=None, metavar="PX",
                   help="marker disc diameter (default: measured)")
    g.add_argument("--marker-colour", type=_colour, default=None, metavar="NAME|RRGGBB",
                   help="a colour video: the markers' colour, e.g. red, green, blue, yellow "
                        "or ff8000 (default: found from the first frame)")
    g.add_argument("--overlay", type=path, default=None, metavar="FILE",
                   help="also write a video with the tracked markers drawn (H.264, to watch "
                        "in a browser or player)")
    g.add_argument("--overlay-fps", type=number(1, 1000), default=None, metavar="FPS",
                   help=f"the rate the overlay plays at (default {VIEWING_FPS:g}: a "
                        "high-speed capture in slow motion)")
    g.add_argument("--backend", choices=("auto", "pyav", "opencv"), default="auto",
                   help="video reader (default: PyAV if installed, else OpenCV)")
    g.add_argument("--points", type=points, default=None, metavar='"B=x,y A=x,y D=x,y F=x,y"',
                   help="the markers' pixel positions in the first frame analysed, instead of "
                        "the automatic search (one video)")
    g.add_argument("--points-frame", type=number(0, 1e9, integer=True), default=None,
                   metavar="N",
                   help="the clip's frame --points are in: a later one than the first "
                        "tracked starts afresh from them there (to go on after a loss)")
    g.add_argument("--roi", type=region, default=None, metavar="x0,y0,x1,y1",
                   help="search for the robot only in this region of the first frame (px)")
    g.add_argument("--allow-gaps", action="store_true",
                   help="a folder of images whose numbering skips frames: the numbers are the "
                        "capture's frame numbers (missing frames become gaps in the tracks)")


def check_points(p: argparse.ArgumentParser, args) -> None:
    """``--points-frame`` says which frame ``--points`` are in: it needs them; an overlay's
    rate needs the overlay."""
    if args.points_frame is not None and args.points is None:
        p.error("--points-frame says which frame --points are in: give --points too")
    if args.overlay_fps is not None and args.overlay is None:
        p.error("--overlay-fps is the rate of the --overlay video: give --overlay too")


OVERLAY_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v")


def check_overlay(overlay: Path | None, inputs) -> None:
    """``--overlay FILE``: a video file's name (by its suffix) that is none of the run's
    ``inputs``; an error before any work, else nothing."""
    from ..errors import PipelineError
    from ..output import check_paths

    if overlay is None:
        return
    if overlay.suffix.lower() not in OVERLAY_SUFFIXES:
        raise PipelineError(f"--overlay {overlay}: an overlay is a video file: give a name "
                            f"ending in {', '.join(OVERLAY_SUFFIXES)}")
    check_paths([overlay], inputs)


def run_tracking(video: Path, args):
    """Track ``video`` on its true clock (:func:`pipeline.analysis.track_video`) with the
    options of :func:`add_tracking_options`."""
    from ..analysis import track_video
    from ..markers.detect import RobotNotFound
    from ..report.first_frame import explain_search_failure

    bar = progress_bar(f"tracking {video.name}", None)
    try:
        return track_video(video, fps=args.fps, backend=args.backend, polarity=args.markers,
                           marker_diameter_px=args.marker_diameter, frames=args.frames,
                           overlay=args.overlay, overlay_fps=args.overlay_fps or VIEWING_FPS,
                           progress=lambda _: bar.update(),
                           allow_gaps=args.allow_gaps, points=args.points,
                           points_frame=args.points_frame, roi=args.roi,
                           marker_colour=args.marker_colour).tracks
    except RobotNotFound as exc:
        raise explain_search_failure(exc, args.out, video.stem) from None
    finally:
        bar.close()


def parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="analyse track",
        description="Track the joint markers B, A, D, F in a video and write "
                    "DIR/<stem>/tracks.csv (frame, t_s, marker, x_px, y_px, detected, quality).")
    p.add_argument("video", type=path, metavar="VIDEO", help="video file or folder of images")
    p.add_argument("--out", type=path, default=Path("results"), metavar="DIR",
                   help="output folder (default: results)")
    p.add_argument("--preview", action="store_true",
                   help="only search the first frame analysed and write DIR/<stem>.first_frame"
                        ".png: the round blobs numbered with their positions, --roi drawn, the "
                        "robot's markers named where found (nothing is tracked)")
    add_tracking_options(p)
    return p


def preview(video: Path, args) -> int:
    """``analyse track VIDEO --preview``: the search of the first frame analysed, drawn."""
    from ..frames.video import open_video
    from ..markers.detect import RobotNotFound
    from ..report.first_frame import (explain_search_failure, preview_picture,
                                      write_search_picture)
    from ..tracking import Tracking

    from .. import columns as col
    from ..errors import TrackingError

    points = args.points and {k.upper() if k.upper() in col.JOINTS else k: v
                              for k, v in args.points.items()}
    if points is not None and set(points) != set(col.JOINTS):
        raise TrackingError(f"--points names {', '.join(sorted(points))}, but tracking without "
                            "a robot spec follows the rhombus's markers B, A, D, F: give each "
                            "of those once")
    with open_video(video, fps=args.fps, backend=args.backend,
                    allow_gaps=args.allow_gaps) as src:
        try:
            tracking = Tracking(src, polarity=args.markers,
                                marker_diameter_px=args.marker_diameter, start=args.frames[0],
                                stop=args.frames[1], points=points, roi=args.roi,
                                points_frame=args.points_frame,
                                marker_colour=args.marker_colour)
        except RobotNotFound as exc:
            raise explain_search_failure(exc, args.out, video.stem) from None
        picture = write_search_picture(preview_picture(tracking.first_frame,
                                                       tracking.detection, args.roi),
                                       args.out, video.stem)
    where = ", ".join(f"{name} {x:.1f},{y:.1f}" for name, (x, y)
                      in zip("BADF", tracking.start_positions))
    print(f"{video}: frame {args.frames[0]}: the robot's markers at {where} (px); "
          f"wrote {picture}")
    return EXIT_OK


def run(argv: Sequence[str]) -> int:
    from ..columns import on_video_clock
    from ..output import check_files, check_paths, staged_files

    p = parser()
    args = p.parse_args(argv)
    check_points(p, args)
    if args.preview and args.overlay is not None:
        p.error("--preview tracks nothing: leave out --overlay")
    if args.preview and args.points_frame not in (None, args.frames[0]):
        p.error("--preview searches the first frame analysed: --points-frame would be "
                "another (use --frames N: to preview frame N)")
    if args.preview:
        check_paths([args.out / f"{args.video.stem}.first_frame.png"], [args.video])
        return preview(args.video, args)
    folder = args.out / args.video.stem
    check_overlay(args.overlay, [args.video])
    check_paths([folder / "tracks.csv", folder], [args.video, args.overlay])
    if folder.is_dir():
        check_files(folder, ["tracks.csv"])
    tracks = run_tracking(args.video, args)
    with staged_files(folder, ["tracks.csv"]) as tmp:
        on_video_clock(tracks.table, args.frames[0], tracks.fps).to_csv(tmp / "tracks.csv",
                                                                        index=False)
    from ..markers.detect import kind_of

    detected = tracks.table["detected"].to_numpy().reshape(-1, 4).sum(axis=0)
    print(f"{args.video}: {tracks.n_frames} frames at {tracks.fps:g} fps, markers "
          f"{kind_of(tracks.polarity)} {2 * tracks.marker_radius_px:.1f} px; "
          "detected " + ", ".join(f"{j} {n}" for j, n in zip("BADF", detected)))
    for name, frame in tracks.lost.items():
        print(f"  marker {name} lost for good at frame {frame}")
    print(f"wrote {folder / 'tracks.csv'}")
    return EXIT_OK
