"""Command-line values checked at the edge: numbers that are finite and in range, in the units
the user typed, and usage errors as one line.

    p = Parser(prog="analyse render")
    p.add_argument("--fps", type=number(0, 1e6, low_open=True), default=1000.0)

A value out of range is a usage error naming the option and the range (argparse adds the
option's name), before any work.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import math
import sys
from pathlib import Path
from typing import Callable, NoReturn

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
"""The exit codes: done, failed, a usage error (and 128 + the signal when stopped)."""

DEFAULT_CHARGED_ANGLE_DEG = 25.0
"""The charged knee angle ``simulate`` and ``render`` use unless told."""

__all__ = ["EXIT_OK", "EXIT_FAILED", "EXIT_USAGE", "DEFAULT_CHARGED_ANGLE_DEG", "Parser",
           "Target", "did_you_mean", "image_size", "number", "one_line", "path", "pattern",
           "points", "region", "target"]


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line with where to find help (exit 2),
    and a misspelt option's likely meaning."""

    def error(self, message: str) -> NoReturn:
        verb = "" if self.prog == "analyse" else f"{self.prog}: "
        print(f"analyse: error: {verb}{one_line(message)}{self._suggestion(message)} "
              f"(see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)

    def _suggestion(self, message: str) -> str:
        """``; did you mean --overlay?`` for an unrecognised option that is close to one."""
        head, _, rest = message.partition(": ")
        if head != "unrecognized arguments":
            return ""
        options = [o for o in self._option_string_actions if o.startswith("--")]
        for word in rest.split():
            hint = did_you_mean(word.partition("=")[0], options) if word.startswith("-") else ""
            if hint:
                return hint
        return ""


def did_you_mean(word: str, choices) -> str:
    """``"; did you mean X?"`` for the choice closest to ``word`` (a typo's distance), or
    ``""``."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean {close[0]}?" if close else ""


def path(text: str) -> Path:
    """An argparse ``type`` for a file or folder name: not empty (an empty name would be the
    current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty name (give a file or folder)")
    return Path(text)


def one_line(text: str) -> str:
    """``text`` with its control characters (a line break a user typed) escaped."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


def _text(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def number(low: float | None = None, high: float | None = None, *, low_open: bool = False,
           high_open: bool = False, integer: bool = False) -> Callable[[str], float]:
    """An argparse ``type``: a finite number (a whole one with ``integer``) in the range from
    ``low`` to ``high`` (either end open or absent)."""
    if low is not None and high is not None:
        where = (f"in {'(' if low_open else '['}{_text(low)}, {_text(high)}"
                 f"{')' if high_open else ']'}")
    elif low is not None:
        where = f"{'>' if low_open else '>='} {_text(low)}"
    elif high is not None:
        where = f"{'<' if high_open else '<='} {_text(high)}"
    else:
        where = "finite"
    kind = "a whole number" if integer else "a number"

    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        below = low is not None and (value <= low if low_open else value < low)
        above = high is not None and (value >= high if high_open else value > high)
        if below or above:
            raise argparse.ArgumentTypeError(f"must be {where}, got {text}")
        return value

    parse.__name__ = "whole number" if integer else "number"   # argparse's "invalid ... value"
    return parse


def points(text: str) -> dict[str, tuple[float, float]]:
    """An argparse ``type`` for ``--points``: ``"B=x,y A=x,y D=x,y F=x,y"`` (pixels; the
    robot's markers each once, in any order, separated by spaces or semicolons: the rhombus's
    four, a two-marker robot's B and F, a marker set's names; which the robot needs is
    checked against its spec)."""
    out: dict[str, tuple[float, float]] = {}
    for item in text.replace(";", " ").split():
        name, eq, xy = item.partition("=")
        name = name.strip()               # (B, A, D, F in either case: the analysis's)
        try:
            x, y = (float(v) for v in xy.split(","))
        except ValueError:
            x = y = math.nan
        if not eq or not name.isidentifier() or not (math.isfinite(x) and math.isfinite(y)):
            raise argparse.ArgumentTypeError(f"expected NAME=x,y with NAME a marker (B, A, D, F; "
                                             f"a marker set's own names), got {item!r}")
        if name in out:
            raise argparse.ArgumentTypeError(f"{name} is given twice")
        out[name] = (x, y)
    if not out:
        raise argparse.ArgumentTypeError('no positions given (give "B=x,y A=x,y D=x,y F=x,y", '
                                         'or "B=x,y F=x,y" for a robot of two markers)')
    return out



def region(text: str) -> tuple[int, int, int, int]:
    """An argparse ``type`` for ``--roi``: ``x0,y0,x1,y1`` in whole pixels, x1 > x0, y1 > y0."""
    try:
        x0, y0, x1, y1 = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x0,y0,x1,y1 in whole pixels, got "
                                         f"{text!r}") from None
    if x1 <= x0 or y1 <= y0 or min(x0, y0) < 0:
        raise argparse.ArgumentTypeError(f"expected 0 <= x0 < x1 and 0 <= y0 < y1, got {text!r}")
    return x0, y0, x1, y1


def _pair(text: str, *, what: str, least: int, needs: str) -> tuple[int, int]:
    """Two whole numbers written ``AxB``, each at least ``least``."""
    try:
        a, b = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if a < least or b < least:
        raise argparse.ArgumentTypeError(f"{needs}, got {text!r}")
    return a, b


def image_size(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` of an image, at least 64x64."""
    return _pair(text, what="WIDTHxHEIGHT", least=64, needs="image size must be at least 64x64")


def pattern(text: str) -> tuple[int, int]:
    """``COLSxROWS`` of a calibration target, at least 2x2."""
    return _pair(text, what="COLSxROWS", least=2,
                 needs="a pattern needs at least 2x2 inner corners")


@dataclasses.dataclass(frozen=True)
class Target:
    """A calibration target from ``--pattern``: its kind and its size (columns, rows)."""

    kind: str
    size: tuple[int, int]


def target(text: str) -> Target:
    """``[circles:|acircles:]COLSxROWS``: a checkerboard's inner corners or a circle grid."""
    kind, _, size = text.rpartition(":")
    kind = kind.lower() or "checkerboard"
    if kind not in ("checkerboard", "circles", "acircles"):
        raise argparse.ArgumentTypeError(f"expected COLSxROWS, circles:COLSxROWS or "
                                         f"acircles:COLSxROWS, got {text!r}")
    return Target(kind, pattern(size))
