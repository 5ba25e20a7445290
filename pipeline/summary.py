"""The results of one trial, typed: :class:`TrialSummary`, written as ``summary.json``.

Every measured value is an :class:`Estimate` (value, standard deviation, unit). In
``summary.json`` an estimate becomes two keys, ``<name>_<unit>`` and ``<name>_sd_<unit>``
(``efficiency`` and ``efficiency_sd`` for a value without unit), unless the field names its
keys; times are in s from the video's first frame, frames 0-based and fractional. The fields'
comments below are the keys' documentation.

:data:`QUANTITIES` describes the headline results once — their place in ``summary.json``,
label, unit and decimals — for the terminal table, the HTML report and the batch tables.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

__all__ = ["Estimate", "TrialSummary", "Takeoff", "NoTakeoff", "NominalModel", "Comparison",
           "FitParameters", "FitSummary", "VideoInfo", "RobotInfo", "CalibrationInfo",
           "ScaleChange", "TrackingInfo", "Gap", "QualityInfo", "SmootherFit", "LossBudget",
           "BudgetLine", "OutOfPlane", "Quantity", "QUANTITIES", "summary_rows", "FlightSummary",
           "FlightClipSummary"]


@dataclass(frozen=True)
class Estimate:
    """A measured value and its standard deviation (one sd), in ``unit``: the suffix of its
    ``summary.json`` keys (``deg``, ``mps``, ``J``, …; empty for a ratio)."""

    value: float
    sd: float
    unit: str = ""

    def __post_init__(self) -> None:          # plain floats, whatever computed them
        object.__setattr__(self, "value", float(self.value))
        object.__setattr__(self, "sd", float(self.sd))

    def keys(self, name: str) -> tuple[str, str]:
        suffix = f"_{self.unit}" if self.unit else ""
        return f"{name}{suffix}", f"{name}_sd{suffix}"

    def in_degrees(self) -> "Estimate":
        """This angle, in radians, in degrees."""
        if self.unit != "rad":
            raise ValueError(f"in_degrees: an angle in rad, not {self.unit or 'a ratio'}")
        return Estimate(math.degrees(self.value), math.degrees(self.sd), "deg")

    def after(self, offset: float) -> "Estimate":
        """This instant (or value) ``offset`` later: the sd is the same."""
        return Estimate(offset + self.value, self.sd, self.unit)


def plain(value):
    """``value`` in Python's own types: numpy's scalars as ``float``, ``int`` or ``bool``,
    arrays as lists, through lists, tuples and mappings."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return type(value)(plain(v) for v in value)
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value


class Record:
    """A block of ``summary.json``: a frozen dataclass whose numbers are plain Python ones,
    whatever computed them (:func:`plain`)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, plain(getattr(self, f.name)))


def keyed(value_key: str, sd_key: str, unit: str, **kw):
    """A field holding an :class:`Estimate` in ``unit`` under keys other than the default."""
    return field(metadata={"keys": (value_key, sd_key), "unit": unit}, **kw)


def estimate(unit: str, *, omit: bool = False, **kw):
    """A field holding an :class:`Estimate` (or ``None``) in ``unit``: what its keys are
    named after when it is ``None``; with ``omit``, a ``None`` has no keys (a value only some
    robot kinds have: ``takeoff.spring_length_m``)."""
    return field(metadata={"unit": unit, "omit_if_none": omit}, **kw)


def kind_estimate(unit: str):
    """An :class:`Estimate` field that only some robot kinds have: left out where ``None``."""
    return estimate(unit, omit=True, default=None)


OMIT_IF_NONE = {"omit_if_none": True}


def _keys(f: dataclasses.Field) -> tuple[str, str]:
    """The ``summary.json`` keys of an :class:`Estimate` field: its value's and its sd's."""
    return f.metadata.get("keys") or Estimate(0.0, 0.0, f.metadata["unit"]).keys(f.name)


def to_json(obj) -> Any:
    """``summary.json``'s mapping of a dataclass of this module (fields in order), and of
    the lists and mappings that hold them."""
    if isinstance(obj, list):
        return [to_json(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_json(v) for k, v in obj.items()}
    if not dataclasses.is_dataclass(obj):
        return obj
    if hasattr(obj, "json"):
        return obj.json()
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if value is None and f.metadata.get("omit_if_none"):
            continue
        if "unit" in f.metadata:
            value_key, sd_key = _keys(f)
            out[value_key] = None if value is None else value.value
            out[sd_key] = None if value is None else value.sd
        else:
            out[f.name] = to_json(value)
    return out


def _finite(value):
    """``value`` with every non-finite float (NaN: not measured) made ``None``, through
    lists and mappings."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [_finite(v) for v in value]
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    return value


