"""``analyse render``: synthetic footage of a trial with exact ground truth."""

from __future__ import annotations

import argparse
import math
from typing import Sequence

from ..errors import PipelineError
from .args import (DEFAULT_CHARGED_ANGLE_DEG, EXIT_OK, Parser, image_size, number, path,
                   pattern)


def parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="analyse render",
        description="Render synthetic high-speed footage of a trial from the linkage model, with "
                    "exact ground truth (<stem>.truth.csv, <stem>.truth.json, <stem>.robot.toml).")
    p.add_argument("out", type=path, metavar="OUT",
                   help="video file (.mp4/.avi/.mov, .mkv lossless) or a folder for PNG frames")
    p.add_argument("--robot", type=path, default=None,
                   help="robot spec TOML (default: demonstrator)")
    p.add_argument("--charged-angle", type=number(0, 180, low_open=True, high_open=True),
                   default=DEFAULT_CHARGED_ANGLE_DEG, metavar="DEG",
                   help="knee angle the spring is charged to before release (default "
                        "%(default)s)")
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
    g.add_argument("--size", type=image_size, default=(640, 480), metavar="WxH",
                   help="image size in pixels (default 640x480)")
    g.add_argument("--scale", type=number(0, 1e6, low_open=True), default=None, metavar="PX_PER_M",
                   help="pixels per metre in the marker plane (default: 0.94 x image height)")
    g.add_argument("--focal-px", type=number(0, 1e7, low_open=True), default=None,
                   help="focal length in pixels")
    g.add_argument("--roll", type=number(-180, 180), default=0.0, metavar="DEG", help="camera roll")
    g.add_argument("--k1", type=number(-10, 10), default=0.0, help="radial distortion k1")
    g.add_argument("--k2", type=number(-10, 10), default=0.0, help="radial distortion k2")
    g.add_argument("--fps", type=number(1, 1e6), default=1000.0,
                   help="capture rate (default %(default)s)")
    g.add_argument("--container-fps", type=number(1, 1e6), default=None,
                   help="frame rate written in the file (e.g. 30 for a playback-rate export)")
    g.add_argument("--exposure-ms", type=number(0, 1000), default=1.0,
                   help="exposure time; 0 renders without motion blur (default %(default)s)")
    g.add_argument("--noise", type=number(0, 255), default=2.0,
                   help="sensor noise sigma, grey levels")
    g.add_argument("--colour", action="store_true", help="BGR colour instead of grey")
    g.add_argument("--bit-depth", type=number(8, 16, integer=True), default=8, metavar="BITS",
                   help="significant bits of the grey levels (above 8: 16-bit TIFFs, or FFV1 "
                        "in .mkv; default 8)")
    g = p.add_argument_group("scene")
    g.add_argument("--marker-diameter", type=number(2, 1000), default=12.0, metavar="PX",
                   help="marker disc diameter in the image (default %(default)s)")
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
    g.add_argument("--pattern", type=pattern, default=(9, 6), metavar="COLSxROWS",
                   help="inner corners of the checkerboard (default 9x6)")
    g.add_argument("--square-mm", type=number(0, 1e4, low_open=True), default=25.0,
                   help="checkerboard square size (default %(default)s)")
    g = p.add_argument_group("encoding")
    g.add_argument("--codec", choices=("auto", "x264", "mp4v", "MJPG", "FFV1"), default="auto",
                   help="auto: H.264 through PyAV for .mp4 when installed, else MPEG-4")
    g.add_argument("--crf", type=number(0, 51, integer=True), default=10,
                   help="H.264 constant quality, lower is better (default %(default)s)")
    p.add_argument("--seed", type=number(0, 2**32 - 1, integer=True), default=0,
                   help="seed of the sensor noise and the checkerboards' poses (default 0)")
    return p


def run(argv: Sequence[str]) -> int:
    from ..output import check_files, check_paths
    from ..robot import load_robot
    from ..synthetic.boards import render_checkerboards
    from ..synthetic.clips import render_outputs, render_trial
    from ..synthetic.hopper import render_hopper
    from ..synthetic.raster import Scene, Sensor, default_camera

    args = parser().parse_args(argv)
    boards = args.out.parent / f"{args.out.stem}_checkerboards"
    outputs = [args.out.parent / name for name in render_outputs(args.out)]
    board_names = [f"board_{k:02d}.png" for k in range(args.checkerboards)] + \
        ["boards.truth.json"]
    if args.checkerboards:
        outputs += [boards / name for name in board_names]
    check_paths(outputs, [args.robot])
    if args.out.parent.is_dir():
        check_files(args.out.parent, render_outputs(args.out))
    if args.checkerboards and boards.is_dir():
        check_files(boards, board_names)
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
        if spec.kind == "markers":
            raise PipelineError(f"robot spec {spec.source}: a set of markers has no model to "
                                "render its motion from (render a rhomboid, prismatic or "
                                "baton robot)")
        if spec.kind != "rhomboid":           # charged to the spec's charged stroke
            charged = spec.charged_length_m if spec.kind == "prismatic" else \
                spec.charged_angle_rad
            key = "charged_length_m" if spec.kind == "prismatic" else "charged_angle_deg"
            if charged is None or args.frames is not None:
                raise PipelineError(f"robot spec {spec.source}: a {spec.kind} robot is rendered "
                                    f"charged to its spring.{key} (give it in the spec; "
                                    "--frames is the rhombus's)")
            truth = render_hopper(spec, args.out, camera=camera, sensor=sensor, scene=scene,
                                  hold_frames=args.hold_frames,
                                  release_phase=args.release_phase,
                                  flight_frames=args.flight_frames, seed=args.seed,
                                  codec=args.codec, crf=args.crf)
        else:
            truth = render_trial(spec, args.out, camera=camera, sensor=sensor, scene=scene,
                                 charged_angle_rad=math.radians(args.charged_angle),
                                 hold_frames=args.hold_frames,
                                 release_phase=args.release_phase,
                                 flight_frames=args.flight_frames, n_frames=args.frames,
                                 seed=args.seed, codec=args.codec, crf=args.crf)
    except ValueError as exc:
        raise PipelineError(str(exc)) from None
    line = f"wrote {args.out} ({truth['frames']} frames, {w}x{h}) with its truth"
    if truth["took_off"]:
        to = truth["takeoff"]
        at = f"{to['knee_angle_deg']:.1f}°" if "knee_angle_deg" in to else \
            f"a spring length of {to['spring_length_m'] * 1e3:.1f} mm" \
            if "spring_length_m" in to else f"a rod angle of {to['rod_angle_deg']:.1f}°"
        line += (f"; release {truth['release_time_s'] * 1e3:.2f} ms, take-off "
                 f"{to['time_s'] * 1e3:.2f} ms at {at}, "
                 f"{to['com_vertical_velocity_mps']:.3f} m/s")
    else:
        line += f"; {truth['no_takeoff_reason']}"
    print(line)
    if args.checkerboards:
        rendered = render_checkerboards(camera, boards, n_images=args.checkerboards,
                                        pattern=args.pattern, square_m=args.square_mm * 1e-3,
                                        noise_sigma=args.noise, seed=args.seed)
        print(f"wrote {len(rendered.paths)} checkerboard images to {boards}")
    return EXIT_OK
