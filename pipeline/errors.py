"""Exceptions raised by the library; ``cli.py`` turns them into one-line messages."""

from __future__ import annotations

import tomllib
from pathlib import Path


class PipelineError(Exception):
    """Base class: an input or a result the pipeline cannot work with."""


class SpecError(PipelineError, ValueError):
    """A robot spec file or mapping is invalid."""


class VideoError(PipelineError):
    """A video cannot be opened, decoded or is inconsistent."""


class TrackingError(PipelineError):
    """Markers cannot be found or followed."""


class CalibrationError(PipelineError):
    """A camera calibration cannot be computed, read or applied."""


class MeasurementError(PipelineError):
    """Kinematics or events cannot be measured from the tracks (e.g. no take-off)."""


class NoTakeoff(MeasurementError):
    """The robot never leaves the ground in the clip (a result, not a failure: see
    :func:`pipeline.kinematics.measure_no_takeoff`)."""


class FitError(PipelineError):
    """The model cannot be fitted to the measured motion."""


class ModelError(PipelineError):
    """The model's equations cannot be integrated for these parameters (values far outside
    what a robot has, e.g. a stiffness of 1e300 N m/rad)."""


class PipelineWarning(UserWarning):
    """Something the user should know about an input that can still be analysed."""


def read_text(path: Path, what: str, error: type[PipelineError], *,
              encoding: str = "utf-8") -> str:
    """The text of an input file, or ``error("<what> <path>: ...")`` saying why not."""
    try:
        return Path(path).read_text(encoding=encoding)
    except FileNotFoundError:
        raise error(f"{what} {path}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{what} {path}: cannot be read ({exc})") from None


def read_toml(path: Path, what: str, error: type[PipelineError]) -> dict:
    """An input TOML file as a mapping, or ``error`` naming the file and the problem."""
    try:
        return tomllib.loads(read_text(path, what, error))
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {path}: not valid TOML ({exc})") from None