def from_json(cls, data: Any):
    """The dataclass ``cls`` of this module from its ``summary.json`` mapping
    (:func:`to_json`'s inverse); a key the mapping lacks takes the field's default, and a
    missing key without one is a :class:`KeyError` naming it."""
    if hasattr(cls, "from_json"):
        return cls.from_json(data)
    if not isinstance(data, dict):
        raise TypeError(f"{cls.__name__}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    kw: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if "unit" in f.metadata:
            value_key, sd_key = _keys(f)
            if value_key not in data and _has_default(f):
                continue
            value = data[value_key]
            optional = type(None) in typing.get_args(kind)
            if value is None and optional:
                kw[f.name] = None
            else:                      # a value not measured (null) is NaN
                kw[f.name] = Estimate(math.nan if value is None else value,
                                      math.nan if data[sd_key] is None else data[sd_key],
                                      f.metadata["unit"])
            continue
        if f.name not in data:
            if _has_default(f):
                continue
            raise KeyError(f"{cls.__name__}.{f.name}")
        kw[f.name] = _typed(kind, data[f.name])
    return cls(**kw)


def _has_default(f: dataclasses.Field) -> bool:
    return f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING


def _typed(kind, value):
    """``value`` read from JSON as the type ``kind`` says (dataclasses of this module, lists
    and mappings of them, optional ones; anything else as it is)."""
    if value is None:
        return None
    args = [a for a in typing.get_args(kind) if a is not type(None)]
    origin = typing.get_origin(kind)
    if origin in (typing.Union, types.UnionType) and len(args) == 1:
        return _typed(args[0], value)
    if dataclasses.is_dataclass(kind):
        return from_json(kind, value)
    if origin is list and args and dataclasses.is_dataclass(args[0]):
        return [from_json(args[0], v) for v in value]
    if origin is dict and len(args) == 2 and dataclasses.is_dataclass(args[1]):
        return {k: from_json(args[1], v) for k, v in value.items()}
    return value


@dataclass(frozen=True, kw_only=True)
class VideoInfo(Record):
    """``video``: the clip as read."""

    path: str
    fps: float                     # the capture rate used
    frames: int | None
    width: int | None              # px (None for imported tracks)
    height: int | None
    container_fps: float | None    # what the container said
    reader: str | None             # pyav, opencv, images, mraw, cine, or the import format
    first_frame_analysed: int      # --frames START
    bit_depth: int
    first_frame_number: int | None  # relative to the camera's trigger, from its header
    header_exposure_s: float | None
    missing_frames: list           # places on the clock no frame fills (an image
    #                                sequence's numbering, or the container's timestamps, skip)
    repeated_frames: list = field(default_factory=list)   # frames whose timestamp repeats the
    #                                previous one's (left out)
    timing_faults: list = field(default_factory=list)     # faults the motion shows (a frame
    #                                repeated or dropped), mended: frame, kind, shift, what
    capture_jitter_sd_s: float | None = None   # frames captured at uneven times (the
    #                                container's timestamps): their sd off an even clock
    rolling_shutter_s: float | None = None     # the rows' readout time each marker was timed
    #                                by (None: a global shutter)
    readout: str | None = None                 # top-down or bottom-up


@dataclass(frozen=True, kw_only=True)
class RobotInfo(Record):
    """``robot``: the spec the trial was analysed with."""

    name: str
    spec: str                      # the spec file
    total_mass_kg: float
    body_mass_fraction: float
    lean_deg: float = 0.0          # its B–F axis from the vertical used, standing (+: towards
    #                                +x); the models' gravity along the axis is g·cos(lean)
    kind: str = "rhomboid"         # rhomboid, prismatic, baton or markers (robot.KINDS)


@dataclass(frozen=True, kw_only=True)
class Takeoff(Record):
    """``takeoff`` (``null`` when the robot never leaves the ground)."""

    time: Estimate = estimate("s")     # the foot's lift-off and the fitted model's take-off
    #                                    weighed by their inverse variances
    frame: float
    knee_angle: Estimate | None = kind_estimate("deg")    # the rhombus's
    spring_length: Estimate | None = kind_estimate("m")   # a prismatic hopper's B–F length
    rod_angle: Estimate | None = kind_estimate("deg")     # a baton's, from the ground
    com_vertical_velocity: Estimate = estimate("mps")     # the flight's parabola, known g
    com_horizontal_velocity: Estimate | None = estimate("mps", default=None)
    #                                    the flight's straight line across (+: towards +x)
    com_speed: Estimate | None = estimate("mps", default=None)       # of the two
    launch_angle: Estimate | None = estimate("deg", default=None)
    #                                    from the horizontal (+x), anticlockwise: 90 straight up,
    #                                    below 90 leaning towards +x; its sd leaves out the
    #                                    scale (shared by both velocities)
    energy_fractions: dict | None = None   # measured at the take-off, of the stored energy:
    #                                        ke_y_com (the efficiency), ke_x_com, gpe (the
    #                                        CoM's rise from the charged pose)
    energy_fractions_sd: dict | None = None
    classification: str                # premature, idealised or delayed
    acceleration_time_s: float         # from the release
    lift: Estimate = keyed("lift_time_s", "lift_sd_s", "s")      # the foot's lift-off alone
    model: Estimate = keyed("model_time_s", "model_sd_s", "s")   # the fitted model's take-off
    lift_vs_model_sd: float                                      # their distance in sds
    ground_reaction: Estimate = keyed("ground_reaction_time_s", "ground_reaction_sd_s", "s")
    #                                    the CoM's acceleration reaching −g (cross-check)
    lift_vs_ground_reaction_sd: float
    com_acceleration_at_takeoff: Estimate = estimate("mps2")     # stance side
    smoother_com_vertical_velocity: Estimate = estimate("mps")   # the RTS smoother's
    flight_com_acceleration: Estimate = estimate("mps2")         # ≈ −g


@dataclass(frozen=True, kw_only=True)
class NominalModel(Record):
    """``model``: the spec's model (the linkage's, or the kind's) from the measured charge."""

    takeoff_knee_angle_deg: float | None           # null for a robot without knees
    com_vertical_velocity_mps: float | None
    efficiency: float | None
    takeoff_time_after_release_s: float | None = None
    jump_height_m: float | None = None
    classification: str | None = None
    energy_fractions: dict | None = None   # gpe, ke_y_com, epe_residual, ke_x, ke_y_relative,
    #                                        ke_rot, dissipated: fractions of the stored energy
    no_takeoff_reason: str | None = None   # when the spec as given would not leave the ground
    takeoff_spring_length_m: float | None = None   # a prismatic hopper's (else left out)
    takeoff_rod_angle_deg: float | None = None     # a baton's (else left out)

    def json(self) -> dict:
        if self.no_takeoff_reason is not None:
            return {"takeoff_knee_angle_deg": None, "com_vertical_velocity_mps": None,
                    "efficiency": None, "energy_fractions": None,
                    "no_takeoff_reason": self.no_takeoff_reason}
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name != "no_takeoff_reason" and not (
                    f.name in KIND_KEYS and getattr(self, f.name) is None)}


