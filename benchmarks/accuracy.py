"""Accuracy figures of the README, each stage scored against rendered truth.

    python benchmarks/accuracy.py [--only SECTION ...] [--matrix-seed S ...] [--seeds N]
                                  [--realisations M]

0. ``matrix``: the scene matrix of ``tests/test_scenes.py`` (24 seeded trials cycling through
   ``pipeline.synthetic.scenes.KINDS``; ``--matrix-seed`` draws others, one table each), each
   analysed as ``analyse`` does: per scene kind the worst and the RMS errors of the markers
   (still, and in the acceleration phase and the first 30 flight frames), release, take-off frame,
   knee angle, CoM velocity and efficiency, how often the truth lies within ±2 reported sd, the
   links' largest length change from the standing robot, and every scene that falls short of
   a target (``pipeline.synthetic.scenes.TARGETS``) with its reported sd (one short of a
   marker target through a lossy codec, with the same scene's marker errors lossless: the
   codec's share).
   ``release``: the matrix's robot that never takes off (each ``--matrix-seed``): its measured
   release against the truth, the same knee angle fitted with the damping kept though the
   knee angle does not show it, the same scene on a plain background where its background is
   textured, the same fit on the exact knee angle with white noise of the
   clip's still-frame level instead of the markers' errors (M realisations), and the knees'
   angular acceleration just after the release (from the truth).
   ``external``: the clips of ``../shared/footage/`` (another renderer, its own truth) through
   the command line as ``tests/test_footage.py`` runs them, each error against its targets.
1. ``samples``: each sample video analysed as ``analyse`` does (its spec, ``--fps 1000``, the
   distorted clip with ``calibration/distorted_camera.toml``): tracking error against the
   truth's exposure-averaged marker positions, release and take-off timing, take-off angle,
   velocity, efficiency, charged angle, class, and the fitted stiffness and natural angle with
   their sds.
2. ``render``: the renderer's marker truth: a plain intensity centroid of each rendered disc
   (noise-free; pinhole and distorted lens, and with 1 ms blur against the exposure-averaged
   truth), the check of ``tests/test_render.py``.
3. ``calibration``: from the distorted sample's checkerboards (k1 = -0.15): reprojection RMS,
   the undistorted markers against the distortion-free truth, and the scale and gravity axis
   from the robot's links on the sample clips, with and without the camera file.
   ``windows``: the checkerboard corners' error by the refinement window's size, on rendered
   blurred boards and on OpenCV's real photos (``pipeline.calibrate.CORNER_WINDOW``).
   ``oblique``: cameras pitched 5–8° and yawed 2–4° to the robot's plane: the take-off with
   the lens calibration alone and with the plane's pose (``calibrate --plane``).
   ``motion``: robots leaning on a launch guide (5°, −15°; gravity from the standing axis and
   from the flight) and turning about their axis out of the camera's plane (100–400°/s from
   the release) in two looks of the scene matrix (its seed 11, as ``tests/test_launch.py``
   and ``tests/test_turn.py``): the take-off errors and sds, the launch angle's, the turn
   measured against the truth, and the knee angle the camera saw before the turn's
   correction.
   ``kinds``: the matrix of filmed hops of ``tests/test_kinds.py`` (prismatic hoppers and
   batons in ten looks, ``pipeline.synthetic.hopper.HOPPER_KINDS``; one table per
   ``--matrix-seed``), each analysed as ``analyse`` does (the leaning ones with ``--gravity
   flight``): the take-off frame, the stroke (spring length or rod angle), the CoM velocity,
   the efficiency and the launch angle against the truth with their sds, the class, and how
   many meet every target; and the demonstrator sample measured as a marker set without a
   model (its markers given, its masses and links, its stored energy).
   ``flight``: the matrix of rendered flights (eight looks per ``--matrix-seed``,
   ``pipeline.synthetic.flight.flight_matrix``: 120 and 240 fps through the flight camera's
   fisheye, markers 6–12 px, the CoM's apex 1–3 % short of v²/2g by drag, some tumbling),
   each analysed as ``analyse flight`` does with the lens calibrated from 20 rendered boards
   and its plane from a photo: B's apex, its time, the CoM's rise, the gravity and the
   rotation against the truth, with their sds, and how many meet every target.
4. ``tracking``: the tracker on in-memory rendered frames of ``tests/test_tracking.py``
   (640×480, 12 px markers, noise σ = 2): RMS error on static frames, and in the acceleration
   phase and flight with 1 ms exposure against the exposure-averaged truth.
5. ``kinematics``: on M noise realisations (default 20) of the rendered demonstrator of
   ``tests/test_kinematics.py`` (400×480, 450 px/m, 1 ms exposure, noise σ = 2): the largest
   errors of take-off frame, knee angle and CoM velocity, charged angle and release, and how
   often the truth lies within ±2 reported sd.
6. ``fit``: on N noise realisations (default 8) of a robot 10 % stiffer than its spec with
   0.002 N m s/rad damping in its knees, filmed at 900 px/m with 24 px markers (1 ms exposure,
   noise σ = 2; the footage of ``tests/test_fit.py``): the errors of the recovered stiffness,
   natural angle and damping, and the reported sds.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import tempfile
from dataclasses import replace
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from _record import record

from pipeline import columns as col
from pipeline.analysis import analyse_video
from pipeline.calibrate import (calibrate_camera, calibrate_plane, load_camera,
                                opencv_sample_corners, recipe_without_moved_corners)
from pipeline.fit import KneeData, fit, fit_linkage, knee_floor_rad
from pipeline.frames.video import open_video
from pipeline.markers.centre import MARKER_FLOOR_PX
from pipeline.robot import load_robot
from pipeline.synthetic.boards import render_checkerboards
from pipeline.synthetic.external import ENV, LIMITS, analyse, footage_folder
from pipeline.synthetic.footage import (blurred_footage, centroid_errors, measure_source,
                                        stiff_damped_footage)
from pipeline.synthetic.motion import trial_motion
from pipeline.synthetic.raster import FrameRenderer, RenderedClip, Scene, Sensor, default_camera
from pipeline.synthetic.scenes import KINDS, evaluate, leaning, scene_matrix
from pipeline.tracking import track

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_videos"
FOOTAGE = footage_folder()                     # another renderer's clips, where they are here
FPS = 1000.0          # the capture rate of the sample videos


def _evaluate(args):
    case, folder = args
    return evaluate(case, folder)


def matrix(seeds: list[int]) -> None:
    for k, seed in enumerate(seeds):
        if k:
            print()
        matrix_seed(seed)


def matrix_seed(seed: int) -> None:
    cases = scene_matrix(seed=seed)
    with tempfile.TemporaryDirectory() as folder, ProcessPoolExecutor(2) as pool:
        results = list(pool.map(_evaluate, [(c, folder) for c in cases]))
        # (evaluated by the pool too: a process that decoded video runs threads, which a
        # pool forked from it later inherits half-held)
        far = [e for e in results if e.case.takes_off and e.takeoff and (
            abs(e.takeoff.angle_deg) > 3 * e.takeoff.angle_sd_deg
            or abs(e.takeoff.frame) > 3 * e.takeoff.frame_sd)]
        shutterless = [replace(e.case, name=f"{e.case.name}_global", sensor=replace(
            e.case.sensor, readout_s=0.0)) for e in far if e.case.sensor.readout_s > 0]
        plain = {c.name[:-len("_global")]: e for c, e in zip(
            shutterless, pool.map(_evaluate, [(c, folder) for c in shutterless]))}
        # a scene short of a marker target through a lossy codec, again losslessly: how much
        # of its error the codec's
        lossy = [replace(e.case, name=f"{e.case.name}_lossless", codec="FFV1") for e in results
                 if e.shortfalls("markers") and e.case.codec != "FFV1"]
        lossless = {c.name[:-len("_lossless")]: e for c, e in zip(
            lossy, pool.map(_evaluate, [(c, folder) for c in lossy]))}
    print(f"scene matrix (seed {seed}, {len(cases)} trials), per kind: worst |error| / RMS "
          "(errors: measured - truth)")
    columns = ("still px", "moving px", "release fr", "take-off fr", "angle °", "v %",
               "efficiency")
    print(f"{'kind':32}{'n':>2}" + "".join(f"{c:>16}" for c in columns))

    def values(e):
        to = e.takeoff
        return (e.still_rms_px, e.moving_rms_px, e.release_frames) + (
            (to.frame, to.angle_deg, to.velocity_percent, to.efficiency) if to else
            (math.nan,) * 4)

    def cell(v, digits):
        v = v[np.isfinite(v)]
        if not len(v):
            return f"{'-':>16}"
        return f"{np.abs(v).max():.{digits}f} / {np.sqrt(np.mean(v * v)):.{digits}f}".rjust(16)
    digits = (3, 3, 2, 2, 2, 2, 4)
    for kind in KINDS + ("all",):
        got = [e for e in results if kind in ("all", e.case.kind)]
        refused = [e for e in got if e.error]
        table = np.array([values(e) for e in got if not e.error], float).reshape(-1, 7)
        line = f"{kind:32}{len(got):>2}" + "".join(cell(table[:, i], d)
                                                     for i, d in enumerate(digits))
        if kind != "all":
            to = [e.said_no_takeoff for e in got if not e.case.takes_off]
            line += "".join(f"  refused: {e.error}" for e in refused)
            line += f"  said no take-off: {all(to)}" if to else ""
        print(line)
    jumped = [e for e in results if e.case.takes_off and e.takeoff]
    inside = []
    for value in ("frame", "angle", "velocity", "efficiency"):
        outside = [e.case.name for e in jumped if not e.takeoff.within_two_sd()[value]]
        inside.append(f"{value} {len(jumped) - len(outside)}/{len(jumped)}"
                      + (f" (not {' '.join(outside)})" if outside else ""))
    print("truth within ±2 reported sd: " + ", ".join(inside))
    changes = np.array([e.scale_change for e in results if not e.error], float)
    print(f"links' largest length change from the standing robot (square-on: the warning of "
          f"an askew camera above 0.3 %): {100 * np.nanmax(np.abs(changes)):.3f} %")
    warned = [e for e in results if e.warnings]
    print(f"scenes drawing a warning (cross-checks, timing faults, a spec that does not fit): "
          f"{len(warned)} of {len(results)}")
    for e in warned:
        print(f"  {e.case.name} {e.case.kind}: " + " | ".join(e.warnings))
    short = [(e, e.shortfalls("markers") + e.shortfalls("events")) for e in results]
    short = [(e, missed) for e, missed in short if missed]
    print(f"scenes short of a target: {len(short)} of {len(results)}")
    for e, missed in short:
        sds = f"release sd {e.release_sd_frames:.2f} frame"
        if e.takeoff is not None:
            sds += f", angle sd {e.takeoff.angle_sd_deg:.2f}°"
        print(f"  {e.case.name} {e.case.kind} ({e.case.codec}, {e.case.camera.scale_px_per_m:.0f}"
              f" px/m, {e.case.scene.marker_diameter_px:.0f} px markers): "
              + "; ".join(missed) + f" [{sds}]")
        if e.case.name in lossless:
            again = lossless[e.case.name]
            print(f"    the same scene lossless (FFV1): {again.still_rms_px:.3f} px RMS still, "
                  f"{again.moving_rms_px:.3f} moving")
    _beyond_three_sd(far, plain, len(jumped))


def _beyond_three_sd(far: list, plain: dict, n: int) -> None:
    """The take-offs (of ``n``) whose knee angle or instant lies more than 3 reported sd from
    the truth; under each one filmed through a rolling shutter, the same scene without it
    (``plain``, by name: the one stress switched off)."""
    print(f"take-offs more than 3 reported sd from the truth (knee angle or instant): "
          f"{len(far)} of {n}")
    for e in far:
        to = e.takeoff
        print(f"  {e.case.name} {e.case.kind}: frame {to.frame:+.3f} (sd {to.frame_sd:.3f}), "
              f"knee angle {to.angle_deg:+.3f}° (sd {to.angle_sd_deg:.3f})")
        alone = plain.get(e.case.name)
        if alone is not None:
            sensor = e.case.sensor
            got = f"refused: {alone.error}" if alone.takeoff is None else \
                (f"frame {alone.takeoff.frame:+.3f} (sd {alone.takeoff.frame_sd:.3f}), knee "
                 f"angle {alone.takeoff.angle_deg:+.3f}° (sd {alone.takeoff.angle_sd_deg:.3f})")
            print(f"    without its rolling shutter ({sensor.readout_s * 1e3:.2f} ms, "
                  f"{sensor.readout}): {got}")


def release_limit(seeds: list[int], realisations: int) -> None:
    print("\nrelease of the robot that never takes off: measured, the same knee angle fitted "
          "with the damping kept though not shown, the same scene on a plain background where it "
          "is textured, and the same fit on the exact knee angle with white noise at the clip's "
          "still-frame level (frames)")
    print(f"{'seed':>4}  {'px/m':>5}  {'codec':5}  {'measured':>17}  {'damping kept':>17}"
          f"  {'plain background':>17}  {'white noise only':>23}  {'knee acceleration':>20}")
    def analysed(case):
        """The case rendered and analysed as ``analyse`` does: result, truth, truth rows."""
        with tempfile.TemporaryDirectory() as folder:
            path, truth = case.render(folder)
            rows = pd.read_csv(Path(folder) / f"{case.name}.truth.csv")
            return analyse_video(path, spec=case.spec, fps=case.sensor.fps,
                                 decode_threads=1), truth, rows

    def release(result, truth, fitted=None) -> str:
        fps, fitted = result.kinematics.fps, fitted or result.fit
        return f"{fitted.release_time.value * fps - truth['release_frame']:+8.3f} " \
               f"(sd {fitted.release_time.sd * fps:.2f})"

    for seed in seeds:
        case = next(c for c in scene_matrix(seed=seed) if not c.takes_off)
        result, truth, rows = analysed(case)
        plain = "-"
        if case.scene.textured_background:
            untextured = replace(case, scene=replace(case.scene, textured_background=False))
            plain = release(*analysed(untextured)[:2])
        kin, fps = result.kinematics, result.kinematics.fps
        t = kin.timeseries[col.T].to_numpy()
        true = np.radians(rows["knee_angle_deg"].to_numpy()[:len(t)])
        noise = KneeData.of(kin).noise_rad
        floor = knee_floor_rad(MARKER_FLOOR_PX * result.plane.metres_per_px,
                               case.spec.segment_length_m)
        damped = release(result, truth, fit(kin, case.spec, floor_rad=floor, keep_damping=True))
        rng = np.random.default_rng(seed)
        errors = []
        for _ in range(realisations):
            theta = true + rng.normal(0.0, noise, len(true))
            data = KneeData.select(t, theta, fps=fps, release_s=kin.release_time.value,
                                   static_frames=kin.static_frames,
                                   charged_rad=float(np.mean(theta[:kin.static_frames])),
                                   takeoff_frame=None, exposure_s=0.0, floor_rad=floor)
            got = fit_linkage([data], case.spec, max_evaluations=25)
            errors.append((got.release_s(0) - t[0]) * fps - truth["release_frame"])
        # the knees' acceleration from the true angle 10 frames after the release
        k = int(math.ceil(truth["release_frame"])) + 10
        tau = (k - truth["release_frame"]) / fps
        alpha = 2.0 * (true[k] - true[0]) / tau**2
        print(f"{seed:4d}  {case.camera.scale_px_per_m:5.0f}  {case.codec:5}"
              f"  {release(result, truth)}  {damped:>17}  {plain:>17}"
              f"  {np.mean(errors):+8.3f} ± {np.std(errors, ddof=1):.3f} (n {realisations})"
              f"  {alpha:14.1f} rad/s²")


def external() -> None:
    if not FOOTAGE.is_dir():
        print(f"\nexternal clips: not here (set {ENV} to their folder)")
        return
    print("\nexternal clips (another renderer's) through the command line (errors: measured - "
          "truth; in brackets the reported sd)")
    print(f"{'clip':6}{'take-off fr':>18}{'angle °':>18}{'v %':>18}{'efficiency':>20}"
          "  within its targets")
    for name in sorted([*LIMITS, "e4"], key=lambda n: int(n[1:])):
        said = io.StringIO()
        with tempfile.TemporaryDirectory() as out, contextlib.redirect_stdout(said), \
                contextlib.redirect_stderr(said):
            rc, s, truth = analyse(FOOTAGE / name, Path(out) / "out")
        if s is None:
            last = (said.getvalue().strip().splitlines() or ["(nothing said)"])[-1]
            print(f"{name:6}exit code {rc}, no summary: {last[:140]}")
            continue
        to, tt = s["takeoff"], truth["takeoff"]
        if to is None or tt is None:
            print(f"{name:6}{s['classification']} (truth: "
                  f"{'no take-off' if tt is None else 'takes off'}), exit code {rc}")
            continue
        v = tt["com_vertical_velocity_mps"]
        errors = (to["knee_angle_deg"] - tt["knee_angle_deg"],
                  100 * (to["com_vertical_velocity_mps"] / v - 1),
                  s["efficiency"] - truth["efficiency"], to["frame"] - tt["frame"])
        within = all(lim is None or abs(e) <= lim for e, lim in zip(errors, LIMITS[name]))
        print(f"{name:6}{to['frame'] - tt['frame']:+10.3f} "
              f"({to['time_sd_s'] * s['video']['fps']:.3f})"
              f"{to['knee_angle_deg'] - tt['knee_angle_deg']:+10.3f} "
              f"({to['knee_angle_sd_deg']:.3f})"
              f"{100 * (to['com_vertical_velocity_mps'] / v - 1):+11.3f} "
              f"({100 * to['com_vertical_velocity_sd_mps'] / v:.2f})"
              f"{s['efficiency'] - truth['efficiency']:+12.4f} ({s['efficiency_sd']:.4f})"
              f"  {'yes' if within else 'NO'}")


def samples() -> None:
    print("\nsample videos against their truth (errors: measured - truth)")
    print(f"{'clip':13}{'track RMS/max px':>18}{'release fr':>11}{'take-off fr':>12}"
          f"{'angle °':>9}{'v %':>8}{'eff':>9}{'charged °':>10}  class      fitted k ± sd"
          "           θ0 ± sd")
    for name in ("demonstrator", "payload", "distorted"):
        truth = json.loads((SAMPLES / f"{name}.truth.json").read_text())
        rows = pd.read_csv(SAMPLES / f"{name}.truth.csv")
        camera = load_camera(ROOT / "calibration" / "distorted_camera.toml") \
            if name == "distorted" else None
        spec = load_robot(SAMPLES / f"{name}.robot.toml")
        r = analyse_video(SAMPLES / f"{name}.mp4", spec=spec, camera=camera, fps=FPS)
        pos = r.tracks.positions()
        err = np.concatenate([np.hypot(pos[:, k, 0] - rows[f"{j}_x_px_exp"],
                                       pos[:, k, 1] - rows[f"{j}_y_px_exp"])
                              for k, j in enumerate(col.JOINTS)])
        err = err[np.isfinite(err)]
        s = r.summary.to_dict()
        to, tt = s["takeoff"], truth["takeoff"]
        fp = s["fit"]["parameters"]
        v_ratio = to["com_vertical_velocity_mps"] / tt["com_vertical_velocity_mps"]
        print(f"{name:13}{np.sqrt(np.mean(err ** 2)):10.4f}/{err.max():.3f}"
              f"{(s['release_time_s'] - truth['release_time_s']) * FPS:+11.2f}"
              f"{to['frame'] - tt['frame']:+12.2f}"
              f"{to['knee_angle_deg'] - tt['knee_angle_deg']:+9.2f}"
              f"{100 * (v_ratio - 1):+8.3f}"
              f"{s['efficiency'] - truth['efficiency']:+9.4f}"
              f"{s['charged_knee_angle_deg'] - truth['charged_knee_angle_deg']:+10.3f}  "
              f"{to['classification'] == tt['classification']!s:9}"
              f"{fp['stiffness_per_knee_Nm_per_rad']:7.3f} ± "
              f"{fp['stiffness_per_knee_sd_Nm_per_rad']:.3f} N m/rad"
              f"{fp['natural_angle_deg']:8.1f} ± {fp['natural_angle_sd_deg']:.1f}°")


def _long_trial():
    """The trial of ``tests/test_render.py`` and ``tests/test_tracking.py``."""
    return trial_motion(load_robot(), charged_angle_rad=math.radians(25),
                        release_time_s=30.37e-3, end_time_s=0.2)


def render_truth() -> None:
    motion = _long_trial()
    print("\nrendered marker centroids against the truth (px, noise-free)")
    for label, camera, sensor, frames, suffix in (
            ("pinhole", default_camera(), Sensor(noise_sigma=0.0), range(0, 170, 3), ""),
            ("distorted lens", default_camera(k1=-0.15, roll_deg=3.0), Sensor(noise_sigma=0.0),
             range(0, 170, 3), ""),
            ("1 ms blur", default_camera(), Sensor(noise_sigma=0.0, exposure_s=1e-3),
             range(25, 170, 2), "_exp")):
        err = centroid_errors(FrameRenderer(motion, camera, sensor=sensor, scene=Scene()),
                              frames, suffix)
        print(f"  {label:14}: largest {err.max():.4f}, RMS {np.sqrt(np.mean(err ** 2)):.4f} "
              f"({len(err)} discs)")


def calibration() -> None:
    boards = sorted((SAMPLES / "distorted_checkerboards").glob("*.png"))
    cam, _ = calibrate_camera(boards, pattern=(9, 6), square_m=0.025)
    rows = pd.read_csv(SAMPLES / "distorted.truth.csv")

    def points(kind):
        return np.stack([rows[[f"{j}_x_{kind}", f"{j}_y_{kind}"]].to_numpy() for j in col.JOINTS],
                        axis=1)
    err = np.linalg.norm(cam.undistort(points("px")) - points("ideal_px"), axis=-1)
    print(f"\ncalibration: {cam.boards_used} boards, reprojection RMS "
          f"{cam.rms_reprojection_px:.3f} px; undistorted markers against the distortion-free "
          f"truth {np.sqrt(np.mean(err ** 2)):.4f} px RMS")
    spec = load_robot()
    for name, camera in (("demonstrator", None), ("distorted", cam), ("distorted", None)):
        truth = json.loads((SAMPLES / f"{name}.truth.json").read_text())
        with open_video(SAMPLES / f"{name}.mp4") as v:
            pos = track(v).positions()
        plane = calibrate_plane(pos, spec, camera=camera)
        scale = plane.scale_m_per_px * truth["camera"]["scale_px_per_m"] - 1
        print(f"  {name:12} {'with' if camera else 'without':7} camera file: scale "
              f"{100 * scale:+.3f} % ({plane.scale_source}), gravity axis "
              f"{math.degrees(plane.roll_rad):.3f}° for a {truth['camera']['roll_deg']:g}° roll "
              f"({plane.roll_source})")


def corner_windows() -> None:
    """Checkerboard corners by the window's half-size, as a fraction of the distance to the
    nearest neighbouring corner (``pipeline.calibrate.CORNER_WINDOW``): the corners' RMS error
    on rendered boards (k1 −0.2, 640×480) blurred and JPEG-compressed, and the calibration of
    OpenCV's real photos (``tests/data/opencv_left/``) against the published one."""
    import tempfile

    from pipeline import calibrate

    tmp = Path(tempfile.mkdtemp())
    boards = render_checkerboards(default_camera(640, 480, k1=-0.2), tmp, n_images=12, seed=3)
    default = calibrate.CORNER_WINDOW
    fractions = tuple(sorted({0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, default}))
    print("\ncorner windows (half-size / nearest corner's distance): corner RMS error (px) on "
          "rendered boards")
    for blur, quality in ((0.0, None), (0.8, 90), (1.5, 80), (2.5, 75)):
        row = []
        for f in fractions:
            calibrate.CORNER_WINDOW = f
            errors = []
            for path, truth in zip(boards.paths, boards.image_points):
                img = _degrade(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE), blur, quality)
                cv2.imwrite(str(tmp / "view.png"), img)
                res, _ = calibrate.find_board(tmp / "view.png", (9, 6))
                if res.found:
                    c = res.corners
                    if np.linalg.norm(c[0] - truth[0]) > np.linalg.norm(c[-1] - truth[0]):
                        c = c[::-1]                    # the board found the other way round
                    errors.append(c - truth)
            e = np.concatenate(errors)
            row.append(f"{f}: {np.sqrt(np.mean(e ** 2)):.3f}")
        print(f"  blur {blur} px, JPEG {quality or '-'}: " + "  ".join(row))
    real = sorted((ROOT / "tests" / "data" / "opencv_left").glob("left*.jpg"))
    if real:
        print("  OpenCV's real photos (published fx 535.92, cx 342.28, cy 235.57):")
        for f in fractions:
            calibrate.CORNER_WINDOW = f
            cam, _ = calibrate.calibrate_camera(real, pattern=(9, 6), square_m=0.025)
            if f == default:
                lens = cam
            K = cam.matrix
            print(f"    {f}: RMS {cam.rms_reprojection_px:.3f} px, fx {K[0, 0]:.2f}, fy "
                  f"{K[1, 1]:.2f}, cx {K[0, 2]:.2f}, cy {K[1, 2]:.2f}")
        # another corner finder on the same photos: OpenCV's sector-based one, sub-pixel by
        # itself (no window), with the same lens model
        obj = calibrate.board_points("checkerboard", (9, 6), 0.025)
        found = [cv2.findChessboardCornersSB(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), (9, 6),
                                             flags=cv2.CALIB_CB_NORMALIZE_IMAGE
                                             | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
                 for p in real]
        corners = [c.reshape(-1, 1, 2).astype(np.float32) for ok, c in found if ok]
        rms, K, *_ = cv2.calibrateCamera([obj] * len(corners), corners, (640, 480), None,
                                         None, flags=cv2.CALIB_ZERO_TANGENT_DIST
                                         | cv2.CALIB_FIX_K3)
        print(f"    findChessboardCornersSB ({len(corners)} boards): RMS {rms:.3f} px, fx "
              f"{K[0, 0]:.2f}, fy {K[1, 1]:.2f}, cx {K[0, 2]:.2f}, cy {K[1, 2]:.2f}")
        # OpenCV's calibration sample: one fixed window for every corner, 30 iterations or
        # 0.1 px, aspect ratio fixed, k1 k2 p1 p2 k3 (the published calibration's recipe)
        images = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in real]
        first = [cv2.findChessboardCorners(img, (9, 6), flags=cv2.CALIB_CB_ADAPTIVE_THRESH
                                           | cv2.CALIB_CB_NORMALIZE_IMAGE)[1] for img in images]
        closest = min(float(calibrate.corner_spacing(c.reshape(-1, 2), (9, 6)).min())
                      for c in first)
        print(f"    one fixed window for every corner, as OpenCV's calibration sample (the "
              f"closest corners are {closest:.1f} px apart):")
        for half in (5, 7, 9, 11):
            corners = opencv_sample_corners(images, half)
            rms, K, *_ = cv2.calibrateCamera([obj] * len(corners), corners, (640, 480), None,
                                             None, flags=cv2.CALIB_FIX_ASPECT_RATIO)
            print(f"      half-size {half} px ({2 * half + 1} px wide): RMS {rms:.3f} px, fx "
                  f"{K[0, 0]:.2f}, cx {K[0, 2]:.2f}, cy {K[1, 2]:.2f}")
        # the corners the widest window moves off where the 15 px window puts them
        moved, shifts, rms, K = recipe_without_moved_corners(images)
        views = ", ".join(p.stem for p, m in zip(real, moved) if m.any())
        print(f"      half-size 11 px without the {int(shifts.size)} corners it moves "
              f"{shifts.min():.1f}–{shifts.max():.1f} px from the 15 px window's ({views}): RMS "
              f"{rms:.3f} px, fx {K[0, 0]:.2f}, cx {K[0, 2]:.2f}, cy {K[1, 2]:.2f}")
    calibrate.CORNER_WINDOW = default
    if real:
        _real_twin(real, lens, tmp)


