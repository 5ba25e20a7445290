"""Robot specs: load, validate and describe the robot being analysed.

A spec is a TOML file (see ``calibration/demonstrator.toml``)::

    name = "rhomboid spring-linkage demonstrator"
    segment_length_m = 0.15
    [spring]
    stiffness_per_knee_Nm_per_rad = 0.7
    natural_angle_deg = 178.0
    damping_per_knee_Nms_per_rad = 0.0     # optional, viscous, default 0
    charged_angle_deg = 25.0               # optional: the knee angle the latch is made to
                                           # hold (the loss budget's nominal charge)
    [masses_kg]
    body = 0.1155          # joint B
    upper_links = 0.0081   # both upper links together (uniform thin beams)
    knees = 0.0634         # joints A and D together
    lower_links = 0.0081   # both lower links together
    foot = 0.0105          # joint F
    [payload_kg]           # optional extra point masses, default 0
    body = 0.0
    knees = 0.0            # split equally between A and D
    foot = 0.0
    [linkage]              # optional
    knee_stop = true       # the legs stop against their straight pose (false: the knees
                           # pass each other in flight); default true

``kind`` says which robot it is (:data:`KINDS`): ``"rhomboid"`` (the default, above), or a
robot with two markers, B and F, on a spring between them::

    name = "prismatic hopper"
    kind = "prismatic"               # a body and a foot on a linear spring
    natural_length_m = 0.20          # d: the spring's natural length, B to F
    [spring]
    stiffness_N_per_m = 900.0
    damping_Ns_per_m = 0.0           # optional, default 0
    charged_length_m = 0.09          # optional: the B-F distance the latch holds
    [masses_kg]
    body = 0.20                      # joint B
    foot = 0.03                      # joint F

and the baton (a body on a rod turning about its foot on a torsion spring; markers B at the
body, F at the foot, the pivot)::

    name = "baton"
    kind = "baton"
    rod_length_m = 0.15              # d: B to F, rigid (the scale reference)
    [spring]
    stiffness_Nm_per_rad = 1.2
    natural_angle_deg = 90.0         # the rod's angle from the ground where it pushes no more
    damping_Nms_per_rad = 0.0        # optional, default 0
    charged_angle_deg = 5.0          # optional: the angle the latch holds
    [masses_kg]
    body = 0.20                      # joint B
    foot = 0.02                      # joint F

and any set of markers, measured without a model (``kind = "markers"``)::

    name = "three-marker jumper"
    kind = "markers"
    ground = ["F"]                   # the marker(s) that touch the ground standing
    stored_energy_J = 2.5            # or a [spring] to compute it from (below)
    [masses_kg]                      # a point mass at each marker (the first: the body)
    B = 0.15
    K = 0.05
    F = 0.03
    [[links]]                        # optional: uniform links between two markers
    between = ["B", "K"]
    mass_kg = 0.01
    length_m = 0.12                  # optional: a rigid link's length (a scale reference)
    [spring]                         # optional, instead of stored_energy_J: a linear spring
    between = ["B", "F"]             # between two markers, charged as the clip starts
    stiffness_N_per_m = 900.0
    natural_length_m = 0.2

Every key is checked: a missing or unknown key, a value of the wrong type or out of range
raises :class:`~pipeline.errors.SpecError` naming the file and the key.

Each kind names its markers (``joints``) and the coordinate its spring works along, its
:class:`Stroke`: the knee angle, the prismatic hopper's spring length, the baton's rod angle.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from .errors import SpecError, check_argument, read_toml

__all__ = ["Masses", "Payload", "RobotSpec", "PrismaticSpec", "BatonSpec", "MarkerSetSpec",
           "Link", "LinearSpring", "Spec", "Stroke",
           "load_robot",
           "default_robot_path", "require_rhomboid", "MASS_KEYS", "KINDS"]

MASS_KEYS = ("body", "upper_links", "knees", "lower_links", "foot")
PAYLOAD_KEYS = ("body", "knees", "foot")
KINDS = ("rhomboid", "prismatic", "baton", "markers")
"""The robots a spec can describe (its ``kind``)."""
IDEALISED_LENGTH = 1e-3
"""A take-off within this fraction of the natural length of it counts as idealised
(:data:`pipeline.model.prismatic.LENGTH_TOLERANCE`)."""


@dataclass(frozen=True)
class Stroke:
    """The coordinate a kind's spring works along, as the kinematics measure it: its name in
    words, the time-series column of its value (``knee_angle_rad``, ``spring_length_m``) and
    of its rate, its natural value and the half-width of the idealised band about it (in the
    column's unit), and the lever a marker centre's error acts over (m: the link length for
    an angle between links; 1 for a length between two markers, whose error is the centres'
    own)."""

    name: str
    column: str
    rate_column: str
    unit: str                  # "rad" or "m"
    natural: float
    tolerance: float
    lever_m: float

    @property
    def raw_column(self) -> str:
        """The unsmoothed column: ``knee_angle_raw_rad``, ``spring_length_raw_m``."""
        base = self.column[: -len(self.unit) - 1]
        return f"{base}_raw_{self.unit}"

    @property
    def is_angle(self) -> bool:
        return self.unit == "rad"

    def shown(self, value: float) -> float:
        """A value in its display unit (degrees for an angle, metres for a length)."""
        return math.degrees(value) if self.is_angle else value

    @property
    def shown_unit(self) -> str:
        return "deg" if self.is_angle else "m"


@dataclass(frozen=True)
class Masses:
    """Lumped masses (kg) of the mass budget; links are per pair, knees for both joints."""

    body: float
    upper_links: float
    knees: float
    lower_links: float
    foot: float

    @property
    def total(self) -> float:
        return self.body + self.upper_links + self.knees + self.lower_links + self.foot


@dataclass(frozen=True)
class Payload:
    """Extra point masses (kg) at joints: B, both knees together, F."""

    body: float = 0.0
    knees: float = 0.0
    foot: float = 0.0

    @property
    def total(self) -> float:
        return self.body + self.knees + self.foot


@dataclass(frozen=True)
class RobotSpec:
    """A validated rhomboid spring-linkage robot (SI units)."""

    name: str
    segment_length_m: float
    stiffness_per_knee_Nm_per_rad: float
    natural_angle_rad: float
    masses_kg: Masses
    payload_kg: Payload = field(default_factory=Payload)
    damping_per_knee_Nms_per_rad: float = 0.0
    knee_stop: bool = True
    charged_angle_rad: float | None = None
    """The nominal charge (the knee angle the latch is made to hold), where the spec gives it."""
    source: str = "<memory>"
    lean_rad: float = 0.0
    """How far the robot stands from the vertical in a trial (its B–F axis, + towards +x): not a
    key of the file but how the analysis found it standing (a lean, or a slope, measured
    against the flight's gravity or the camera file's roll). The linkage's gravity along its
    axis is g·cos(lean)."""

    def __post_init__(self) -> None:
        def bad(key: str, msg: str) -> SpecError:
            return SpecError(f"robot spec {self.source}: {key} {msg}")

        if not isinstance(self.name, str) or not self.name.strip():
            raise bad("name", "must be a non-empty string")
        _check_number(self.segment_length_m, "segment_length_m", bad, positive=True)
        _check_number(self.stiffness_per_knee_Nm_per_rad, "spring.stiffness_per_knee_Nm_per_rad",
                      bad, positive=True)
        _check_number(self.damping_per_knee_Nms_per_rad, "spring.damping_per_knee_Nms_per_rad",
                      bad, positive=False)
        _check_number(self.natural_angle_rad, "spring.natural_angle_deg", bad, positive=None)
        if not 0.0 < self.natural_angle_rad <= math.pi * (1 + 1e-12):
            raise bad("spring.natural_angle_deg",
                      f"must be in (0, 180], got {math.degrees(self.natural_angle_rad):g}")
        for key in MASS_KEYS:
            _check_number(getattr(self.masses_kg, key), f"masses_kg.{key}", bad, positive=False)
        for key in PAYLOAD_KEYS:
            _check_number(getattr(self.payload_kg, key), f"payload_kg.{key}", bad, positive=False)
        if self.total_mass_kg <= 0.0:
            raise bad("masses_kg", "must add up to a total mass > 0, got 0")
        if self.charged_angle_rad is not None:
            _check_number(self.charged_angle_rad, "spring.charged_angle_deg", bad, positive=True)
            if not self.charged_angle_rad < self.natural_angle_rad:
                raise bad("spring.charged_angle_deg",
                          f"must be below the natural angle "
                          f"({math.degrees(self.natural_angle_rad):g}), got "
                          f"{math.degrees(self.charged_angle_rad):g}")
        _check_number(self.lean_rad, "lean", bad, positive=None)
        if not abs(self.lean_rad) < math.radians(45.0):
            raise bad("lean", f"must be within ±45° of the vertical, got "
                      f"{math.degrees(self.lean_rad):g}°")
        if not isinstance(self.knee_stop, bool):
            raise bad("linkage.knee_stop", f"must be true or false, got {self.knee_stop!r}")

    # -- derived quantities -------------------------------------------------------------
    kind = "rhomboid"
    joints = ("B", "A", "D", "F")

    @property
    def stroke(self) -> Stroke:
        """The knee angle, idealised within 1° of the natural angle."""
        return Stroke("knee angle", "knee_angle_rad", "knee_rate_radps", "rad",
                      self.natural_angle_rad, math.radians(1.0), self.segment_length_m)

    @property
    def natural_angle_deg(self) -> float:
        return math.degrees(self.natural_angle_rad)

    @property
    def characteristic_length_m(self) -> float:
        """d = 2L, the leg length when straight."""
        return 2.0 * self.segment_length_m

    @property
    def total_mass_kg(self) -> float:
        return self.masses_kg.total + self.payload_kg.total

    @property
    def body_mass_kg(self) -> float:
        """Point mass at joint B including payload."""
        return self.masses_kg.body + self.payload_kg.body

    @property
    def knee_mass_kg(self) -> float:
        """Point mass at both knees together including payload."""
        return self.masses_kg.knees + self.payload_kg.knees

    @property
    def foot_mass_kg(self) -> float:
        """Point mass at joint F including payload."""
        return self.masses_kg.foot + self.payload_kg.foot

    @property
    def body_mass_fraction(self) -> float:
        return self.body_mass_kg / self.total_mass_kg

    def elastic_energy_J(self, knee_angle_rad: float) -> float:
        """Elastic energy of both knee springs, ½k(θ₀−θ)² each."""
        return self.stiffness_per_knee_Nm_per_rad * (self.natural_angle_rad - knee_angle_rad) ** 2

    def replace(self, **changes: Any) -> "RobotSpec":
        """A copy with fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_toml(self) -> str:
        """The spec as TOML text that :func:`load_robot` reads back to an equal spec."""
        lines = [
            f"name = {_toml_str(self.name)}",
            f"segment_length_m = {self.segment_length_m!r}",
            "",
            "[spring]",
            f"stiffness_per_knee_Nm_per_rad = {self.stiffness_per_knee_Nm_per_rad!r}",
            f"natural_angle_deg = {self.natural_angle_deg!r}",
            f"damping_per_knee_Nms_per_rad = {self.damping_per_knee_Nms_per_rad!r}",
            *([] if self.charged_angle_rad is None else
              [f"charged_angle_deg = {math.degrees(self.charged_angle_rad)!r}"]),
            "",
            "[masses_kg]",
            *(f"{k} = {getattr(self.masses_kg, k)!r}" for k in MASS_KEYS),
            "",
            "[payload_kg]",
            *(f"{k} = {getattr(self.payload_kg, k)!r}" for k in PAYLOAD_KEYS),
            "",
            "[linkage]",
            f"knee_stop = {'true' if self.knee_stop else 'false'}",
        ]
        return "\n".join(lines) + "\n"

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "<memory>") -> "RobotSpec":
        """Build a spec from the parsed TOML mapping, checking every key."""

        def bad(key: str, msg: str) -> SpecError:
            return SpecError(f"robot spec {source}: {key} {msg}")

        top = _section(data, "", {"name", "kind", "segment_length_m", "spring", "masses_kg",
                                  "payload_kg", "linkage"},
                       {"name", "segment_length_m", "spring", "masses_kg"}, bad)
        spring = _section(top["spring"], "spring.",
                          {"stiffness_per_knee_Nm_per_rad", "natural_angle_deg",
                           "damping_per_knee_Nms_per_rad", "charged_angle_deg"},
                          {"stiffness_per_knee_Nm_per_rad", "natural_angle_deg"}, bad)
        masses = _section(top["masses_kg"], "masses_kg.", set(MASS_KEYS), set(MASS_KEYS), bad)
        payload = _section(top.get("payload_kg", {}), "payload_kg.", set(PAYLOAD_KEYS), set(), bad)
        linkage = _section(top.get("linkage", {}), "linkage.", {"knee_stop"}, set(), bad)
        natural_deg = spring["natural_angle_deg"]
        _check_number(natural_deg, "spring.natural_angle_deg", bad, positive=None)
        charged_deg = spring.get("charged_angle_deg")
        if charged_deg is not None:
            _check_number(charged_deg, "spring.charged_angle_deg", bad, positive=True)
        return cls(
            name=top["name"],
            segment_length_m=top["segment_length_m"],
            stiffness_per_knee_Nm_per_rad=spring["stiffness_per_knee_Nm_per_rad"],
            natural_angle_rad=math.radians(natural_deg),
            damping_per_knee_Nms_per_rad=spring.get("damping_per_knee_Nms_per_rad", 0.0),
            masses_kg=Masses(**{k: masses[k] for k in MASS_KEYS}),
            payload_kg=Payload(**{k: payload.get(k, 0.0) for k in PAYLOAD_KEYS}),
            knee_stop=linkage.get("knee_stop", True),
            charged_angle_rad=None if charged_deg is None else math.radians(charged_deg),
            source=source,
        )