KIND_KEYS = ("takeoff_spring_length_m", "takeoff_rod_angle_deg")
"""Plain keys only some robot kinds have: left out of ``summary.json`` where ``None``."""


@dataclass(frozen=True, kw_only=True)
class Comparison(Record):
    """``measured_vs_model_percent``: measured over the nominal model, −1, in %."""

    com_vertical_velocity: float
    efficiency: float
    takeoff_knee_angle: float | None = field(default=None, metadata=OMIT_IF_NONE)
    takeoff_spring_length: float | None = field(default=None, metadata=OMIT_IF_NONE)
    takeoff_rod_angle: float | None = field(default=None, metadata=OMIT_IF_NONE)
    acceleration_time: float


@dataclass(frozen=True, kw_only=True)
class FitParameters(Record):
    """``fit.parameters``: the linkage model fitted to the knee angle (a prismatic hopper's
    to its spring's length: its stiffness and damping)."""

    stiffness_per_knee: Estimate | None = kind_estimate("Nm_per_rad")
    natural_angle: Estimate | None = kind_estimate("deg")
    damping_per_knee: Estimate | None = kind_estimate("Nms_per_rad")    # viscous
    stiffness: Estimate | None = kind_estimate("N_per_m")               # prismatic
    damping: Estimate | None = kind_estimate("Ns_per_m")                # prismatic, viscous
    torsion_stiffness: Estimate | None = field(default=None, metadata={    # a baton's spring
        "keys": ("stiffness_Nm_per_rad", "stiffness_sd_Nm_per_rad"), "unit": "Nm_per_rad",
        "omit_if_none": True})
    torsion_damping: Estimate | None = field(default=None, metadata={      # a baton's, viscous
        "keys": ("damping_Nms_per_rad", "damping_sd_Nms_per_rad"), "unit": "Nms_per_rad",
        "omit_if_none": True})
    release: Estimate = keyed("release_time_s", "release_sd_s", "s")   # from the clip's start