def _degrade(img: np.ndarray, blur_px: float, jpeg_quality: int | None) -> np.ndarray:
    """``img`` blurred (Gaussian σ, px) and JPEG-compressed, as a real photo is."""
    if blur_px:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    if jpeg_quality:
        img = cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY,
                                                      jpeg_quality])[1], 0)
    return img


def _real_twin(real: list[Path], lens, tmp: Path) -> None:
    """OpenCV's 13 real views rendered: the boards in the published calibration's poses,
    through a lens with its focal length and principal point and the radial distortion (k1,
    k2) that this project's calibration finds in the photos, blurred and JPEG-compressed;
    the focal length and principal point recovered by this project's windows and by OpenCV's
    sample's fixed windows, against the rendered truth. ``lens`` is this project's calibration
    of the photos."""
    from pipeline import calibrate
    from pipeline.pinhole import Camera

    published = cv2.FileStorage(str(real[0].parent / "left_intrinsics.yml"),
                                cv2.FILE_STORAGE_READ)
    K = published.getNode("camera_matrix").mat()
    extrinsics = published.getNode("extrinsic_parameters").mat()
    published.release()
    k1, k2 = (float(v) for v in np.ravel(lens.distortion)[:2])
    camera = Camera(640, 480, 1000.0, (320.0, 240.0), focal_px=float(K[0, 0]),
                    principal_px=(float(K[0, 2]), float(K[1, 2])), k1=k1, k2=k2)
    square = 0.025
    obj = calibrate.board_points("checkerboard", (9, 6), square)
    poses = []
    for row in extrinsics:                 # OpenCV's board origin is its first inner corner
        R, _ = cv2.Rodrigues(row[:3])
        poses.append((row[:3].copy(), row[3:] - R @ np.array([square, square, 0.0])))
    boards = render_checkerboards(camera, tmp / "twin", poses=poses, seed=1)
    fx, cy = camera.focal_px, camera.principal[1]
    print(f"  a rendered twin of those views (their published poses, fx {fx:.2f}, cy {cy:.2f}, "
          f"k1 {k1:.3f}, k2 {k2:.3f}): fx and cy error (px)")
    for blur, quality in ((0.0, None), (0.8, 90), (1.6, 80)):
        images, paths = [], []
        for path in boards.paths:
            images.append(_degrade(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE), blur, quality))
            paths.append(tmp / "twin" / f"view_{path.name}")
            cv2.imwrite(str(paths[-1]), images[-1])
        ours, _ = calibrate.calibrate_camera(paths, pattern=(9, 6), square_m=square)
        row = [f"ours {ours.matrix[0, 0] - fx:+.2f}, {ours.matrix[1, 2] - cy:+.2f}"]
        for half in (5, 11):
            corners = opencv_sample_corners(images, half)
            _, Kh, *_ = cv2.calibrateCamera([obj] * len(corners), corners, (640, 480), None,
                                            None, flags=cv2.CALIB_FIX_ASPECT_RATIO)
            row.append(f"half-size {half} px {Kh[0, 0] - fx:+.2f}, {Kh[1, 2] - cy:+.2f}")
        print(f"    blur {blur} px, JPEG {quality or '-'}: " + "  ".join(row))


