"""The analysis of any set of markers without a model (``kind = "markers"``,
:class:`~pipeline.robot.MarkerSetSpec`): the markers given by hand in the first frame
(``--points``), tracked each by its own motion; the calibration by a camera file or a rigid
link (:func:`~pipeline.calibrate.calibrate_markers`); the CoM from the point masses and the
links; the release, the onset of the CoM's rise; the take-off, where the ground markers lift
(their mean height's onset, :func:`~pipeline.kinematics.measure`) and the CoM falls at g; the
take-off velocity vector from the flight's parabola; the efficiency over the stored energy
(given, or a linear spring's at the distance its markers stand apart charged) and the jump
height, each with its sd. No model is fitted, so the take-off is the foot's lift-off alone
and it is not classified (``"unclassified"``); the report says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__, progress as stages
from .calibrate import CameraCalibration, PlaneCalibration, calibrate_markers
from .errors import located
from .kinematics import Kinematics, measure
from .robot import MarkerSetSpec
from .summary import Estimate, NominalModel, NoTakeoff, QualityInfo, ScaleChange, TrialSummary
from .tracking import Tracks

__all__ = ["MarkersMeasured", "measure_markers", "markers_summary", "stored_energy"]

MODEL_FREE = "model-free: no model of this robot is fitted"


@dataclass(frozen=True, eq=False)
class MarkersMeasured:
    """What a marker set's tracks give: the calibration, the kinematics, the stored energy,
    and the markers' centre error (m)."""

    plane: PlaneCalibration
    kinematics: Kinematics
    stored: Estimate
    centre_floor_m: float
    spec: MarkerSetSpec = field(repr=False)
    world_m: np.ndarray | None = field(default=None, repr=False)
    fit: None = None                   # (no model: as a trial's result has none)
    nominal: None = None


def stored_energy(spec: MarkerSetSpec, world: np.ndarray, static_frames: int,
                  floor_m: float) -> Estimate:
    """The stored energy: the spec's, or its spring's ½k(d − s)² at the distance ``s`` its two
    markers stand apart in the still frames (whose sd counts two centres' error over it)."""
    if spec.spring is None:
        return Estimate(spec.stored_energy_J, 0.0, "J")
    sp = spec.spring
    i, j = (spec.joints.index(n) for n in sp.between)
    apart = np.linalg.norm(world[:static_frames, i] - world[:static_frames, j], axis=-1)
    s = float(np.nanmean(apart))
    s_sd = math.hypot(float(np.nanstd(apart)) / math.sqrt(max(np.isfinite(apart).sum(), 1)),
                      math.sqrt(2.0) * floor_m)
    gap = sp.natural_length_m - s
    return Estimate(0.5 * sp.stiffness_N_per_m * gap * gap,
                    sp.stiffness_N_per_m * abs(gap) * s_sd, "J")


def measure_markers(tracks: Tracks, video: Path, spec: MarkerSetSpec, *,
                    camera: CameraCalibration | None = None, exposure_s: float | None = None,
                    roll: Estimate | None = None) -> MarkersMeasured:
    """Calibration, kinematics and stored energy of a marker set's tracks (the exposure,
    unless given, from the markers' smear); ``roll``: the vertical to use instead of the
    image's (``--gravity flight``)."""
    from dataclasses import replace

    stages.stage("smoothing")
    with located(video):
        pos = tracks.positions_at_frame_times()
        plane = calibrate_markers(pos, spec, camera=camera,
                                  image_size=(tracks.width, tracks.height) if tracks.width
                                  else None, pixel_size=tracks.pixel_size,
                                  centre_floor=tracks.centre_floor)
        if roll is not None:
            plane = replace(plane, roll_rad=roll.value, roll_sd_rad=roll.sd,
                            roll_source="flight")
        world = plane.to_world(pos)
        standing = np.nanmedian(world[:plane.static_frames], axis=0)
        span = max(float(np.linalg.norm(a - b)) for k, a in enumerate(standing)
                   for b in standing[k + 1:])
        spec = spec.replace(span_m=span)
        if exposure_s is None and math.isfinite(tracks.exposure_frames):
            exposure_s = tracks.exposure_frames / tracks.fps
        floor_m = tracks.centre_floor * plane.metres_per_px
        kin = measure(world, fps=tracks.fps, spec=spec, static_frames=plane.static_frames,
                      scale_sd_rel=plane.scale_sd_rel, exposure_s=exposure_s,
                      position_floor_m=floor_m)
        stored = stored_energy(spec, world, kin.static_frames, floor_m)
    return MarkersMeasured(plane, kin, stored, floor_m, spec, world)