def _toml_str(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _section(value: Any, prefix: str, allowed: set[str], required: set[str], bad) -> dict:
    if not isinstance(value, Mapping):
        raise bad(prefix.rstrip(".") or "file", "must be a table")
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise bad(prefix + unknown[0], "is not a known key "
                  f"(expected one of: {', '.join(sorted(allowed))})")
    missing = sorted(required - set(value))
    if missing:
        raise bad(prefix + missing[0], "is missing")
    return dict(value)


def _check_number(value: Any, key: str, bad, *, positive: bool | None) -> None:
    """A finite real number; ``positive`` True: > 0, False: >= 0, None: any sign."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise bad(key, f"must be a number, got {value!r}")
    if not math.isfinite(value):
        raise bad(key, f"must be finite, got {value!r}")
    if positive and value <= 0:
        raise bad(key, f"must be > 0, got {value!r}")
    if positive is False and value < 0:
        raise bad(key, f"must be >= 0, got {value!r}")


class _TwoMasses:
    """What a robot of two point masses, a body at B and a foot at F, derives from them."""

    @property
    def total_mass_kg(self) -> float:
        return self.body_kg + self.foot_kg

    @property
    def body_mass_kg(self) -> float:
        return self.body_kg

    @property
    def foot_mass_kg(self) -> float:
        return self.foot_kg

    @property
    def body_mass_fraction(self) -> float:
        return self.body_kg / self.total_mass_kg

    def replace(self, **changes: Any):
        """A copy with fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class PrismaticSpec(_TwoMasses):
    """A validated prismatic hopper (SI units): a body (marker B) and a foot (marker F) on a
    linear spring along B–F, of natural length ``natural_length_m`` (the B–F distance at which
    it pushes no more), optionally damped (viscous), charged by a latch to
    ``charged_length_m`` where the spec gives it."""

    name: str
    natural_length_m: float
    stiffness_N_per_m: float
    body_kg: float
    foot_kg: float
    damping_Ns_per_m: float = 0.0
    charged_length_m: float | None = None
    source: str = "<memory>"
    lean_rad: float = 0.0          # as RobotSpec's: found standing, not a key of the file

    kind = "prismatic"
    joints = ("B", "F")

    def __post_init__(self) -> None:
        def bad(key: str, msg: str) -> SpecError:
            return SpecError(f"robot spec {self.source}: {key} {msg}")

        if not isinstance(self.name, str) or not self.name.strip():
            raise bad("name", "must be a non-empty string")
        _check_number(self.natural_length_m, "natural_length_m", bad, positive=True)
        _check_number(self.stiffness_N_per_m, "spring.stiffness_N_per_m", bad, positive=True)
        _check_number(self.damping_Ns_per_m, "spring.damping_Ns_per_m", bad, positive=False)
        _check_number(self.body_kg, "masses_kg.body", bad, positive=True)
        _check_number(self.foot_kg, "masses_kg.foot", bad, positive=False)
        if self.charged_length_m is not None:
            _check_number(self.charged_length_m, "spring.charged_length_m", bad, positive=True)
            if not self.charged_length_m < self.natural_length_m:
                raise bad("spring.charged_length_m",
                          f"must be below the natural length ({self.natural_length_m:g} m), "
                          f"got {self.charged_length_m:g}")
        _check_number(self.lean_rad, "lean", bad, positive=None)

    @property
    def stroke(self) -> Stroke:
        """The spring's length B–F, idealised within :data:`IDEALISED_LENGTH` of the natural
        length."""
        d = self.natural_length_m
        return Stroke("spring length", "spring_length_m", "spring_rate_mps", "m", d,
                      IDEALISED_LENGTH * d, 1.0)


    @property
    def characteristic_length_m(self) -> float:
        """d, the spring's natural length."""
        return self.natural_length_m

    def elastic_energy_J(self, length_m: float) -> float:
        """The spring's energy at a B–F length, ½k(d − s)² (stretched beyond d too: the
        foot's weight hangs on it in flight)."""
        return 0.5 * self.stiffness_N_per_m * (self.natural_length_m - length_m) ** 2

    def to_toml(self) -> str:
        lines = [f"name = {_toml_str(self.name)}", 'kind = "prismatic"',
                 f"natural_length_m = {self.natural_length_m!r}", "", "[spring]",
                 f"stiffness_N_per_m = {self.stiffness_N_per_m!r}",
                 f"damping_Ns_per_m = {self.damping_Ns_per_m!r}",
                 *([] if self.charged_length_m is None else
                   [f"charged_length_m = {self.charged_length_m!r}"]),
                 "", "[masses_kg]", f"body = {self.body_kg!r}", f"foot = {self.foot_kg!r}"]
        return "\n".join(lines) + "\n"

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "<memory>"
                     ) -> "PrismaticSpec":
        def bad(key: str, msg: str) -> SpecError:
            return SpecError(f"robot spec {source}: {key} {msg}")

        top = _section(data, "", {"name", "kind", "natural_length_m", "spring", "masses_kg"},
                       {"name", "kind", "natural_length_m", "spring", "masses_kg"}, bad)
        spring = _section(top["spring"], "spring.", {"stiffness_N_per_m", "damping_Ns_per_m",
                                                     "charged_length_m"},
                          {"stiffness_N_per_m"}, bad)
        masses = _section(top["masses_kg"], "masses_kg.", {"body", "foot"}, {"body", "foot"},
                          bad)
        return cls(name=top["name"], natural_length_m=top["natural_length_m"],
                   stiffness_N_per_m=spring["stiffness_N_per_m"],
                   damping_Ns_per_m=spring.get("damping_Ns_per_m", 0.0),
                   charged_length_m=spring.get("charged_length_m"),
                   body_kg=masses["body"], foot_kg=masses["foot"], source=source)