def oblique() -> None:
    """Cameras not square to the robot's plane (exact perspective, lens k1 −0.1): the take-off
    with the lens calibration alone and with the plane's pose from one photo of a board lying
    in the robot's plane, as tests/test_calibrate.py renders them."""
    import shutil
    import warnings

    from pipeline.calibrate import plane_pose
    from pipeline.synthetic.scenes import oblique_trial

    print("\noblique camera: take-off velocity / knee angle error, largest link-length change "
          "(warning above 0.3 %)")
    spec = load_robot()
    for pitch, yaw in ((5.0, 2.0), (6.0, 3.0), (8.0, -4.0)):
        tmp = Path(tempfile.mkdtemp())
        trial = oblique_trial(spec, tmp, pitch_deg=pitch, yaw_deg=yaw)
        truth = trial.truth
        cam, _ = calibrate_camera(trial.boards, pattern=(9, 6), square_m=0.025)
        with_plane = plane_pose(cam, trial.plane_photo, kind="checkerboard", pattern=(9, 6),
                                square_m=0.025)
        for label, camera in (("lens only", cam), ("plane photo", with_plane)):
            with warnings.catch_warnings(record=True) as seen:
                warnings.simplefilter("always")
                s = analyse_video(trial.video, spec=spec, camera=camera).summary.to_dict()
            warned = any("--plane" in str(w.message) for w in seen)
            to, tt = s["takeoff"], truth["takeoff"]
            change = s["calibration"]["scale_change"]["change"]
            dv = to["com_vertical_velocity_mps"] / tt["com_vertical_velocity_mps"] - 1
            print(f"  pitch {pitch:+.0f}° yaw {yaw:+.0f}°, {label:11}: velocity "
                  f"{100 * dv:+.3f} %, "
                  f"knee angle {to['knee_angle_deg'] - tt['knee_angle_deg']:+.3f}°, links "
                  f"{100 * change:+.2f} %{', warned' if warned else ''}")
        shutil.rmtree(tmp, ignore_errors=True)


