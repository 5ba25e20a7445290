"""Command line: a thin shell over the library. ``main(argv) -> exit code``.

    analyse VIDEO [VIDEO ...] [--robot R.toml] [--camera C.toml] [--fps F] [--out DIR]

    analyse simulate [--robot R.toml] [--charged-angle DEG] [--out DIR]
    analyse render OUT.mp4 [options]
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import logging
import math
import os
import signal
import sys
import warnings
from pathlib import Path
from typing import Callable, Sequence

from tqdm import tqdm

from . import __version__
from .cliargs import Parser, number, one_line, points, region
from .importers import FORMATS
from .errors import PipelineError, PipelineWarning

log = logging.getLogger("pipeline")

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

DEFAULT_CHARGED_ANGLE_DEG = 25.0


# -- simulate ------------------------------------------------------------------------------
def _simulate_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="analyse simulate",
        description="Simulate the acceleration phase of a robot spec with the linkage model and "
                    "print the take-off state and energy breakdown.")
    p.add_argument("--robot", type=Path, default=None,
                   help="robot spec TOML (default: the shipped demonstrator)")
    p.add_argument("--charged-angle", type=number(0, 180, low_open=True, high_open=True),
                   default=DEFAULT_CHARGED_ANGLE_DEG, metavar="DEG",
                   help="knee angle at release in degrees (default: %(default)s)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="also write simulate.json, timeseries.csv and PNG plots into DIR")
    return p


def cmd_simulate(argv: Sequence[str]) -> int:
    from .model.linkage import simulate
    from .output import staged_files
    from .report.figures import energy_breakdown_figure, model_kinematics_figure
    from .report.text import format_simulation
    from .robot import load_robot
    from .summary import simulation_summary

    args = _simulate_parser().parse_args(argv)
    spec = load_robot(args.robot)
    if not 0.0 < args.charged_angle < spec.natural_angle_deg:
        raise PipelineError(f"--charged-angle must be between 0 and the natural angle "
                            f"{spec.natural_angle_deg:g}° of robot spec {spec.source}, got "
                            f"{args.charged_angle:g}")
    result = simulate(spec, charged_angle_rad=math.radians(args.charged_angle))
    if not result.took_off:
        raise PipelineError(f"robot spec {spec.source}: {result.reason}")
    summary = simulation_summary(spec, result)
    print(format_simulation(summary, spec.natural_angle_deg))
    if args.out is not None:
        with staged_files(args.out) as tmp:
            (tmp / "simulate.json").write_text(json.dumps(summary, indent=2) + "\n")
            result.timeseries.to_csv(tmp / "timeseries.csv", index=False)
            title = f"{spec.name}, charged to {args.charged_angle:g}°"
            model_kinematics_figure(result.timeseries, title=title).savefig(
                tmp / "kinematics.png", dpi=120)
            energy_breakdown_figure(result.timeseries, result.stored_energy_J,
                                    title=title).savefig(tmp / "energy.png", dpi=120)
        print(f"wrote simulate.json, timeseries.csv, kinematics.png, energy.png to {args.out}")
    return EXIT_OK


# -- render --------------------------------------------------------------------------------
def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if w < 64 or h < 64:
        raise argparse.ArgumentTypeError(f"image size must be at least 64x64, got {text!r}")
    return w, h


def _pattern(text: str) -> tuple[int, int]:
    try:
        c, r = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected COLSxROWS, got {text!r}") from None
    if c < 2 or r < 2:
        raise argparse.ArgumentTypeError(f"a pattern needs at least 2x2 inner corners, got {text!r}")
    return c, r


@dataclasses.dataclass(frozen=True)
class Target:
    """A calibration target from ``--pattern``: its kind and its size (columns, rows)."""

    kind: str
    size: tuple[int, int]


def _target(text: str) -> Target:
    kind, _, size = text.rpartition(":")
    kind = kind.lower() or "checkerboard"
    if kind not in ("checkerboard", "circles", "acircles"):
        raise argparse.ArgumentTypeError(f"expected COLSxROWS, circles:COLSxROWS or "
                                         f"acircles:COLSxROWS, got {text!r}")
    return Target(kind, _pattern(size))


def _render_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="analyse render",
        description="Render synthetic high-speed footage of a trial from the linkage model, with "
                    "exact ground truth (<stem>.truth.csv, <stem>.truth.json, <stem>.robot.toml).")
    p.add_argument("out", type=Path, metavar="OUT",
                   help="video file (.mp4/.avi/.mov, .mkv lossless) or a folder for PNG frames")
    p.add_argument("--robot", type=Path, default=None, help="robot spec TOML (default: demonstrator)")
    p.add_argument("--charged-angle", type=number(0, 180, low_open=True, high_open=True),
                   default=DEFAULT_CHARGED_ANGLE_DEG, metavar="DEG")
    g = p.add_argument_group("trial")
    g.add_argument("--hold-frames", type=number(1, 100_000, integer=True), default=30,
                   help="static frames before release")
    g.add_argument("--release-phase", type=number(0, 1, high_open=True), default=0.37,
                   help="release instant within its frame, in [0, 1) (default %(default)s)")
    g.add_argument("--flight-frames", type=number(0, 100_000, integer=True), default=80,
                   help="frames after take-off")
    g.add_argument("--frames", type=number(2, 1_000_000, integer=True), default=None,
                   help="total frames (overrides the above)")
    g = p.add_argument_group("camera and sensor")
    g.add_argument("--size", type=_size, default=(640, 480), metavar="WxH")
    g.add_argument("--scale", type=number(0, 1e6, low_open=True), default=None, metavar="PX_PER_M",
                   help="pixels per metre in the marker plane (default: 0.94 x image height)")
    g.add_argument("--focal-px", type=number(0, 1e7, low_open=True), default=None, help="focal length in pixels")
    g.add_argument("--roll", type=number(-180, 180), default=0.0, metavar="DEG", help="camera roll")
    g.add_argument("--k1", type=number(-10, 10), default=0.0, help="radial distortion k1")
    g.add_argument("--k2", type=number(-10, 10), default=0.0, help="radial distortion k2")
    g.add_argument("--fps", type=number(1, 1e6), default=1000.0, help="capture rate (default %(default)s)")
    g.add_argument("--container-fps", type=number(1, 1e6), default=None,
                   help="frame rate written in the file (e.g. 30 for a playback-rate export)")
    g.add_argument("--exposure-ms", type=number(0, 1000), default=1.0,
                   help="exposure time; 0 renders without motion blur (default %(default)s)")
    g.add_argument("--noise", type=number(0, 255), default=2.0, help="sensor noise sigma, grey levels")
    g.add_argument("--colour", action="store_true", help="BGR colour instead of grey")
    g.add_argument("--bit-depth", type=number(8, 16, integer=True), default=8, metavar="BITS",
                   help="significant bits of the grey levels (above 8: 16-bit TIFFs, or FFV1 "
                        "in .mkv; default 8)")
    g = p.add_argument_group("scene")
    g.add_argument("--marker-diameter", type=number(2, 1000), default=12.0, metavar="PX")
    g.add_argument("--dark-markers", action="store_true", help="dark discs on light backings")
    g.add_argument("--backing-ratio", type=number(0, 20), default=2.0, metavar="RATIO",
                   help="backing disc diameter / marker diameter; 1 or less: no backing, the "
                        "markers sit on their links (default %(default)s)")
    g.add_argument("--link-level", type=number(-1, 1), default=-0.385, metavar="LEVEL",
                   help="the links' level from the background's (0) to the markers' (1); "
                        "negative: away from the markers (default %(default)s)")
    g.add_argument("--link-width", type=number(0, 3), default=0.4, metavar="RATIO",
                   help="link width / marker diameter (default %(default)s)")
    g.add_argument("--no-body", action="store_true",
                   help="no casing above the body joint and no plate under the foot")
    g.add_argument("--ground-line", action="store_true",
                   help="the foot marker on a bright ground line (instead of a plate)")
    g.add_argument("--flicker", type=number(0, 1, high_open=True), default=0.0,
                   metavar="AMPLITUDE",
                   help="mains flicker, relative brightness amplitude in [0, 1) (default 0)")
    g.add_argument("--flicker-hz", type=number(0, 1e5, low_open=True), default=100.0,
                   help="mains flicker frequency (default %(default)s)")
    g.add_argument("--plain-background", action="store_true", help="no background texture")
    g.add_argument("--lighting", type=number(0, 1), default=0.3,
                   help="uneven lighting, relative peak-to-peak (default %(default)s)")
    g.add_argument("--reflection", action="store_true", help="add a bright reflection spot")
    g.add_argument("--timestamp", action="store_true", help="add a timestamp overlay")
    g = p.add_argument_group("checkerboards")
    g.add_argument("--checkerboards", type=number(0, 1000, integer=True), default=0, metavar="N",
                   help="also render N checkerboard images into <stem>_checkerboards/")
    g.add_argument("--pattern", type=_pattern, default=(9, 6), metavar="COLSxROWS",
                   help="inner corners of the checkerboard (default 9x6)")
    g.add_argument("--square-mm", type=number(0, 1e4, low_open=True), default=25.0)
    g = p.add_argument_group("encoding")
    g.add_argument("--codec", choices=("auto", "x264", "mp4v", "MJPG", "FFV1"), default="auto",
                   help="auto: H.264 through PyAV for .mp4 when installed, else MPEG-4")
    g.add_argument("--crf", type=number(0, 51, integer=True), default=10,
                   help="H.264 constant quality, lower is better (default %(default)s)")
    p.add_argument("--seed", type=number(0, 2**32 - 1, integer=True), default=0)
    return p


def cmd_render(argv: Sequence[str]) -> int:
    from .render import Scene, Sensor, default_camera, render_checkerboards, render_trial
    from .robot import load_robot

    args = _render_parser().parse_args(argv)
    if args.exposure_ms > 1e3 / args.fps * (1 + 1e-9):
        raise PipelineError(f"--exposure-ms {args.exposure_ms:g} is longer than the frame "
                            f"interval ({1e3 / args.fps:g} ms at --fps {args.fps:g})")
    spec = load_robot(args.robot)
    w, h = args.size
    kw = {} if args.focal_px is None else {"focal_px": args.focal_px}
    try:
        camera = default_camera(w, h, scale_px_per_m=args.scale, k1=args.k1, k2=args.k2,
                                roll_deg=args.roll, **kw)
        sensor = Sensor(fps=args.fps, container_fps=args.container_fps,
                        exposure_s=args.exposure_ms * 1e-3, noise_sigma=args.noise,
                        colour=args.colour, bit_depth=args.bit_depth)
        scene = Scene(marker_diameter_px=args.marker_diameter, light_markers=not args.dark_markers,
                      backing_ratio=args.backing_ratio, link_level=args.link_level,
                      link_width_ratio=args.link_width, body_parts=not args.no_body,
                      ground="line" if args.ground_line else "plate",
                      flicker_amplitude=args.flicker, flicker_hz=args.flicker_hz,
                      textured_background=not args.plain_background,
                      uneven_lighting=args.lighting, reflection_spot=args.reflection,
                      timestamp=args.timestamp)
        truth = render_trial(spec, args.out, camera=camera, sensor=sensor, scene=scene,
                             charged_angle_rad=math.radians(args.charged_angle),
                             hold_frames=args.hold_frames, release_phase=args.release_phase,
                             flight_frames=args.flight_frames, n_frames=args.frames,
                             seed=args.seed, codec=args.codec, crf=args.crf)
    except ValueError as exc:
        raise PipelineError(str(exc)) from None
    line = f"wrote {args.out} ({truth['frames']} frames, {w}x{h}) with its truth"
    if truth["took_off"]:
        to = truth["takeoff"]
        line += (f"; release {truth['release_time_s'] * 1e3:.2f} ms, take-off "
                 f"{to['time_s'] * 1e3:.2f} ms at {to['knee_angle_deg']:.1f}°, "
                 f"{to['com_vertical_velocity_mps']:.3f} m/s")
    else:
        line += f"; {truth['no_takeoff_reason']}"
    print(line)
    if args.checkerboards:
        folder = args.out.parent / f"{args.out.stem}_checkerboards"
        boards = render_checkerboards(camera, folder, n_images=args.checkerboards,
                                      pattern=args.pattern, square_m=args.square_mm * 1e-3,
                                      noise_sigma=args.noise, seed=args.seed)
        print(f"wrote {len(boards.paths)} checkerboard images to {folder}")
    return EXIT_OK


# -- track ---------------------------------------------------------------------------------
def progress_bar(label: str, total: int | None) -> tqdm:
    """A progress bar of frames on stderr, shown only when it is a terminal."""
    return tqdm(total=total, desc=label, unit=" frames", leave=False, mininterval=0.25,
                disable=not (hasattr(sys.stderr, "isatty") and sys.stderr.isatty()))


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
    table = {"light": 1, "dark": -1}
    if text not in table:
        raise argparse.ArgumentTypeError("expected light or dark")
    return table[text]


def add_tracking_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("video and tracking")
    g.add_argument("--fps", type=number(1, 1e6), default=None,
                   help="capture rate, overriding the container's (e.g. 1000 for a clip "
                        "exported at 30 fps)")
    g.add_argument("--frames", type=_frame_range, default=(0, None), metavar="START:STOP",
                   help="frame range to analyse (0-based, STOP exclusive)")
    g.add_argument("--markers", type=_polarity, default=None, metavar="light|dark",
                   help="marker polarity (default: detected)")
    g.add_argument("--marker-diameter", type=number(2, 1000), default=None, metavar="PX",
                   help="marker disc diameter (default: measured)")
    g.add_argument("--overlay", type=Path, default=None, metavar="FILE",
                   help="also write a video with the tracked markers drawn")
    g.add_argument("--backend", choices=("auto", "pyav", "opencv"), default="auto",
                   help="video reader (default: PyAV if installed, else OpenCV)")
    g.add_argument("--points", type=points, default=None, metavar='"B=x,y A=x,y D=x,y F=x,y"',
                   help="the markers' pixel positions in the first frame analysed, instead of "
                        "the automatic search (one video)")
    g.add_argument("--roi", type=region, default=None, metavar="x0,y0,x1,y1",
                   help="search for the robot only in this region of the first frame (px)")
    g.add_argument("--allow-gaps", action="store_true",
                   help="a folder of images whose numbering skips frames: the numbers are the "
                        "capture's frame numbers (missing frames become gaps in the tracks)")


def run_tracking(video: Path, args):
    """Open ``video`` and track it with the options of :func:`add_tracking_options`."""
    from .markers import RobotNotFound
    from .report.first_frame import explain_search_failure
    from .tracking import Tracking
    from .video import open_video
    from .watchers import Overlay

    start, stop = args.frames
    with open_video(video, fps=args.fps, backend=args.backend,
                    allow_gaps=args.allow_gaps) as src:
        src.check_frame_rate()
        total = (stop or src.claimed_frames or 0) - start or None
        bar = progress_bar(f"tracking {video.name}", total)
        try:
            tracking = Tracking(src, polarity=args.markers,
                                marker_diameter_px=args.marker_diameter, start=start,
                                stop=stop, points=args.points, roi=args.roi)
            consumers = [lambda row: bar.update()]
            if args.overlay is None:
                return tracking.run(*consumers)
            with Overlay(args.overlay, tracking) as overlay:
                return tracking.run(overlay, *consumers)
        except RobotNotFound as exc:
            raise explain_search_failure(exc, args.out, video.stem) from None
        finally:
            bar.close()


def _track_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="analyse track",
        description="Track the joint markers B, A, D, F in a video and write "
                    "DIR/<stem>/tracks.csv (frame, t_s, marker, x_px, y_px, detected, quality).")
    p.add_argument("video", type=Path, metavar="VIDEO", help="video file or folder of images")
    p.add_argument("--out", type=Path, default=Path("results"), metavar="DIR",
                   help="output folder (default: results)")
    add_tracking_options(p)
    return p


def cmd_track(argv: Sequence[str]) -> int:
    from .columns import on_video_clock
    from .output import staged_files

    args = _track_parser().parse_args(argv)
    tracks = run_tracking(args.video, args)
    folder = args.out / args.video.stem
    with staged_files(folder) as tmp:
        on_video_clock(tracks.table, args.frames[0], tracks.fps).to_csv(tmp / "tracks.csv",
                                                                        index=False)
    detected = tracks.table["detected"].to_numpy().reshape(-1, 4).sum(axis=0)
    print(f"{args.video}: {tracks.n_frames} frames at {tracks.fps:g} fps, markers "
          f"{'light' if tracks.polarity > 0 else 'dark'} {2 * tracks.marker_radius_px:.1f} px; "
          "detected " + ", ".join(f"{j} {n}" for j, n in zip("BADF", detected)))
    for name, frame in tracks.lost.items():
        print(f"  marker {name} lost for good at frame {frame}")
    print(f"wrote {folder / 'tracks.csv'}")
    return EXIT_OK


# -- calibrate -----------------------------------------------------------------------------
def _calibrate_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="analyse calibrate",
        description="Camera intrinsics and lens distortion from photos of a checkerboard or a "
                    "circle grid; writes a camera TOML for analyse --camera.")
    p.add_argument("images", nargs="+", type=Path, metavar="IMAGE")
    p.add_argument("--pattern", type=_target, required=True, metavar="[circles:|acircles:]COLSxROWS",
                   help="a checkerboard's inner corners (9x6), or a symmetric (circles:7x5) or "
                        "asymmetric (acircles:4x11) circle grid's circles")
    p.add_argument("--square-mm", type=number(0, 1e4, low_open=True), default=None,
                   help="checkerboard: square size in mm")
    p.add_argument("--spacing-mm", type=number(0, 1e4, low_open=True), default=None,
                   help="circle grid: distance between neighbouring centres in a row, in mm")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="CAMERA.toml")
    p.add_argument("--full-distortion", action="store_true",
                   help="fit k1, k2, p1, p2, k3 (default: radial k1, k2)")
    p.add_argument("--drop-worst", type=number(0, 1000, integer=True), default=0, metavar="N",
                   help="leave out the N views with the largest reprojection error and "
                        "calibrate again")
    p.add_argument("--plane", type=Path, default=None, metavar="PLANE_IMAGE",
                   help="a photo of the target lying flat in the robot's plane of motion, taken "
                        "with the trials' camera set-up: the camera file then holds the plane's "
                        "pose, and each tracked point is met with that plane (exact for a "
                        "camera not square to it)")
    p.add_argument("--scale-m-per-px", type=number(0, 1e3, low_open=True), default=None,
                   help="also record the marker-plane scale (else the robot's link length "
                        "gives it per video)")
    p.add_argument("--roll", type=number(-180, 180), default=None, metavar="DEG",
                   help="also record the camera roll (else the robot's B-F axis gives it)")
    return p


def cmd_calibrate(argv: Sequence[str]) -> int:
    import numpy as np

    from .calibrate import calibrate_camera, outlier_views, plane_pose
    from .output import staged_files

    parser = _calibrate_parser()
    args = parser.parse_args(argv)
    board = args.pattern.kind == "checkerboard"
    size_mm = args.square_mm if board else args.spacing_mm
    if size_mm is None or (args.spacing_mm if board else args.square_mm) is not None:
        parser.error("a checkerboard needs --square-mm" if board else
                     "a circle grid needs --spacing-mm")
    cam, boards = calibrate_camera(args.images, pattern=args.pattern.size,
                                   square_m=size_mm * 1e-3, kind=args.pattern.kind,
                                   full_distortion=args.full_distortion,
                                   drop_worst=int(args.drop_worst))
    if args.plane is not None and args.scale_m_per_px is not None:
        parser.error("--plane gives the scale; leave out --scale-m-per-px")
    cam = dataclasses.replace(cam, scale_m_per_px=args.scale_m_per_px, roll_deg=args.roll)
    if args.plane is not None:
        cam = plane_pose(cam, args.plane, kind=args.pattern.kind, pattern=args.pattern.size,
                         square_m=size_mm * 1e-3)
    with staged_files(args.output.parent, named=True) as tmp:
        (tmp / args.output.name).write_text(cam.to_toml())
    missing = [b.path.name for b in boards if not b.found]
    k = cam.distortion
    print(f"calibrated from {cam.boards_used} of {len(boards)} images "
          f"({cam.width_px}x{cam.height_px}): RMS reprojection error "
          f"{cam.rms_reprojection_px:.3f} px")
    print(f"  focal length {cam.matrix[0, 0]:.1f} x {cam.matrix[1, 1]:.1f} px, principal point "
          f"({cam.matrix[0, 2]:.1f}, {cam.matrix[1, 2]:.1f}), k1 {k[0]:.4f}, k2 {k[1]:.4f}")
    if missing:
        print(f"  no board found in: {', '.join(missing)}")
    views = [b for b in boards if b.found and not b.dropped]
    worst = max(views, key=lambda b: b.rms_px)
    print(f"  worst view {worst.path.name}: {worst.rms_px:.3f} px (median "
          f"{np.median([b.rms_px for b in views]):.3f} px)")
    far = outlier_views(boards)
    if far and not args.drop_worst:
        print(f"  far above the rest: {', '.join(f'{b.path.name} {b.rms_px:.2f} px' for b in far)}"
              f" (--drop-worst {len(far)} leaves them out)")
    if args.drop_worst:
        print(f"  left out: {', '.join(b.path.name for b in boards if b.dropped)}")
    if cam.has_plane:
        import cv2

        normal = cv2.Rodrigues(np.asarray(cam.plane_rvec))[0][:, 2]
        print(f"  marker plane from {args.plane.name}: {np.linalg.norm(cam.plane_tvec):.3f} m "
              f"away, {np.degrees(np.arccos(min(abs(normal[2]), 1.0))):.1f}° from square-on")
    print(f"wrote {args.output}")
    return EXIT_OK


# -- analysing -----------------------------------------------------------------------------
def _analyse_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="analyse",
        description="Measure the take-off of a spring-driven jumping robot from high-speed "
                    "video: writes DIR/<video stem>/summary.json, timeseries.csv, tracks.csv, "
                    "figures and report.html.")
    p.add_argument("videos", nargs="*", type=Path, metavar="VIDEO",
                   help="video files (or folders of numbered images); more than one is a "
                        "batch")
    p.add_argument("--manifest", type=Path, default=None, metavar="TRIALS.toml|csv",
                   help="a batch: each trial's video, robot spec, camera file, fps and labels")
    p.add_argument("--robot", type=Path, default=None, metavar="ROBOT.toml",
                   help="robot spec (default: the shipped demonstrator)")
    p.add_argument("--camera", type=Path, default=None, metavar="CAMERA.toml",
                   help="camera calibration from 'analyse calibrate'")
    p.add_argument("--out", type=Path, default=Path("results"), metavar="DIR",
                   help="output folder (default: results)")
    p.add_argument("--jobs", type=_positive_int, default=None, metavar="N",
                   help="batch: trials analysed in parallel, one core each (default: one "
                        "per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="batch: run the trials on this Dask distributed scheduler (e.g. "
                        "tcp://host:8786; the workers must see the same paths)")
    p.add_argument("--force", action="store_true",
                   help="batch: analyse again trials whose results are complete and "
                        "whose inputs are unchanged (default: skip them)")
    p.add_argument("--exposure-ms", type=number(0, 1000), default=None,
                   help="exposure time (default: measured from the motion blur)")
    g = p.add_argument_group("tracks digitised by another tool (instead of a video)")
    g.add_argument("--tracks", type=Path, default=None, metavar="FILE",
                   help="analyse these tracks: a Tracker export table or .trk project, a "
                        "DLTdv xypts.csv or a CSV of pixel positions (see --format)")
    g.add_argument("--format", choices=FORMATS, default=None, dest="tracks_format",
                   help="what --tracks is: tracker (export table), trk (project), dltdv8 "
                        "(upper-left origin), dltdv7 (lower-left), csv (pixels)")
    g.add_argument("--names", default=None, metavar="B=NAME,A=NAME,D=NAME,F=NAME",
                   help="the file's names of the joints (default: B, A, D, F)")
    g.add_argument("--height", type=number(1, 1e6, integer=True), default=None, metavar="PX",
                   help="dltdv7: the image height the lower-left origin counts from")
    add_tracking_options(p)
    return p


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def analyse_one(video: Path, args, spec, camera, *, show_progress: bool = True):
    """Analyse one video and write its outputs; returns the summary."""
    from .analysis import analyse_video
    from .markers import RobotNotFound
    from .output import check_replaceable
    from .report.first_frame import explain_search_failure
    from .report.trial import trial_images, write_trial

    start, stop = args.frames
    check_replaceable(args.out / video.stem, inputs=[video, args.robot, args.camera,
                                                      args.overlay])
    new_overlay = args.overlay is not None and not args.overlay.exists()
    bar = progress_bar(f"tracking {video.name}", None) if show_progress else None
    try:
        result = analyse_video(video, spec=spec, camera=camera, fps=args.fps,
                               backend=args.backend, polarity=args.markers,
                               marker_diameter_px=args.marker_diameter, frames=(start, stop),
                               exposure_s=None if args.exposure_ms is None
                               else args.exposure_ms * 1e-3, overlay=args.overlay,
                               progress=None if bar is None else (lambda _: bar.update()),
                               allow_gaps=args.allow_gaps, points=args.points,
                               roi=args.roi, draw=functools.partial(
                                   trial_images, backend=args.backend, offset=start))
        images = result.images
        if images is None:
            images = trial_images(result, backend=args.backend, offset=start)
        folder = write_trial(result, args.out, images=images)
    except RobotNotFound as exc:
        if new_overlay:
            args.overlay.unlink(missing_ok=True)
        raise explain_search_failure(exc, args.out, video.stem) from None
    except BaseException:
        if new_overlay:          # a failed run leaves no overlay of its own behind
            args.overlay.unlink(missing_ok=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    return result.summary, folder


def cmd_analyse(argv: Sequence[str]) -> int:
    from .calibrate import load_camera
    from .output import locked
    from .robot import load_robot

    parser = _analyse_parser()
    args = parser.parse_args(argv)
    if args.tracks is not None:
        return analyse_imported(args, parser)
    if args.tracks_format or args.names or args.height:
        parser.error("--format, --names and --height describe --tracks FILE")
    if args.manifest is not None and args.videos:
        parser.error("give either videos or --manifest, not both")
    if args.manifest is None and not args.videos:
        parser.error("give a video (or several, or --manifest)")
    if args.manifest is not None or len(args.videos) > 1 or args.scheduler:
        if args.overlay is not None:
            parser.error("--overlay writes one video: use it with a single video")
        if args.points is not None:
            parser.error("--points gives the markers' positions in one clip: use it with a "
                         "single video")
        return analyse_batch(args)
    spec = load_robot(args.robot)
    camera = load_camera(args.camera) if args.camera is not None else None
    with locked(args.out):
        summary, folder = analyse_one(args.videos[0], args, spec, camera)
    from .report.text import format_result

    print(format_result(summary, folder))
    return EXIT_OK


def analyse_imported(args, parser) -> int:
    """``analyse --tracks FILE``: the whole analysis from digitised tracks."""
    from .analysis import analyse_tracks
    from .calibrate import load_camera
    from .importers import parse_names
    from .output import check_replaceable, locked
    from .report.trial import trial_images, write_trial
    from .robot import load_robot

    if args.videos or args.manifest is not None:
        parser.error("give either videos or --tracks FILE, not both")
    if args.tracks_format is None:
        parser.error(f"--tracks needs --format ({', '.join(FORMATS)})")
    video_only = [flag for flag, value in (("--overlay", args.overlay), ("--points", args.points),
                                           ("--roi", args.roi), ("--markers", args.markers),
                                           ("--marker-diameter", args.marker_diameter))
                  if value is not None]
    if video_only or args.frames != (0, None) or args.allow_gaps:
        parser.error(f"{(video_only or ['--frames/--allow-gaps'])[0]} is for videos, not "
                     "--tracks")
    spec = load_robot(args.robot)
    camera = load_camera(args.camera) if args.camera is not None else None
    with locked(args.out):
        check_replaceable(args.out / args.tracks.stem, inputs=[args.tracks, args.robot,
                                                               args.camera])
        result = analyse_tracks(args.tracks, spec=spec, fmt=args.tracks_format,
                                names=parse_names(args.names), camera=camera, fps=args.fps,
                                height_px=args.height,
                                exposure_s=None if args.exposure_ms is None
                                else args.exposure_ms * 1e-3)
        folder = write_trial(result, args.out, images=trial_images(result, offset=0))
    from .report.text import format_result

    print(format_result(result.summary, folder))
    return EXIT_OK


def analyse_batch(args) -> int:
    """The batch path: trials in parallel (or on Dask), batch_summary.csv and the report."""
    from .batch import TrialOptions, load_manifest, run_batch, trials_from_videos
    from .output import locked
    from .report.batch import write_batch
    from .report.text import group_line, trial_line

    if args.manifest is not None:
        trials = load_manifest(args.manifest, defaults={
            "robot": args.robot and args.robot.absolute(),
            "camera": args.camera and args.camera.absolute(), "fps": args.fps})
    else:
        trials = trials_from_videos(args.videos, robot=args.robot, camera=args.camera,
                                    fps=args.fps)
    options = TrialOptions(frames=args.frames, markers=args.markers,
                           marker_diameter_px=args.marker_diameter,
                           exposure_ms=args.exposure_ms, backend=args.backend,
                           allow_gaps=args.allow_gaps, roi=args.roi)
    finished = [0]

    def report(outcome) -> None:
        finished[0] += 1
        line = trial_line(outcome.trial.name, outcome.status, outcome.summary,
                          reused=outcome.reused, error=outcome.error)
        print(f"[{finished[0]}/{len(trials)}] {line}", flush=True)
        for w in outcome.warnings:
            print(f"    warning: {w}", flush=True)

    where = f"on {args.scheduler}" if args.scheduler else \
        f"{min(args.jobs or os.cpu_count() or 1, len(trials))} at a time"
    with locked(args.out):
        print(f"analysing {len(trials)} trial{'s' if len(trials) != 1 else ''}, {where}",
              flush=True)
        outcomes = run_batch(trials, args.out, options=options, jobs=args.jobs,
                             scheduler=args.scheduler, force=args.force, report=report)
        _, groups = write_batch(outcomes, args.out)
    for _, g in groups.iterrows():
        print(group_line(g))
    failed = sum(o.status != "ok" for o in outcomes)
    print(f"wrote {args.out}/batch_summary.csv, batch_groups.csv, batch_report.html"
          + (f"; {failed} of {len(trials)} trials failed" if failed else ""))
    return EXIT_FAILED if failed else EXIT_OK


# -- sweep ---------------------------------------------------------------------------------
def _sweep_parser() -> argparse.ArgumentParser:
    from .sweep import MOVABLE, PRESETS

    p = Parser(
        prog="analyse sweep",
        description="Design studies with the batched linkage model: a preset reproducing one "
                    "of the paper's design figures, or what-if changes to your robot. Writes "
                    "DIR/sweep-<name>/<name>.csv, .png and .svg.")
    p.add_argument("preset", nargs="?", choices=PRESETS, metavar="PRESET",
                   help=f"one of {', '.join(PRESETS)} (or none, with --move or "
                        "--stiffness-factor)")
    p.add_argument("--robot", type=Path, default=None, metavar="ROBOT.toml",
                   help="robot spec (default: the shipped demonstrator)")
    p.add_argument("--charged-angle", type=number(0, 180, low_open=True, high_open=True), default=25.0, metavar="DEG",
                   help="charged knee angle (default 25)")
    p.add_argument("--move", action="append", default=[], metavar="SOURCE:TARGET",
                   help=f"what if: move 0–100 %% of a part's mass to another part ({', '.join(MOVABLE)}); "
                        "repeat to move several")
    p.add_argument("--stiffness-factor", type=_factors, default=None, metavar="F[,F...]",
                   help="what if: the springs' stiffness scaled by each factor")
    p.add_argument("--payload-g", type=number(0, 1e6), default=200.0, metavar="G",
                   help="payload preset: the mass shared between body and foot (default 200)")
    p.add_argument("--out", type=Path, default=Path("results"), metavar="DIR",
                   help="output folder (default: results)")
    return p


def _factors(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got "
                                         f"{text!r}") from None
    if not values or any(not (math.isfinite(v) and v > 0) for v in values):
        raise argparse.ArgumentTypeError(f"stiffness factors must be > 0, got {text!r}")
    return values


def cmd_sweep(argv: Sequence[str]) -> int:
    from . import sweep
    from .output import staged_dir
    from .report.sweep import sweep_figure
    from .robot import load_robot

    parser = _sweep_parser()
    args = parser.parse_args(argv)
    what_if = bool(args.move) or args.stiffness_factor is not None
    if args.preset and what_if:
        parser.error("give a preset or --move/--stiffness-factor, not both")
    if not args.preset and not what_if:
        parser.error("give a preset or --move/--stiffness-factor")
    if not 0.0 < args.charged_angle < 180.0:
        parser.error(f"--charged-angle must be in (0, 180), got {args.charged_angle:g}")
    try:
        moves = [sweep.parse_move(m) for m in args.move]
    except ValueError as exc:
        parser.error(str(exc))
    spec = load_robot(args.robot)
    charged = math.radians(args.charged_angle)
    name = args.preset or "what-if"
    if name == "prismatic":
        table = sweep.prismatic()
    elif name == "baton":
        table = sweep.baton()
    elif name == "payload":
        if not args.payload_g >= 0:
            parser.error("--payload-g must be >= 0")
        table = sweep.payload(spec, payload_kg=args.payload_g / 1e3, charged_angle_rad=charged)
    elif name in ("force", "height"):
        table = getattr(sweep, name)(spec, charged_angle_rad=charged)
    else:
        table = sweep.what_if(spec, moves=moves, stiffness_factors=args.stiffness_factor or
                              [1.0], charged_angle_rad=charged)
    fig = sweep_figure(name, table)
    folder = args.out / f"sweep-{name}"
    with staged_dir(folder) as tmp:
        table.to_csv(tmp / f"{name}.csv", index=False)
        fig.savefig(tmp / f"{name}.png", dpi=110)
        fig.savefig(tmp / f"{name}.svg")
    about = "" if name in ("prismatic", "baton") else f" ({spec.name})"
    print(f"sweep {name}{about}: {len(table)} rows")
    from .report.text import sweep_lines

    print("\n".join(sweep_lines(name, table)))
    print(f"wrote {folder}/ ({name}.csv, {name}.png, {name}.svg)")
    return EXIT_OK


# -- dispatch ------------------------------------------------------------------------------
VERBS: dict[str, tuple[Callable[[Sequence[str]], int], str]] = {
    "calibrate": (cmd_calibrate, "camera intrinsics and distortion from checkerboard photos"),
    "render": (cmd_render, "render synthetic footage of a trial with exact ground truth"),
    "track": (cmd_track, "track the joint markers of a video into tracks.csv"),
    "simulate": (cmd_simulate, "simulate a robot spec's take-off with the linkage model"),
    "sweep": (cmd_sweep, "design studies: the paper's design figures, what-if changes to a "
                         "robot"),
}


def _top_help() -> str:
    lines = [f"analyse {__version__}: take-off analysis of spring-driven jumping robots", "",
             "usage: analyse VIDEO [VIDEO ...] [--robot R.toml] [--camera C.toml] [--fps F]",
             "                                 [--out DIR] [--jobs N] [options]",
             "       analyse --manifest TRIALS.toml|csv [--out DIR] [--jobs N] "
             "[--scheduler ADDRESS]",
             "       analyse VERB [options]     (analyse VERB --help for each)", "", "verbs:",
             f"  {'analysing':<10} analyse VIDEO ...: measure the take-off and write the report",
             "             (analyse VIDEO --help for its options)"]
    lines += [f"  {name:<10} {text}" for name, (_, text) in VERBS.items()]
    lines += ["", "--debug (with any verb) shows the traceback of an internal error",
              "exit codes: 0 done (a trial without take-off is a result), 1 failed, 2 usage, "
              "130/143 interrupted"]
    return "\n".join(lines)


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"analyse: {record.levelname.lower()}: {record.getMessage()}"


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"analyse: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 failed, 2 usage)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not logging.getLogger().handlers:
        handler = logging.StreamHandler()
        handler.setFormatter(_Formatter())
        logging.getLogger().addHandler(handler)
        logging.getLogger().setLevel(logging.WARNING)
    if not argv or argv[0] in ("-h", "--help"):
        print(_top_help())
        return EXIT_OK if argv else EXIT_USAGE
    if argv[0] == "--version":
        print(f"analyse {__version__}")
        return EXIT_OK
    bad = next((a for a in argv if "\0" in a), None)
    if bad is not None:
        print(f"analyse: error: the argument {bad.replace(chr(0), '␀')!r} contains a NUL "
              "character", file=sys.stderr)
        return EXIT_USAGE
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    if not argv:
        print(_top_help())
        return EXIT_USAGE
    verb, rest = argv[0], argv[1:]
    if verb in VERBS:
        command = VERBS[verb][0]
    elif verb.startswith("-") or Path(verb).exists() or Path(verb).suffix:
        command, rest = cmd_analyse, argv     # analyse VIDEO ...
    else:
        print(f"analyse: error: {verb!r} is neither a verb nor an existing video\n\n"
              f"{_top_help()}", file=sys.stderr)
        return EXIT_USAGE
    previous = signal.getsignal(signal.SIGTERM)
    try:
        signal.signal(signal.SIGTERM, _terminated)   # like Ctrl-C: clean up, then exit 143
    except ValueError:                               # not the main thread: leave it
        previous = None
    try:
        with warnings.catch_warnings():
            # the program's own warnings are shown; a library's (numpy's "All-NaN slice",
            # matplotlib's missing glyphs) are about its internals, not the user's data
            warnings.simplefilter("ignore")
            warnings.simplefilter("always", PipelineWarning)
            warnings.showwarning = _show_warning
            return command(rest)
    except PipelineError as exc:
        print(f"analyse: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("analyse: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("analyse: terminated", file=sys.stderr)
        return 143
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    except Exception as exc:   # a bug, or a failure no check foresaw: one line, not a traceback
        if debug:
            raise
        print(f"analyse: internal error: {one_line(_describe(exc))} (run again with --debug "
              "for the traceback)", file=sys.stderr)
        return EXIT_FAILED
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


class Terminated(BaseException):
    """SIGTERM: raised where the program is, so that staged outputs are removed on the way
    out (as for Ctrl-C)."""


def _terminated(signum, frame):
    raise Terminated()


def _describe(exc: BaseException) -> str:
    """An unexpected exception in words: an operating-system error names its file."""
    if isinstance(exc, OSError) and exc.strerror:
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror}"
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