def markers_summary(video: Path, spec: MarkerSetSpec, tracks: Tracks, m: MarkersMeasured, *,
                    frame_offset: int = 0, exposure_source: str = "blur",
                    name: str | None = None) -> TrialSummary:
    """What was measured of a marker set, as written to ``summary.json``: the keys every kind
    has (the take-off's time, velocity vector and class, the efficiency, the jump height),
    ``model`` and ``fit`` null-valued (no model), ``quality.spec`` saying the analysis is
    model-free."""
    from .analysis import (measured_takeoff, robot_info, smoother_fits, tracking_info,
                           video_info)
    from .capture import frames_at

    plane, kin = m.plane, m.kinematics
    t0 = frame_offset / kin.fps
    release = kin.release_time            # the onset of the CoM's rise: no model to start
    common = dict(
        trial=name or video.stem, program_version=__version__,
        video=video_info(video, tracks, kin.fps, frame_offset),
        robot=robot_info(spec, m.spec), stored_energy=m.stored,
        release=release.after(t0),
        release_frame=frame_offset + float(frames_at(release.value, tracks.frame_offsets_s,
                                                     kin.fps)),
        release_onset=release.after(t0),
        model=NominalModel(takeoff_knee_angle_deg=None, com_vertical_velocity_mps=None,
                           efficiency=None),
        fit=None,
        calibration=plane.info(centre_floor_m=m.centre_floor_m, scale_change=ScaleChange(
            change=math.nan, sd=math.nan, frame=-1)),        # (no links to watch: not made)
        tracking=tracking_info(tracks, kin.exposure_s, exposure_source),
        quality=QualityInfo(
            knee_difference_deg=None, link_length_spread=0.0, axis_check_deg=None,
            smoothers=smoother_fits(kin), spec=MODEL_FREE),
        classification=kin.classification)
    if not kin.took_off:
        return TrialSummary(
            **common, acceleration_start_time_s=None, takeoff=None, efficiency=None,
            jump_height=None, normalised_jump_height=None, measured_vs_model_percent=None,
            no_takeoff=NoTakeoff(reason=kin.no_takeoff_reason, nominal_model=MODEL_FREE,
                                 fitted_model=MODEL_FREE),
            loss_budget_reason="the loss budget is the rhomboid linkage's")
    measured = measured_takeoff(kin, tracks, plane.roll_sd_rad, {},
                                mass_kg=spec.total_mass_kg, stored=m.stored,
                                length_m=m.spec.characteristic_length_m,
                                fitted_release=release,
                                fitted_takeoff=Estimate(math.nan, math.nan, "s"),
                                frame_offset=frame_offset)
    return TrialSummary(**common, **measured.blocks(), measured_vs_model_percent=None,
                        loss_budget_reason="the loss budget is the rhomboid linkage's")


def markers_warnings(video: Path, spec: MarkerSetSpec, s: TrialSummary, m: MarkersMeasured
                     ) -> list[str]:
    """What a marker set's analysis warns of: an efficiency above 1, and the clip's
    cross-checks (the flight's fall against g and against the vertical used)."""
    from .analysis import cross_checks

    out = []
    if s.efficiency is not None and s.efficiency.value > 1.0:
        out.append(f"{video}: the efficiency {s.efficiency.value:.3f} ± {s.efficiency.sd:.3f} is "
                   f"above 1 (more kinetic energy than robot spec {spec.source} says is "
                   "stored): check its stored_energy_J or spring")
    return out + cross_checks(video, spec, m.plane, m.kinematics, m.centre_floor_m)