def tracking() -> None:
    motion = _long_trial()
    print("\ntracking on in-memory rendered frames (640×480, σ = 2): RMS error (px)")
    for label, sensor, frames, seed, suffix in (
            ("static frames", Sensor(noise_sigma=2.0), 30, 3, ""),
            ("1 ms exposure", Sensor(noise_sigma=2.0, exposure_s=1e-3), 160, 4, "_exp")):
        clip = RenderedClip(FrameRenderer(motion, default_camera(), seed=seed, sensor=sensor),
                            frames)
        pos = track(clip).positions()
        phase = clip.truth["phase"].to_numpy()
        parts = []
        for name in ("hold", "acceleration", "flight"):
            e = np.concatenate([np.hypot(pos[:, k, 0] - clip.truth[f"{j}_x_px{suffix}"],
                                         pos[:, k, 1] - clip.truth[f"{j}_y_px{suffix}"]
                                         )[phase == name] for k, j in enumerate(col.JOINTS)])
            e = e[np.isfinite(e)]
            if len(e):
                parts.append(f"{name} {np.sqrt(np.mean(e ** 2)):.4f} ({len(e)} points)")
        print(f"  {label:14}: " + ", ".join(parts))


def kinematics(realisations: int) -> None:
    spec = load_robot()
    motion, clips = blurred_footage(spec)
    to = motion.stance.takeoff
    rows = []
    for seed in range(realisations):
        _, _, kin = measure_source(clips.source(seed=100 + seed), spec)
        angle = kin.takeoff_angle.value - to.knee_angle_rad
        dv = kin.takeoff_com_vy.value - to.com_vy_mps
        rows.append({
            "take-off frame": kin.takeoff_frame - motion.takeoff_time_s * kin.fps,
            "angle °": math.degrees(angle),
            "v %": 100 * dv / to.com_vy_mps,
            "smoother v %": 100 * (kin.smoother_com_vy.value / to.com_vy_mps - 1),
            "charged °": math.degrees(kin.charged_angle.value) - 25.0,
            "release frame": kin.release_frame - motion.release_time_s * kin.fps,
            "angle in 2 sd": abs(angle) <= 2 * kin.takeoff_angle.sd,
            "v in 2 sd": abs(dv) <= 2 * kin.takeoff_com_vy.sd})
    t = pd.DataFrame(rows)
    print(f"\nkinematics on {realisations} noise realisations of the rendered demonstrator "
          "(400×480, σ = 2, 1 ms blur)")
    for name in t.columns:
        if name.endswith("2 sd"):
            print(f"  truth within ±2 sd, {name[:-8]:13}: {int(t[name].sum())}/{len(t)}")
        else:
            e = t[name].to_numpy(float)
            print(f"  {name:14} error: largest {np.abs(e).max():.3f}, mean {e.mean():+.3f}")


