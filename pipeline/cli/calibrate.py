"""``analyse calibrate``: the lens (and the robot's plane) from photos of a target."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Sequence

from ..calibrate import LENSES
from .args import EXIT_OK, Parser, number, path, target


def parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="analyse calibrate",
        description="Camera intrinsics and lens distortion from photos of a checkerboard or a "
                    "circle grid; writes a camera TOML for analyse --camera.")
    p.add_argument("images", nargs="+", type=path, metavar="IMAGE",
                   help="photos of the target in different poses, taken with the trials' "
                        "camera and lens settings (ten or more, filling the view between them)")
    p.add_argument("--pattern", type=target, required=True, metavar="[circles:|acircles:]COLSxROWS",
                   help="a checkerboard's inner corners (9x6), or a symmetric (circles:7x5) or "
                        "asymmetric (acircles:4x11) circle grid's circles")
    p.add_argument("--square-mm", type=number(0, 1e4, low_open=True), default=None,
                   help="checkerboard: square size in mm")
    p.add_argument("--spacing-mm", type=number(0, 1e4, low_open=True), default=None,
                   help="circle grid: distance between neighbouring centres in a row, in mm")
    p.add_argument("-o", "--output", type=path, required=True, metavar="CAMERA.toml",
                   help="the camera file to write (never over a photo or a file the program "
                        "did not write)")
    p.add_argument("--full-distortion", action="store_true",
                   help="fit k1, k2, p1, p2, k3 (default: radial k1, k2)")
    p.add_argument("--lens", choices=LENSES, default="pinhole",
                   help="the lens model: pinhole (OpenCV's radial distortion, the default) or "
                        "fisheye (cv2.fisheye, k1-k4: wide lenses such as an action camera's)")
    p.add_argument("--drop-worst", type=number(0, 1000, integer=True), default=0, metavar="N",
                   help="leave out the N views with the largest reprojection error and "
                        "calibrate again")
    p.add_argument("--plane", type=path, default=None, metavar="PLANE_IMAGE",
                   help="a photo of the target lying flat in the robot's plane of motion, taken "
                        "with the trials' camera set-up: the camera file then holds the plane's "
                        "pose, and each tracked point is met with that plane (exact for a "
                        "camera not square to it)")
    p.add_argument("--plane-square-mm", type=number(0, 1e4, low_open=True), default=None,
                   metavar="MM",
                   help="--plane's board, where it is another checkerboard of the same pattern: "
                        "its square size in mm (default: --square-mm)")
    p.add_argument("--scale-m-per-px", type=number(0, 1e3, low_open=True), default=None,
                   help="also record the marker-plane scale (else the robot's link length "
                        "gives it per video)")
    p.add_argument("--roll", type=number(-180, 180), default=None, metavar="DEG",
                   help="also record the camera roll (else the robot's B-F axis gives it)")
    return p


def run(argv: Sequence[str]) -> int:
    import numpy as np

    from ..calibrate import calibrate_camera, outlier_views, plane_pose
    from ..output import check_files, check_paths, staged_files

    p = parser()
    args = p.parse_args(argv)
    if args.output.suffix.lower() != ".toml":
        p.error(f"-o {args.output}: a camera file is TOML: give a name ending in .toml")
    check_paths([args.output], [*args.images, args.plane])
    if args.output.parent.is_dir():
        check_files(args.output.parent, [args.output.name])
    board = args.pattern.kind == "checkerboard"
    size_mm = args.square_mm if board else args.spacing_mm
    if args.lens == "fisheye" and args.full_distortion:
        p.error("--full-distortion: a fisheye lens always has its four coefficients k1-k4")
    if args.plane_square_mm is not None and (args.plane is None or not board):
        p.error("--plane-square-mm is the square size of --plane's checkerboard: give --plane "
                "and a checkerboard --pattern")
    if size_mm is None or (args.spacing_mm if board else args.square_mm) is not None:
        p.error("a checkerboard needs --square-mm" if board else
                     "a circle grid needs --spacing-mm")
    cam, boards = calibrate_camera(args.images, pattern=args.pattern.size,
                                   square_m=size_mm * 1e-3, kind=args.pattern.kind,
                                   full_distortion=args.full_distortion,
                                   drop_worst=int(args.drop_worst), lens=args.lens)
    if args.plane is not None and args.scale_m_per_px is not None:
        p.error("--plane gives the scale; leave out --scale-m-per-px")
    cam = dataclasses.replace(cam, scale_m_per_px=args.scale_m_per_px, roll_deg=args.roll)
    if args.plane is not None:
        plane_mm = args.plane_square_mm if args.plane_square_mm is not None else size_mm
        cam = plane_pose(cam, args.plane, kind=args.pattern.kind, pattern=args.pattern.size,
                         square_m=plane_mm * 1e-3)
    with staged_files(args.output.parent, [args.output.name]) as tmp:
        (tmp / args.output.name).write_text(cam.to_toml())
    missing = [b.path.name for b in boards if not b.found]
    k = cam.distortion
    print(f"calibrated from {cam.boards_used} of {len(boards)} images "
          f"({cam.width_px}x{cam.height_px}): RMS reprojection error "
          f"{cam.rms_reprojection_px:.3f} px")
    print(f"  focal length {cam.matrix[0, 0]:.1f} x {cam.matrix[1, 1]:.1f} px, principal point "
          f"({cam.matrix[0, 2]:.1f}, {cam.matrix[1, 2]:.1f}), "
          + (f"fisheye k1-k4 {', '.join(f'{v:.4f}' for v in k)}" if cam.lens == "fisheye"
             else f"k1 {k[0]:.4f}, k2 {k[1]:.4f}"))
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
