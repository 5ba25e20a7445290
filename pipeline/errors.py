"""Exceptions raised by the library; ``cli.py`` turns them into one-line messages."""

from __future__ import annotations

import contextlib
import tomllib
from pathlib import Path
from typing import Iterator


class PipelineError(Exception):
    """Base class: an input or a result the pipeline cannot work with. The stages raise it
    with what went wrong; where it meets its input, :func:`located` names the file."""

    where: str | None = None
    """The input the message names (set by :func:`located`)."""


@contextlib.contextmanager
def located(where: object) -> Iterator[None]:
    """The boundary where a stage meets its input: a :class:`PipelineError` raised inside
    that names none yet gets ``where`` (``video clip.mp4``, a file of tracks, a trial's
    folder) in front of its message."""
    try:
        yield
    except PipelineError as exc:
        if exc.where is None:
            exc.where = str(where)
            exc.args = (f"{where}: {exc.args[0]}" if exc.args else str(where), *exc.args[1:])
        raise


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


class FreeFallError(MeasurementError):
    """The centre of mass does not fall freely after the take-off (``a_mps2 ± sd_mps2``)."""

    def __init__(self, message: str, a_mps2: float, sd_mps2: float) -> None:
        super().__init__(message)
        self.a_mps2, self.sd_mps2 = a_mps2, sd_mps2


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


def parse_toml(text: str, where: str, error: type[PipelineError]) -> dict:
    """TOML text as a mapping, or ``error`` naming ``where`` (the file) and the problem."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{where}: not valid TOML ({exc})") from None
    except RecursionError:
        raise error(f"{where}: not valid TOML (nested too deeply)") from None


def read_toml(path: Path, what: str, error: type[PipelineError]) -> dict:
    """An input TOML file as a mapping, or ``error`` naming the file and the problem."""
    return parse_toml(read_text(path, what, error), f"{what} {path}", error)


def _number_like(value) -> bool:
    import numbers

    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_argument(func: str, name: str, value, kind: str, *, optional: bool = True) -> None:
    """Raise ``TypeError`` naming ``func``'s argument ``name`` unless ``value`` is of ``kind``:
    ``"number"`` (a real number, not a bool or text), ``"positive"`` (a number > 0),
    ``"count"`` (a whole number >= 1), ``"path"`` (text or a path), ``"text"``, ``"flag"``
    (a bool), ``"callable"``, or a class (or a tuple of classes); ``None`` passes where
    ``optional``."""
    import math
    import os

    if value is None and optional:
        return
    if isinstance(kind, type):
        ok, want = isinstance(value, kind), f"a {kind.__name__}"
    elif isinstance(kind, tuple):                   # one of these classes
        ok, want = isinstance(value, kind), " or ".join(f"a {k.__name__}" for k in kind)
    elif kind == "number":
        ok, want = _number_like(value) and math.isfinite(value), "a finite number"
    elif kind == "positive":
        ok, want = _number_like(value) and math.isfinite(value) and value > 0, \
            "a number > 0"
    elif kind == "count":
        ok, want = isinstance(value, int) and not isinstance(value, bool) and value >= 1, \
            "a whole number >= 1"
    elif kind == "path":
        ok, want = isinstance(value, (str, os.PathLike)), "a path (str or pathlib.Path)"
    elif kind == "text":
        ok, want = isinstance(value, str), "text (str)"
    elif kind == "flag":
        ok, want = isinstance(value, bool), "True or False"
    elif kind == "callable":
        ok, want = callable(value), "a function"
    else:                                          # pragma: no cover - a programming error
        raise ValueError(f"unknown kind {kind!r}")
    if not ok:
        raise TypeError(f"{func}: {name} must be {want}{' or None' if optional else ''}, got "
                        f"{value!r} ({type(value).__name__})")