def fit_recovery(seeds: int) -> None:
    spec = load_robot()
    true, _, clips = stiff_damped_footage(spec)
    k, c = true.stiffness_per_knee_Nm_per_rad, true.damping_per_knee_Nms_per_rad
    theta0 = math.degrees(true.natural_angle_rad)
    print(f"\nfit on {seeds} noise realisations: stiffness {k:.2f} N m/rad (spec "
          f"{spec.stiffness_per_knee_Nm_per_rad:g}), natural angle {theta0:g}°, damping "
          f"{c:g} N m s/rad")
    print(f"{'seed':>4}{'k error %':>11}{'k sd %':>8}{'θ0 error °':>12}{'θ0 sd °':>9}"
          f"{'c error %':>11}{'c sd %':>8}")
    worst = np.zeros(3)
    for seed in range(1, seeds + 1):
        _, _, kin = measure_source(clips.source(seed=seed), spec)
        f = fit(kin, spec)
        e = (100 * (f.stiffness_per_knee.value / k - 1),
             math.degrees(f.natural_angle.value) - theta0,
             100 * (f.damping_per_knee.value / c - 1))
        worst = np.maximum(worst, np.abs(e))
        print(f"{seed:4d}{e[0]:+11.2f}{100 * f.stiffness_per_knee.sd / k:8.2f}{e[1]:+12.2f}"
              f"{math.degrees(f.natural_angle.sd):9.2f}{e[2]:+11.1f}"
              f"{100 * f.damping_per_knee.sd / c:8.1f}")
    print(f"largest errors: stiffness {worst[0]:.2f} %, natural angle {worst[1]:.2f}°, damping "
          f"{worst[2]:.1f} % (targets: 3 %, 2°)")