@dataclass(frozen=True)
class BatonSpec(_TwoMasses):
    """A validated baton (SI units): a body (marker B) on a rigid rod of length
    ``rod_length_m`` turning about its foot (marker F, the pivot on the ground) on a torsion
    spring of natural angle ``natural_angle_rad`` from the ground, optionally damped
    (viscous), charged by a latch to ``charged_angle_rad`` where the spec gives it."""

    name: str
    rod_length_m: float
    stiffness_Nm_per_rad: float
    natural_angle_rad: float
    body_kg: float
    foot_kg: float
    damping_Nms_per_rad: float = 0.0
    charged_angle_rad: float | None = None
    source: str = "<memory>"
    lean_rad: float = 0.0          # not used: a baton's B-F axis is no vertical

    kind = "baton"
    joints = ("B", "F")

    def __post_init__(self) -> None:
        def bad(key: str, msg: str) -> SpecError:
            return SpecError(f"robot spec {self.source}: {key} {msg}")

        if not isinstance(self.name, str) or not self.name.strip():
            raise bad("name", "must be a non-empty string")
        _check_number(self.rod_length_m, "rod_length_m", bad, positive=True)
        _check_number(self.stiffness_Nm_per_rad, "spring.stiffness_Nm_per_rad", bad,
                      positive=True)
        _check_number(self.damping_Nms_per_rad, "spring.damping_Nms_per_rad", bad,
                      positive=False)
        _check_number(self.natural_angle_rad, "spring.natural_angle_deg", bad, positive=True)
        if not self.natural_angle_rad <= math.pi * (1 + 1e-12):
            raise bad("spring.natural_angle_deg",
                      f"must be in (0, 180], got {math.degrees(self.natural_angle_rad):g}")
        _check_number(self.body_kg, "masses_kg.body", bad, positive=True)
        _check_number(self.foot_kg, "masses_kg.foot", bad, positive=False)
        if self.charged_angle_rad is not None:
            _check_number(self.charged_angle_rad, "spring.charged_angle_deg", bad,
                          positive=False)
            if not self.charged_angle_rad < self.natural_angle_rad:
                raise bad("spring.charged_angle_deg",
                          f"must be below the natural angle "
                          f"({math.degrees(self.natural_angle_rad):g}), got "
                          f"{math.degrees(self.charged_angle_rad):g}")

    @property
    def stroke(self) -> Stroke:
        """The rod's angle from the ground, idealised within 1° of the natural angle."""
        return Stroke("rod angle", "rod_angle_rad", "rod_rate_radps", "rad",
                      self.natural_angle_rad, math.radians(1.0), self.rod_length_m)

    @property
    def natural_angle_deg(self) -> float:
        return math.degrees(self.natural_angle_rad)


    @property
    def characteristic_length_m(self) -> float:
        """d, the rod's length."""
        return self.rod_length_m

    def elastic_energy_J(self, angle_rad: float) -> float:
        """The spring's energy at a rod angle, ½k_r(θ_i − θ)²."""
        return 0.5 * self.stiffness_Nm_per_rad * (self.natural_angle_rad - angle_rad) ** 2

    def to_toml(self) -> str:
        lines = [f"name = {_toml_str(self.name)}", 'kind = "baton"',
                 f"rod_length_m = {self.rod_length_m!r}", "", "[spring]",
                 f"stiffness_Nm_per_rad = {self.stiffness_Nm_per_rad!r}",
                 f"natural_angle_deg = {math.degrees(self.natural_angle_rad)!r}",
                 f"damping_Nms_per_rad = {self.damping_Nms_per_rad!r}",
                 *([] if self.charged_angle_rad is None else
                   [f"charged_angle_deg = {math.degrees(self.charged_angle_rad)!r}"]),
                 "", "[masses_kg]", f"body = {self.body_kg!r}", f"foot = {self.foot_kg!r}"]
        return "\n".join(lines) + "\n"

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "<memory>"
                     ) -> "BatonSpec":
        def bad(key: str, msg: str) -> SpecError:
            return SpecError(f"robot spec {source}: {key} {msg}")

        top = _section(data, "", {"name", "kind", "rod_length_m", "spring", "masses_kg"},
                       {"name", "kind", "rod_length_m", "spring", "masses_kg"}, bad)
        spring = _section(top["spring"], "spring.", {"stiffness_Nm_per_rad", "natural_angle_deg",
                                                     "damping_Nms_per_rad",
                                                     "charged_angle_deg"},
                          {"stiffness_Nm_per_rad", "natural_angle_deg"}, bad)
        masses = _section(top["masses_kg"], "masses_kg.", {"body", "foot"}, {"body", "foot"},
                          bad)
        for key in ("natural_angle_deg", "charged_angle_deg"):
            if key in spring:
                _check_number(spring[key], f"spring.{key}", bad, positive=None)
        charged = spring.get("charged_angle_deg")
        return cls(name=top["name"], rod_length_m=top["rod_length_m"],
                   stiffness_Nm_per_rad=spring["stiffness_Nm_per_rad"],
                   natural_angle_rad=math.radians(spring["natural_angle_deg"]),
                   damping_Nms_per_rad=spring.get("damping_Nms_per_rad", 0.0),
                   charged_angle_rad=None if charged is None else math.radians(charged),
                   body_kg=masses["body"], foot_kg=masses["foot"], source=source)


