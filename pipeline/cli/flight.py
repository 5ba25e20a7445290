"""``analyse flight``: a flight clip from a second, wide camera analysed on its own."""

from __future__ import annotations

import argparse
from typing import Sequence

from .args import EXIT_OK, Parser, number, path, points
from .track import _polarity


def parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="analyse flight",
        description="Measure the flight from a flight camera's clip (120-240 fps, wide, often a "
                    "fisheye) that shows the robot standing, its take-off and its flight past "
                    "the apex: the apex of the body marker B's ground clearance and of the "
                    "CoM (height and time after the take-off, with sds), the flight's gravity "
                    "and drag, and the robot's rotation. Writes DIR/<name>/ (summary.json, "
                    "flight.csv, flight.png, report.html).")
    p.add_argument("video", type=path, metavar="CLIP", help="the flight camera's clip")
    p.add_argument("--robot", type=path, default=None, metavar="R.toml",
                   help="robot spec (default: the shipped demonstrator)")
    p.add_argument("--camera", type=path, default=None, metavar="C.toml",
                   help="the flight camera's file (analyse calibrate --lens fisheye --plane "
                        "...): its lens and the robot's plane; without one the image is taken "
                        "as undistorted and scaled by the robot's own length standing")
    p.add_argument("--fps", type=number(1, 1e6), default=None,
                   help="capture rate, overriding the container's")
    p.add_argument("--out", type=path, default=None, metavar="DIR",
                   help="output folder (default: results)")
    p.add_argument("--name", default=None, help="the result's folder name (default: the "
                                                "clip's stem)")
    p.add_argument("--markers", type=_polarity, default=None, metavar="light|dark",
                   help="the markers: light or dark discs (default: detected)")
    p.add_argument("--marker-diameter", type=number(2, 1000), default=None, metavar="PX",
                   help="marker disc diameter (default: measured)")
    p.add_argument("--points", type=points, default=None, metavar='"B=x,y A=x,y D=x,y F=x,y"',
                   help="the robot's markers' pixel positions in the first frame (every one "
                        "of its spec's: the standing robot gives the scale and the charge), "
                        "instead of the automatic search")
    p.add_argument("--backend", choices=("auto", "pyav", "opencv"), default="auto",
                   help="video reader (default: PyAV if installed, else OpenCV)")
    return p


def run(argv: Sequence[str]) -> int:
    import sys
    from pathlib import Path

    from ..calibrate import load_camera
    from ..flight import analyse_flight
    from ..frames.video import check_present
    from ..markers.detect import QUADRANT
    from ..output import check_replaceable, locked
    from ..report.flight import write_flight
    from ..report.text import flight_lines
    from ..robot import load_robot

    p = parser()
    args = p.parse_args(argv)
    if args.markers == QUADRANT:
        p.error("--markers quadrant: a flight clip's markers are light or dark discs")
    out = args.out if args.out is not None else Path("results")
    name = args.name or args.video.stem
    if not name or "/" in name or name in (".", ".."):
        p.error(f"--name {name!r}: a folder name, not a path")
    check_present(args.video)
    check_replaceable(out / name, inputs=[args.video, args.robot, args.camera])
    spec = load_robot(args.robot)
    camera = load_camera(args.camera) if args.camera else None
    if args.points is not None:
        given = {k.upper(): v for k, v in args.points.items()}
        if set(given) != set(spec.joints):
            p.error(f"--points names {', '.join(sorted(args.points))}: give each of the "
                    f"robot's markers ({', '.join(spec.joints)}) once, in the first frame")
        args.points = given
    with locked(out, inputs=[args.video]):
        flight = analyse_flight(args.video, spec=spec, camera=camera, fps=args.fps,
                                backend=args.backend, polarity=args.markers,
                                marker_diameter_px=args.marker_diameter, points=args.points)
        folder = write_flight(flight, out, name)
    for w in flight.warnings:
        print(f"analyse: warning: {w}", file=sys.stderr)
    print("\n".join(flight_lines(flight.flight_summary())))
    print(f"wrote {folder}/ (summary.json, flight.csv, flight.png, report.html)")
    return EXIT_OK