def motion() -> None:
    looks = scene_matrix(2, seed=11)
    print("\nleaning and turning robots (errors: measured - truth; in brackets the reported sd)")
    print(f"{'trial':46}{'take-off fr':>16}{'angle °':>16}{'v %':>16}{'efficiency':>18}"
          f"{'launch °':>16}   turn at take-off °: measured (sd) true; knee angle as seen")
    cases = [(f"{looks[0].kind}, lean +5°", leaning(looks[0], 5.0), "flight"),
             (f"{looks[1].kind}, lean -15°", leaning(looks[1], -15.0), "flight"),
             (f"{looks[1].kind}, lean -15°, standing", leaning(looks[1], -15.0), "standing")]
    cases += [(f"{looks[k].kind}, turn {r:g}°/s",
               replace(looks[k], name=f"{looks[k].name}_turn{r:g}", yaw_rate_degps=r),
               "standing") for k, r in ((0, 0.0), (1, 100.0), (0, 200.0), (0, 400.0))]
    with tempfile.TemporaryDirectory() as tmp:
        for label, case, gravity in cases:
            e = evaluate(case, tmp, gravity=gravity)
            if e.error is not None:
                print(f"{label:46}refused: {e.error}")
                continue
            to = e.takeoff
            line = (f"{label:46}{to.frame:+8.3f} ({to.frame_sd:.3f})"
                    f"{to.angle_deg:+8.3f} ({to.angle_sd_deg:.3f})"
                    f"{to.velocity_percent:+8.3f} ({to.velocity_sd_percent:.3f})"
                    f"{to.efficiency:+9.4f} ({to.efficiency_sd:.4f})"
                    f"{to.launch_angle_deg:+8.2f} ({to.launch_angle_sd_deg:.2f})")
            turn = e.out_of_plane
            if case.yaw_rate_degps or gravity == "standing":
                rows = pd.read_csv(Path(tmp) / f"{case.name}.truth.csv")
                truth = json.loads((Path(tmp) / f"{case.name}.truth.json").read_text())
                true = float(np.interp(truth["takeoff"]["frame"], rows["frame"],
                                       rows["yaw_deg"]))
                seen = to.angle_deg + (turn["knee_angle_effect_deg"] if turn["corrected"]
                                       else 0.0)
                line += (f"   {turn['takeoff_deg']:.2f} ({turn['takeoff_sd_deg']:.2f}) "
                         f"{true:.2f}; {seen:+.3f}{'' if turn['corrected'] else ' (as measured)'}")
            print(line + ("; warns" if e.warnings else ""))