@dataclass(frozen=True)
class Link:
    """A uniform link between two markers: its mass (at its middle) and, where it is rigid,
    its length."""

    between: tuple[str, str]
    mass_kg: float
    length_m: float | None = None


@dataclass(frozen=True)
class LinearSpring:
    """A linear spring between two markers: the stored energy is ½k(d − s)² at the distance
    ``s`` they stand apart when the clip starts (charged)."""

    between: tuple[str, str]
    stiffness_N_per_m: float
    natural_length_m: float


@dataclass(frozen=True)
class MarkerSetSpec:
    """A validated set of markers, measured without a model (SI units): a point mass at each
    (``masses_kg``: name → kg, in the order they are tracked; the first is the body), uniform
    links between pairs, the markers that touch the ground, and the stored energy (given, or
    from a linear spring between two markers)."""

    name: str
    masses_kg: tuple[tuple[str, float], ...]
    ground: tuple[str, ...]
    stored_energy_J: float | None = None
    spring: LinearSpring | None = None
    links: tuple[Link, ...] = ()
    source: str = "<memory>"
    lean_rad: float = 0.0           # not used: a marker set has no axis
    span_m: float = math.nan
    """Not a key of the file: the markers' largest distance apart standing, as measured
    (the characteristic length of h/d and the take-off's rise threshold)."""

    kind = "markers"

    def __post_init__(self) -> None:
        def bad(key: str, msg: str) -> SpecError:
            return SpecError(f"robot spec {self.source}: {key} {msg}")

        if not isinstance(self.name, str) or not self.name.strip():
            raise bad("name", "must be a non-empty string")
        names = self.joints
        if len(names) < 2:
            raise bad("masses_kg", "must name at least two markers")
        for name, mass in self.masses_kg:
            _check_number(mass, f"masses_kg.{name}", bad, positive=False)
        if not self.ground or any(g not in names for g in self.ground):
            raise bad("ground", f"must name one or more of the markers ({', '.join(names)}), "
                      f"got {list(self.ground)!r}")
        for k, link in enumerate(self.links):
            if len(link.between) != 2 or any(m not in names for m in link.between) or \
                    link.between[0] == link.between[1]:
                raise bad(f"links[{k}].between", f"must name two of the markers "
                          f"({', '.join(names)}), got {list(link.between)!r}")
            _check_number(link.mass_kg, f"links[{k}].mass_kg", bad, positive=False)
            if link.length_m is not None:
                _check_number(link.length_m, f"links[{k}].length_m", bad, positive=True)
        if (self.stored_energy_J is None) == (self.spring is None):
            raise bad("stored_energy_J", "or a [spring] gives the stored energy: give one of "
                      "the two")
        if self.stored_energy_J is not None:
            _check_number(self.stored_energy_J, "stored_energy_J", bad, positive=True)
        if self.spring is not None:
            sp = self.spring
            if len(sp.between) != 2 or any(m not in names for m in sp.between) or \
                    sp.between[0] == sp.between[1]:
                raise bad("spring.between", f"must name two of the markers "
                          f"({', '.join(names)}), got {list(sp.between)!r}")
            _check_number(sp.stiffness_N_per_m, "spring.stiffness_N_per_m", bad, positive=True)
            _check_number(sp.natural_length_m, "spring.natural_length_m", bad, positive=True)
        if self.total_mass_kg <= 0.0:
            raise bad("masses_kg", "must add up to a total mass > 0, got 0")

    @property
    def joints(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.masses_kg)

    @property
    def stroke(self) -> Stroke:
        """No spring state to classify by: the CoM's height is the coordinate whose onset is
        the release (natural value and band NaN: the take-off is not classified)."""
        return Stroke("CoM height", "com_height_m", "com_height_rate_mps", "m", math.nan,
                      math.nan, 1.0)

    @property
    def total_mass_kg(self) -> float:
        return sum(m for _, m in self.masses_kg) + sum(link.mass_kg for link in self.links)

    @property
    def body_mass_fraction(self) -> float:
        """The first marker's (the body's) share of the mass."""
        return self.masses_kg[0][1] / self.total_mass_kg

    @property
    def characteristic_length_m(self) -> float:
        return self.span_m

    def replace(self, **changes: Any) -> "MarkerSetSpec":
        return dataclasses.replace(self, **changes)

    def to_toml(self) -> str:
        lines = [f"name = {_toml_str(self.name)}", 'kind = "markers"',
                 "ground = [" + ", ".join(_toml_str(g) for g in self.ground) + "]"]
        if self.stored_energy_J is not None:
            lines.append(f"stored_energy_J = {self.stored_energy_J!r}")
        lines += ["", "[masses_kg]", *(f"{n} = {m!r}" for n, m in self.masses_kg)]
        for link in self.links:
            lines += ["", "[[links]]",
                      "between = [" + ", ".join(_toml_str(m) for m in link.between) + "]",
                      f"mass_kg = {link.mass_kg!r}",
                      *([] if link.length_m is None else [f"length_m = {link.length_m!r}"])]
        if self.spring is not None:
            sp = self.spring
            lines += ["", "[spring]",
                      "between = [" + ", ".join(_toml_str(m) for m in sp.between) + "]",
                      f"stiffness_N_per_m = {sp.stiffness_N_per_m!r}",
                      f"natural_length_m = {sp.natural_length_m!r}"]
        return "\n".join(lines) + "\n"

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "<memory>"
                     ) -> "MarkerSetSpec":
        def bad(key: str, msg: str) -> SpecError:
            return SpecError(f"robot spec {source}: {key} {msg}")

        top = _section(data, "", {"name", "kind", "ground", "stored_energy_J", "masses_kg",
                                  "links", "spring"}, {"name", "kind", "ground", "masses_kg"},
                       bad)
        masses = top["masses_kg"]
        if not isinstance(masses, Mapping):
            raise bad("masses_kg", "must be a table of marker = mass")
        for name in masses:
            if not str(name).isidentifier():
                raise bad(f"masses_kg.{name}", "must be a marker name (letters, digits, _)")
        ground = top["ground"]
        if not isinstance(ground, list) or not all(isinstance(g, str) for g in ground):
            raise bad("ground", f"must be a list of marker names, got {ground!r}")
        links = top.get("links", [])
        if not isinstance(links, list):
            raise bad("links", "must be an array of tables ([[links]])")
        made = []
        for k, link in enumerate(links):
            entry = _section(link, f"links[{k}].", {"between", "mass_kg", "length_m"},
                             {"between", "mass_kg"}, bad)
            made.append(Link(tuple(entry["between"]) if isinstance(entry["between"], list)
                             else (), entry["mass_kg"], entry.get("length_m")))
        spring = None
        if "spring" in top:
            sp = _section(top["spring"], "spring.", {"between", "stiffness_N_per_m",
                                                     "natural_length_m"},
                          {"between", "stiffness_N_per_m", "natural_length_m"}, bad)
            spring = LinearSpring(tuple(sp["between"]) if isinstance(sp["between"], list)
                                  else (), sp["stiffness_N_per_m"], sp["natural_length_m"])
        return cls(name=top["name"], masses_kg=tuple((str(n), m) for n, m in masses.items()),
                   ground=tuple(ground), stored_energy_J=top.get("stored_energy_J"),
                   spring=spring, links=tuple(made), source=source)