@dataclass(frozen=True, kw_only=True)
class FitSummary(Record):
    """``fit``."""

    parameters: FitParameters
    rms_residual_deg: float | None = field(default=None, metadata=OMIT_IF_NONE)   # an angle's
    rms_residual_m: float | None = field(default=None, metadata=OMIT_IF_NONE)     # a length's
    points: int                               # frames fitted
    converged: bool
    takeoff_knee_angle_deg: float | None      # the fitted model's take-off
    com_vertical_velocity_mps: float | None
    takeoff_spring_length_m: float | None = field(default=None, metadata=OMIT_IF_NONE)
    takeoff_rod_angle_deg: float | None = field(default=None, metadata=OMIT_IF_NONE)


@dataclass(frozen=True, kw_only=True)
class NoTakeoff(Record):
    """``no_takeoff`` (only when the robot never leaves the ground)."""

    reason: str
    max_knee_angle: Estimate | None = kind_estimate("deg")   # the largest reached
    max_spring_length: Estimate | None = kind_estimate("m")
    max_rod_angle: Estimate | None = kind_estimate("deg")
    nominal_model: str                        # the spec's model's verdict, in words
    fitted_model: str


@dataclass(frozen=True)
class ScaleChange(Record):
    """``calibration.scale_change``: the largest change of the links' mean measured length
    from the standing robot's over the push and the early flight (a fraction), its sd, and
    the frame where it is largest (-1: none measured). Rigid links seen square-on keep their
    length; a camera askew to the robot's plane makes them seem to shrink or grow."""

    change: float
    sd: float
    frame: int


@dataclass(frozen=True, kw_only=True)
class CalibrationInfo(Record):
    """``calibration``: pixels to metres in the robot's plane, and where each part came
    from."""

    scale_m_per_px: float
    scale_source: str              # camera file, link length or plane photo
    roll_deg: float                # the image's roll from the vertical
    roll_source: str               # camera file, B-F axis, image vertical or flight
    roll_sd_deg: float = 0.0       # where the roll was measured (the flight's fall)
    origin_px: list                # the world origin (the foot standing), ideal pixels
    link_length_px: float          # the links' mean length standing
    link_spread: float             # the links' relative sd standing
    axis_check_deg: float | None   # the B–F axis against the normal of the A–D line
    static_frames: int             # frames before the release
    scale_sd_rel: float            # the scale's relative sd (0 when taken as given)
    metres_per_px: float           # one image pixel at the robot, in the plane
    camera_file: str | None
    centre_floor_m: float | None = None   # a marker centre's systematic error the fit was
    #                                       given (None in a summary written before it was)
    scale_change: ScaleChange


@dataclass(frozen=True, kw_only=True)
class Gap(Record):
    """``tracking.gaps[]``: frames ``first``…``last`` in which ``marker`` was not measured."""

    marker: str
    first: int
    last: int
    reason: str


@dataclass(frozen=True, kw_only=True)
class TrackingInfo(Record):
    """``tracking``: the markers as tracked (or imported)."""

    markers: str                   # light, dark, quadrant or imported
    units: str                     # of the positions (px, or an imported file's unit)
    marker_diameter_px: float
    noise_sigma: float             # the image noise (grey levels)
    exposure_s: float
    exposure_source: str           # given, header, blur or none
    gaps: list[Gap]
    lost: dict                     # marker → the frame from which it is lost for good
    colour: str | None = None      # a colour video's markers read through this projection of
    #                                its colour (a sticker colour's, fitted: Fisher's), None:
    #                                the luma
    colour_weights_bgr: list | None = None    # grey = weights · (b, g, r) + offset
    colour_offset: float | None = None