def kinds(seeds: list[int]) -> None:
    """The matrix of filmed hops (prismatic hoppers and batons, ``tests/test_kinds.py``) of
    each seed, and the demonstrator sample measured as a marker set without a model."""
    from pipeline.analysis import analyse_video
    from pipeline.robot import load_robot
    from pipeline.synthetic.hopper import hopper_matrix

    print("\nrobot kinds (errors: measured - truth; in brackets the reported sd; the leaning "
          "hops with --gravity flight)")
    print(f"{'seed, hop':34}{'take-off fr':>17}{'stroke':>22}{'v %':>17}{'efficiency':>19}"
          f"{'launch °':>16}   class (truth)")
    met = total = 0
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            for case in hopper_matrix(seed=seed):
                path, truth = case.render(tmp)
                r = analyse_video(path, spec=case.spec,
                                  gravity="flight" if case.lean_deg else "standing")
                s, tt = r.summary, truth["takeoff"]
                to = s.takeoff
                fps = truth["fps"]
                if case.spec.kind == "baton":
                    stroke, true, unit, scale = to.rod_angle, tt["rod_angle_deg"], "°", 1.0
                else:
                    stroke, true, unit, scale = to.spring_length, tt["spring_length_m"], "mm", 1e3
                errors = dict(frame=(to.frame - tt["frame"], to.time.sd * fps),
                              v=(100 * (to.com_vertical_velocity.value
                                        / tt["com_vertical_velocity_mps"] - 1),
                                 100 * to.com_vertical_velocity.sd
                                 / tt["com_vertical_velocity_mps"]),
                              eff=(s.efficiency.value - truth["efficiency"], s.efficiency.sd),
                              launch=(to.launch_angle.value - tt["launch_angle_deg"],
                                      to.launch_angle.sd))
                ok = (abs(errors["frame"][0]) <= 0.15 and abs(errors["v"][0]) <= 0.5
                      and abs(errors["eff"][0]) <= 0.005
                      and all(abs(e) <= 3 * sd + 1e-9 for e, sd in errors.values())
                      and (not case.lean_deg or abs(errors["launch"][0]) <= 0.5))
                met, total = met + ok, total + 1
                print(f"{seed:>2} {case.name} {case.kind:27}"
                      f"{errors['frame'][0]:+8.3f} ({errors['frame'][1]:.3f})"
                      f"{(stroke.value - true) * scale:+10.3f} ({stroke.sd * scale:.3f}) {unit:2}"
                      f"{errors['v'][0]:+8.3f} ({errors['v'][1]:.3f})"
                      f"{errors['eff'][0]:+9.4f} ({errors['eff'][1]:.4f})"
                      f"{errors['launch'][0]:+8.2f} ({errors['launch'][1]:.2f})"
                      f"   {to.classification} ({tt['classification']})"
                      + ("" if ok else "   short of a target"))
    print(f"{met} of {total} hops meet every target (take-off within 0.15 frame, CoM velocity "
          "within 0.5 %, efficiency within 0.005, each within 3 sd; a leaning hop's launch "
          "angle within 0.5°)")
    truth = json.loads((SAMPLES / "demonstrator.truth.json").read_text())
    rows = pd.read_csv(SAMPLES / "demonstrator.truth.csv").iloc[0]
    points = {j: (float(rows[f"{j}_x_px"]), float(rows[f"{j}_y_px"])) for j in "BADF"}
    with tempfile.TemporaryDirectory() as tmp:
        links = "".join(f'[[links]]\nbetween = ["{a}", "{b}"]\nmass_kg = 0.00405\n'
                        + ("length_m = 0.15\n" if (a, b) == ("B", "A") else "")
                        for a, b in (("B", "A"), ("B", "D"), ("A", "F"), ("D", "F")))
        spec_path = Path(tmp) / "markers.toml"
        spec_path.write_text(f'name = "demonstrator as markers"\nkind = "markers"\n'
                             f'ground = ["F"]\nstored_energy_J = {truth["stored_energy_J"]!r}'
                             f"\n[masses_kg]\nB = 0.1155\nA = 0.0317\nD = 0.0317\n"
                             f"F = 0.0105\n{links}")
        r = analyse_video(SAMPLES / "demonstrator.mp4", spec=load_robot(spec_path),
                          points=points)
    s, tt = r.summary, truth["takeoff"]
    v, v_true = s.takeoff.com_vertical_velocity, tt["com_vertical_velocity_mps"]
    print(f"demonstrator.mp4 as a marker set, model-free: take-off frame "
          f"{s.takeoff.frame - tt['frame']:+.3f} ({s.takeoff.time.sd * 1e3:.3f}), CoM velocity "
          f"{100 * (v.value / v_true - 1):+.3f} % ({100 * v.sd / v_true:.3f}), efficiency "
          f"{s.efficiency.value - truth['efficiency']:+.4f} ({s.efficiency.sd:.4f}), class "
          f"{s.classification}")