Spec = RobotSpec | PrismaticSpec | BatonSpec | MarkerSetSpec
"""A robot spec of any kind."""


def spec_from_mapping(data: Mapping[str, Any], *, source: str = "<memory>") -> Spec:
    """The spec of the kind ``data`` names (``kind``, default ``"rhomboid"``)."""
    kind = data.get("kind", KINDS[0]) if isinstance(data, Mapping) else KINDS[0]
    if kind not in KINDS:
        raise SpecError(f"robot spec {source}: kind must be one of {', '.join(KINDS)}, got "
                        f"{kind!r}")
    cls = {"rhomboid": RobotSpec, "prismatic": PrismaticSpec, "baton": BatonSpec,
           "markers": MarkerSetSpec}[kind]
    return cls.from_mapping(data, source=source)


def require_rhomboid(spec: Spec, what: str) -> RobotSpec:
    """``spec``, where ``what`` (a command or a study) handles only the rhomboid linkage; else a
    :class:`SpecError` naming the spec and its kind."""
    if spec.kind != "rhomboid":
        raise SpecError(f"robot spec {spec.source}: {what} handles only rhomboid robots, and "
                        f"this one is {spec.kind}")
    return spec


def default_robot_path() -> Path:
    """The shipped demonstrator spec (``calibration/demonstrator.toml``)."""
    return Path(str(resources.files("pipeline") / "data" / "demonstrator.toml"))


def load_robot(path: str | Path | None = None) -> Spec:
    """Read and validate a robot spec TOML file of any kind; ``None`` gives the demonstrator.

    Raises
    ------
    SpecError
        If the file is missing, is not TOML, or any key is missing, unknown or invalid.
    """
    check_argument("load_robot", "path", path, "path")
    path = default_robot_path() if path is None else Path(path)
    return spec_from_mapping(read_toml(path, "robot spec", SpecError), source=str(path))