@dataclass(frozen=True, kw_only=True)
class SmootherFit(Record):
    """``quality.smoothers.<series>``: an RTS smoother's process and measurement noise and
    its mean normalised innovation squared (≈ 1 when consistent)."""

    q: float
    r: float
    nis: float


@dataclass(frozen=True, kw_only=True)
class QualityInfo(Record):
    """``quality``: the checks of the measurement."""

    knee_difference_deg: float | None   # mean |θ_A − θ_D| (null without knees)
    link_length_spread: float
    axis_check_deg: float | None
    smoothers: dict[str, SmootherFit]
    spec: str = "fits"             # or "spec does not fit: <why>"
    out_of_plane: OutOfPlane | None = None   # null without a take-off (pipeline.turn)


@dataclass(frozen=True, kw_only=True)
class OutOfPlane(Record):
    """``quality.out_of_plane``: how far the robot turned about its B–F axis out of the
    camera's plane, from its links' known length (none while it stood: the scale is set
    there), at the take-off and at the end of the early flight fitted."""

    takeoff: Estimate = estimate("deg")
    flight: Estimate = estimate("deg")
    flight_frame: float                # where the flight's value is read
    corrected: bool                    # stood out of its sd at the take-off: measured again
    #                                    with the joints put back square-on
    knee_angle_effect_deg: float       # what the turn adds to the take-off knee angle seen
    #                                    as it was (foreshortening opens it)


@dataclass(frozen=True, kw_only=True)
class BudgetLine(Record):
    """``loss_budget.<value>``: one take-off value from the nominal model's down to the
    measured one, in parts (:data:`pipeline.budget.FACTORS` and ``residual``) that add up to
    measured − nominal."""

    nominal: float
    measured: float
    parts: dict[str, Estimate]

    def json(self) -> dict:
        return {"nominal": self.nominal, "measured": self.measured,
                **{name: p.value for name, p in self.parts.items()},
                **{f"{name}_sd": p.sd for name, p in self.parts.items()}}

    @classmethod
    def from_json(cls, data: dict) -> "BudgetLine":
        names = [k for k in data if k not in ("nominal", "measured") and
                 not k.endswith("_sd")]
        return cls(nominal=data["nominal"], measured=data["measured"],
                   parts={n: Estimate(data[n], data[f"{n}_sd"]) for n in names})


@dataclass(frozen=True, kw_only=True)
class LossBudget(Record):
    """``loss_budget``: the gap from the nominal model to the measured take-off in parts
    (:mod:`pipeline.budget`), per take-off value."""

    lines: dict[str, BudgetLine]          # keyed by pipeline.budget.BUDGET_QUANTITIES
    nominal_charge_given: bool            # whether the spec gave the nominal charge

    def json(self) -> dict:
        """Per value its nominal and measured value, the parts and their sds (``spring``,
        ``spring_sd``, …), and whether the spec gave the nominal charge."""
        return {**{q: line.json() for q, line in self.lines.items()},
                "nominal_charge_given": self.nominal_charge_given}

    @classmethod
    def from_json(cls, data: dict) -> "LossBudget":
        return cls(lines={k: BudgetLine.from_json(v) for k, v in data.items()
                          if k != "nominal_charge_given"},
                   nominal_charge_given=data["nominal_charge_given"])


@dataclass(frozen=True, kw_only=True)
class FlightSummary(Record):
    """``flight``: the flight measured from a second camera (:mod:`pipeline.flight`). Times
    of the apexes are after the take-off; heights above the ground (B's: its marker's
    clearance; the CoM's: its gain from the take-off to the apex). In a trial with both
    cameras, also what the high-speed clip predicts (v²/2g) and the shortfall of the
    measured gain from it, with the clips' clocks' offset (the flight clip's take-off in its
    own time less the high-speed clip's)."""

    video: str
    top_apex_clearance_m: float
    top_apex_clearance_sd_m: float
    top_apex_time_s: float
    top_apex_time_sd_s: float
    com_apex_gain_m: float
    com_apex_gain_sd_m: float
    com_apex_time_s: float
    com_apex_time_sd_s: float
    gravity_mps2: float
    gravity_sd_mps2: float
    drag_per_m: float                 # k of the CoM's deceleration k|v|v
    drag_sd_per_m: float
    takeoff_time_s: float             # in the flight clip's time
    takeoff_sd_s: float
    com_takeoff_height_m: float
    com_takeoff_vertical_velocity_mps: float
    com_takeoff_vertical_velocity_sd_mps: float
    rotation_rate_degps: float        # the B–F axis turning, + anticlockwise as seen
    rotation_sd_degps: float
    frames_fitted: int
    fit_rms_m: float
    predicted_com_apex_gain_m: float | None = field(default=None, metadata=OMIT_IF_NONE)
    predicted_com_apex_gain_sd_m: float | None = field(default=None, metadata=OMIT_IF_NONE)
    apex_gain_shortfall_m: float | None = field(default=None, metadata=OMIT_IF_NONE)
    apex_gain_shortfall_sd_m: float | None = field(default=None, metadata=OMIT_IF_NONE)
    clock_offset_s: float | None = field(default=None, metadata=OMIT_IF_NONE)