def flights(seeds: list[int]) -> None:
    """The matrix of rendered flights (:func:`pipeline.synthetic.flight.flight_matrix`) of
    each seed, through the flight camera's fisheye calibrated from 20 rendered boards, each
    flight's plane from a photo of a board lying in its robot's plane."""
    from pipeline import G_MPS2
    from pipeline.calibrate import plane_pose
    from pipeline.flight import analyse_flight
    from pipeline.synthetic.flight import flight_camera, flight_matrix

    print("\nflights (errors: measured - truth; in brackets the reported sd)")
    print(f"{'seed, flight':16}{'fps':>5}{'marker':>7}{'tumble':>8}{'B apex mm':>20}"
          f"{'%':>8}{'apex time ms':>18}{'CoM rise mm':>20}{'g %':>8}{'rotation °/s':>16}")
    met = total = 0
    spec = load_robot()
    with tempfile.TemporaryDirectory() as tmp:
        boards = render_checkerboards(flight_camera(), Path(tmp) / "boards", n_images=20,
                                      square_m=0.03, seed=1)
        lens, _ = calibrate_camera(boards.paths, pattern=(9, 6), square_m=0.03, lens="fisheye")
        for seed in seeds:
            for case in flight_matrix(seed=seed):
                photo = render_checkerboards(case.camera, Path(tmp) / case.name, prefix="plane",
                                             square_m=0.06,
                                             poses=[case.camera.plane_pose((-0.3, 0.75))])
                camera = plane_pose(lens, photo.paths[0], kind="checkerboard", pattern=(9, 6),
                                    square_m=0.06)
                path, truth = case.render(tmp)
                result = analyse_flight(path, spec=spec, camera=camera)
                f, t = result.flight_summary(), truth["flight"]
                apex = f.top_apex_clearance_m - t["top_apex_clearance_m"]
                when = f.top_apex_time_s - t["top_apex_time_s"]
                gain = f.com_apex_gain_m - t["com_apex_gain_m"]
                g = f.gravity_mps2 / G_MPS2 - 1
                turn = f.rotation_rate_degps - t["rotation_rate_degps"]
                ok = (abs(apex) <= 0.005 * t["top_apex_clearance_m"]
                      and abs(apex) <= 3 * f.top_apex_clearance_sd_m and abs(when) <= 5e-3
                      and abs(gain) <= 3 * f.com_apex_gain_sd_m and abs(g) <= 0.01)
                met, total = met + ok, total + 1
                print(f"{seed:>2} {case.name:13}{case.sensor.fps:5.0f}"
                      f"{case.scene.marker_diameter_px:6.1f}{case.tumble_degps:8.0f}"
                      f"{apex * 1e3:+10.2f} ({f.top_apex_clearance_sd_m * 1e3:.2f})"
                      f"{100 * apex / t['top_apex_clearance_m']:+8.3f}"
                      f"{when * 1e3:+9.2f} ({f.top_apex_time_sd_s * 1e3:.2f})"
                      f"{gain * 1e3:+10.2f} ({f.com_apex_gain_sd_m * 1e3:.2f})"
                      f"{100 * g:+8.3f}{turn:+9.2f} ({f.rotation_sd_degps:.2f})"
                      + ("" if ok else "   short of a target"))
                if not ok:
                    print("      " + _flight_shortfall(case, truth, result, path))
    print(f"{met} of {total} flights meet every target (B's apex within 0.5 % and 3 sd, its "
          "time within 5 ms, the CoM's rise within 3 sd, the gravity within 1 %)")


def _flight_shortfall(case, truth: dict, result, path: Path) -> str:
    """What a flight short of a target shows: the truth's two highest crests of B's clearance
    (the linkage swings in flight) and F's tracking error in the three frames after the
    lift."""
    from scipy.signal import find_peaks

    from pipeline.synthetic.flight import with_drag
    from pipeline.synthetic.motion import trial_motion

    motion = with_drag(trial_motion(load_robot(), charged_angle_rad=math.radians(
        case.charged_deg), release_time_s=truth["release_time_s"],
        end_time_s=(truth["frames"] + 1) / case.sensor.fps), case.shortfall,
        tumble_degps=case.tumble_degps)
    t0 = motion.takeoff_time_s
    grid = np.arange(t0, truth["frames"] / case.sensor.fps, 1e-4)
    b = motion.joints_3d(grid)[:, 0, 1]
    crests = sorted(find_peaks(b)[0], key=lambda i: -b[i])[:2]
    rows = pd.read_csv(path.with_suffix(".truth.csv"))
    lift = int(math.ceil(t0 * case.sensor.fps))
    seen = result.tracks.positions()[lift:lift + 3, 1]
    true = rows[["F_x_px_exp", "F_y_px_exp"]].to_numpy()[lift:lift + 3]
    return ("truth's crests of B: " + ", ".join(f"{b[i] * 1e3:.3f} mm at {(grid[i] - t0) * 1e3:.1f}"
                                             " ms" for i in crests)
            + f"; F off by up to {np.nanmax(np.hypot(*(seen - true).T)):.2f} px in the three "
            "frames after the lift")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sections = {"matrix": None, "release": None, "external": external, "samples": samples,
                "render": render_truth, "calibration": calibration,
                "windows": corner_windows, "oblique": oblique, "motion": motion,
                "kinds": None, "flight": None, "tracking": tracking,
                "kinematics": None, "fit": None}
    ap.add_argument("--only", nargs="+", choices=sections, default=list(sections),
                    metavar="SECTION", help="the sections to run: " + ", ".join(sections))
    ap.add_argument("--matrix-seed", type=int, nargs="+", default=[0], metavar="S",
                    help="the scene matrix's seeds (one table each)")
    ap.add_argument("--seeds", type=int, default=8, help="noise realisations for the fit")
    ap.add_argument("--realisations", type=int, default=20,
                    help="noise realisations for the kinematics")
    args = ap.parse_args()
    sections.update(matrix=lambda: matrix(args.matrix_seed),
                    kinds=lambda: kinds(args.matrix_seed),
                    flight=lambda: flights(args.matrix_seed),
                    release=lambda: release_limit(args.matrix_seed, args.realisations),
                    kinematics=lambda: kinematics(args.realisations),
                    fit=lambda: fit_recovery(args.seeds))
    for name in sections:
        if name in args.only:
            sections[name]()


if __name__ == "__main__":
    record(main)