@dataclass(frozen=True, kw_only=True)
class FlightClipSummary(Record):
    """``summary.json`` of a flight clip analysed on its own (``analyse flight``)."""

    trial: str
    program_version: str
    video: VideoInfo
    robot: RobotInfo
    flight: FlightSummary
    calibration: CalibrationInfo
    tracking: TrackingInfo
    warnings: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return _finite(to_json(self))

    @classmethod
    def from_dict(cls, data: dict) -> "FlightClipSummary":
        try:
            return from_json(cls, data)
        except (KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"not a flight summary ({type(exc).__name__}: {exc})") from None


@dataclass(frozen=True, kw_only=True)
class TrialSummary(Record):
    """Everything ``summary.json`` holds, in its order. ``calibration`` (scale and its source,
    roll, origin, link length and spread, the camera file, ``scale_change``), ``tracking``
    (markers, their size and noise, exposure and its source, gaps, lost markers) and
    ``quality`` (knee difference, link spread, axis check, each smoother's q, r and NIS) are
    the stages' own mappings."""

    trial: str
    program_version: str
    video: VideoInfo
    robot: RobotInfo
    charged_knee_angle: Estimate | None = kind_estimate("deg")   # the hold's mean
    charged_spring_length: Estimate | None = kind_estimate("m")  # a prismatic hopper's
    charged_rod_angle: Estimate | None = kind_estimate("deg")    # a baton's
    stored_energy: Estimate = estimate("J")          # the spec's springs
    release: Estimate = keyed("release_time_s", "release_sd_s", "s")
    #                                           where the fitted model starts to move
    release_frame: float
    release_onset: Estimate = keyed("release_onset_time_s", "release_onset_sd_s", "s")
    #                                           the onset of the measured angle (cross-check)
    acceleration_start_time_s: float | None     # the CoM passing 0.5 m/s
    takeoff: Takeoff | None
    efficiency: Estimate | None = estimate("")   # ½ m v² / stored energy
    jump_height: Estimate | None = estimate("m")  # v²/2g
    normalised_jump_height: Estimate | None = estimate("")   # h/d, d = 2L
    model: NominalModel
    measured_vs_model_percent: Comparison | None
    fit: FitSummary | None                    # null: a model-free marker set
    calibration: CalibrationInfo
    tracking: TrackingInfo
    quality: QualityInfo
    classification: str                       # the take-off class, or "no take-off"
    no_takeoff: NoTakeoff | None = field(default=None, metadata=OMIT_IF_NONE)
    loss_budget: LossBudget | None = None
    #   the gap from the nominal model to the measured take-off in parts (pipeline.budget:
    #   efficiency, com_vertical_velocity_mps, takeoff_knee_angle_deg, each with nominal,
    #   measured, spring, damping, charge, residual and their *_sd; nominal_charge_given);
    #   null without a take-off or where it cannot be made, with the reason:
    loss_budget_reason: str | None = field(default=None, metadata=OMIT_IF_NONE)
    warnings: list = field(default_factory=list)   # what the analysis warned of, in words
    flight: FlightSummary | None = field(default=None, metadata=OMIT_IF_NONE)
    #   the flight from a second camera (a trial with both cameras: analyse --flight)

    def to_dict(self) -> dict:
        """The ``summary.json`` mapping (a value not measured, NaN inside, is ``null``: JSON
        has no NaN)."""
        return _finite(to_json(self))

    @classmethod
    def from_dict(cls, data: dict) -> "TrialSummary":
        """A ``summary.json`` mapping read back (:meth:`to_dict`'s inverse). A mapping that
        is not a summary of this program is a :class:`ValueError`."""
        try:
            return from_json(cls, data)
        except (KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"not a trial summary ({type(exc).__name__}: {exc})") from None


# ------------------------------------------------------------------------------------------
# the headline results, described once
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Quantity:
    """One headline result: where it is in ``summary.json`` (``block.name_unit``), its label,
    display unit and decimals, and how to get it from a :class:`TrialSummary`."""

    block: str                    # "" at the top level, else e.g. "takeoff"
    name: str
    json_unit: str
    label: str
    unit: str
    digits: int
    get: Callable[[TrialSummary], Estimate | None]
    kinds: tuple[str, ...] = ()   # the robot kinds that have it (empty: every kind)

    def applies(self, kind: str) -> bool:
        return not self.kinds or kind in self.kinds

    def _dotted(self, key: str) -> str:
        return f"{self.block}.{key}" if self.block else key

    @property
    def key(self) -> str:
        """Its value's key (dotted: the ``batch_summary.csv`` column)."""
        return self._dotted(Estimate(0.0, 0.0, self.json_unit).keys(self.name)[0])

    @property
    def sd_key(self) -> str:
        return self._dotted(Estimate(0.0, 0.0, self.json_unit).keys(self.name)[1])


def _takeoff(name: str) -> Callable[[TrialSummary], Estimate | None]:
    return lambda s: None if s.takeoff is None else getattr(s.takeoff, name)


def _flight(name: str) -> Callable[[TrialSummary], Estimate | None]:
    """A flight's estimate in metres (``flight.<name>_m`` and its ``_sd_m``), ``None`` without
    a flight camera's clip."""
    def get(s: TrialSummary) -> Estimate | None:
        f = s.flight
        value = None if f is None else getattr(f, f"{name}_m")
        return None if value is None else Estimate(value, getattr(f, f"{name}_sd_m"), "m")
    return get


FLIGHT_KINDS = ("rhomboid",)
"""The robot kinds whose flight a flight camera's clip measures (:mod:`pipeline.flight`)."""


def _acceleration_time(s: TrialSummary) -> Estimate | None:
    return None if s.takeoff is None else Estimate(s.takeoff.acceleration_time_s, math.nan, "s")


QUANTITIES: tuple[Quantity, ...] = (
    Quantity("takeoff", "knee_angle", "deg", "take-off knee angle", "°", 1,
             _takeoff("knee_angle"), ("rhomboid",)),
    Quantity("takeoff", "spring_length", "m", "take-off spring length", "m", 4,
             _takeoff("spring_length"), ("prismatic",)),
    Quantity("takeoff", "rod_angle", "deg", "take-off rod angle", "°", 1,
             _takeoff("rod_angle"), ("baton",)),
    Quantity("takeoff", "com_vertical_velocity", "mps", "CoM take-off velocity", "m/s", 3,
             _takeoff("com_vertical_velocity")),
    Quantity("takeoff", "com_horizontal_velocity", "mps", "CoM horizontal velocity", "m/s", 3,
             _takeoff("com_horizontal_velocity")),
    Quantity("takeoff", "com_speed", "mps", "CoM take-off speed", "m/s", 3,
             _takeoff("com_speed")),
    Quantity("takeoff", "launch_angle", "deg", "launch angle (from horizontal)", "°", 1,
             _takeoff("launch_angle")),
    Quantity("", "efficiency", "", "efficiency", "", 3, lambda s: s.efficiency),
    Quantity("", "jump_height", "m", "jump height", "m", 3, lambda s: s.jump_height),
    Quantity("", "normalised_jump_height", "", "h/d", "", 2,
             lambda s: s.normalised_jump_height),
    Quantity("takeoff", "acceleration_time", "s", "acceleration phase", "s", 4,
             _acceleration_time),
    Quantity("", "charged_knee_angle", "deg", "charged knee angle", "°", 2,
             lambda s: s.charged_knee_angle, ("rhomboid",)),
    Quantity("", "charged_spring_length", "m", "charged spring length", "m", 4,
             lambda s: s.charged_spring_length, ("prismatic",)),
    Quantity("", "charged_rod_angle", "deg", "charged rod angle", "°", 2,
             lambda s: s.charged_rod_angle, ("baton",)),
    Quantity("", "stored_energy", "J", "stored energy", "J", 3, lambda s: s.stored_energy),
    Quantity("fit.parameters", "stiffness_per_knee", "Nm_per_rad", "fitted stiffness",
             "N m/rad", 3, lambda s: s.fit.parameters.stiffness_per_knee, ("rhomboid",)),
    Quantity("fit.parameters", "stiffness", "N_per_m", "fitted stiffness", "N/m", 1,
             lambda s: s.fit.parameters.stiffness, ("prismatic",)),
    Quantity("fit.parameters", "stiffness", "Nm_per_rad", "fitted torsion stiffness",
             "N m/rad", 3, lambda s: s.fit.parameters.torsion_stiffness, ("baton",)),
    Quantity("flight", "top_apex_clearance", "m", "flight apex of B (ground clearance)", "m", 3,
             _flight("top_apex_clearance"), FLIGHT_KINDS),
    Quantity("flight", "com_apex_gain", "m", "CoM rise to the flight apex", "m", 3,
             _flight("com_apex_gain"), FLIGHT_KINDS),
    Quantity("flight", "apex_gain_shortfall", "m", "CoM rise short of v²/2g", "m", 3,
             _flight("apex_gain_shortfall"), FLIGHT_KINDS),
)
"""The headline results: the terminal's and the report's table, the batch's group means."""


STROKES = {"rhomboid": "knee_angle", "prismatic": "spring_length", "baton": "rod_angle",
           "markers": None}
"""Each robot kind's stroke: the name of its estimates (``takeoff.<name>``,
``charged_<name>``, ``no_takeoff.max_<name>``)."""


def stroke_of(s: TrialSummary, prefix: str = "") -> Estimate | None:
    """The summary's stroke estimate named ``<prefix><its kind's stroke>`` (``charged_``,
    ``takeoff``'s with ``prefix`` ``"takeoff."``, ``no_takeoff``'s ``max_``)."""
    name = STROKES[s.robot.kind]
    if name is None:                      # a marker set: no spring state
        return None
    if prefix == "takeoff.":
        return None if s.takeoff is None else getattr(s.takeoff, name)
    if prefix == "max_":
        return None if s.no_takeoff is None else getattr(s.no_takeoff, f"max_{name}")
    return getattr(s, f"{prefix}{name}")


def summary_rows(s: TrialSummary) -> list[tuple[Quantity, Estimate | None]]:
    """Each of :data:`QUANTITIES` its robot's kind has, with its estimate in ``s`` (``None``
    where it has none)."""
    return [(q, q.get(s)) for q in QUANTITIES if q.applies(s.robot.kind)]


ENERGY_LABELS = {"gpe": "gravitational (GPE)", "ke_y_com": "vertical KE of CoM",
                 "epe_residual": "residual elastic (EPE)", "ke_x": "horizontal KE",
                 "ke_x_com": "horizontal KE of CoM",
                 "ke_y_relative": "vertical KE relative to CoM", "ke_rot": "rotational KE",
                 "dissipated": "dissipated (damping)", "ke_relative": "KE relative to CoM"}
"""The parts of the energy breakdown (``energy_fractions``' keys), in words."""


def simulation_summary(spec, result) -> dict:
    """``simulate.json``: the take-off of a simulation (:func:`pipeline.model.linkage.
    simulate`) that took off."""
    from .model.bounds import force_to_weight_ratio, peak_charging_force

    to = result.takeoff
    return {
        "robot": spec.name,
        "robot_spec": spec.source,
        "charged_knee_angle_deg": math.degrees(result.charged_angle_rad),
        "stored_energy_J": result.stored_energy_J,
        "peak_charging_force_N": peak_charging_force(spec, result.charged_angle_rad),
        "force_to_weight_ratio": force_to_weight_ratio(spec, result.charged_angle_rad),
        "takeoff": {
            "time_s": to.time_s,
            "knee_angle_deg": to.knee_angle_deg,
            "knee_rate_degps": math.degrees(to.knee_rate_radps),
            "com_vertical_velocity_mps": to.com_vy_mps,
            "com_height_m": to.com_height_m,
            "classification": to.classification,
        },
        "efficiency": to.efficiency,
        "jump_height_m": to.jump_height_m,
        "normalised_jump_height": to.normalised_jump_height,
        "energy_J": {k: v * result.stored_energy_J
                     for k, v in to.energy.fractions(result.stored_energy_J).items()},
        "energy_fractions": to.energy.fractions(result.stored_energy_J),
    }
