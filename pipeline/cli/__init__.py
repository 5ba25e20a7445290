"""Command line: a thin shell over the library. ``main(argv) -> exit code``.

    analyse VIDEO [VIDEO ...] [--robot R.toml] [--camera C.toml] [--fps F] [--out DIR]
    analyse VERB [options]

Each verb's parser and what it runs are in :mod:`pipeline.commands`; here they are
dispatched, and every failure becomes one line and an exit code.
"""

from __future__ import annotations

import errno
import logging
import signal
import sys
import warnings
from pathlib import Path
from typing import Callable, Sequence

from .. import __version__
from ..errors import PipelineError, PipelineWarning
from ..output import deferred
from . import analyse, calibrate, flight, render, simulate, sweep, track
from .args import EXIT_FAILED, EXIT_OK, EXIT_USAGE, did_you_mean, one_line


# -- dispatch ------------------------------------------------------------------------------
VERBS: dict[str, tuple[Callable[[Sequence[str]], int], str]] = {
    "calibrate": (calibrate.run, "camera intrinsics and distortion from checkerboard photos"),
    "render": (render.run, "render synthetic footage of a trial with exact ground truth"),
    "track": (track.run, "track the joint markers of a video into tracks.csv"),
    "flight": (flight.run, "measure the flight and its apex from a flight camera's clip"),
    "simulate": (simulate.run, "simulate a robot spec's take-off with the linkage model"),
    "sweep": (sweep.run, "design studies: the paper's design figures, what-if changes to a "
                         "robot"),
}


def _top_help() -> str:
    lines = [f"analyse {__version__}: take-off analysis of spring-driven jumping robots", "",
             "usage: analyse VIDEO [VIDEO ...] [--robot R.toml] [--camera C.toml] [--fps F]",
             "                                 [--out DIR] [--jobs N] [options]",
             "       analyse --manifest TRIALS.toml|csv [--out DIR] [--jobs N] "
             "[--scheduler ADDRESS]",
             "       analyse VERB [options]     (analyse VERB --help for each)", "",
             "analyse VIDEO ... measures the take-off and writes the report",
             "(analyse VIDEO --help lists its options)", "", "verbs:"]
    lines += [f"  {name:<10} {text}" for name, (_, text) in VERBS.items()]
    lines += ["", "--debug (with any verb) shows the traceback of an internal error",
              "exit codes: 0 done (a trial without take-off is a result), 1 failed, 2 usage, "
              "129/130/143 hung up, interrupted, terminated"]
    return "\n".join(lines)


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"analyse: {record.levelname.lower()}: {record.getMessage()}"


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"analyse: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 failed, 2 usage)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ours = logging.getLogger("pipeline")
    if not ours.handlers:
        # the program's own records, one line each; a library's (Dask's, say) are about its
        # internals, and the error they lead to is the program's to say
        handler = logging.StreamHandler()
        handler.setFormatter(_Formatter())
        ours.addHandler(handler)
        ours.setLevel(logging.WARNING)
        ours.propagate = False
        if not logging.getLogger().handlers:
            logging.getLogger().addHandler(logging.NullHandler())
    if not argv or argv[0] in ("-h", "--help"):
        print(_top_help())
        return EXIT_OK if argv else EXIT_USAGE
    if argv[0] == "--version":
        print(f"analyse {__version__}")
        return EXIT_OK
    bad = next((a for a in argv if "\0" in a), None)
    if bad is not None:
        print(f"analyse: error: the argument {bad.replace(chr(0), '␀')!r} contains a NUL "
              "character", file=sys.stderr)
        return EXIT_USAGE
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    if not argv:
        print(_top_help())
        return EXIT_USAGE
    verb, rest = argv[0], argv[1:]
    try:
        exists = Path(verb).exists()
    except (OSError, ValueError):          # a name too long for the file system, say
        exists = False
    if verb in VERBS:
        command = VERBS[verb][0]
    elif (verb.startswith("-") or exists or Path(verb).suffix
          or ({"-h", "--help"} & set(rest) and not did_you_mean(verb, VERBS))):
        command, rest = analyse.run, argv     # analyse VIDEO ... (or VIDEO --help)
    else:
        print(f"analyse: error: {one_line(verb)!r} is neither a verb nor an existing video"
              f"{did_you_mean(verb, VERBS)} (see analyse --help)", file=sys.stderr)
        return EXIT_USAGE
    previous = {}
    try:
        # Ctrl-C, SIGTERM and a closed terminal: clean up, then exit 130, 143, 129 (never
        # while an output is being moved into place)
        for sig, handler in _HANDLERS.items():
            previous[sig] = signal.signal(sig, deferred(handler))
    except ValueError:                               # not the main thread: leave them
        previous = {}
    try:
        with warnings.catch_warnings():
            # the program's own warnings are shown; a library's (numpy's "All-NaN slice",
            # matplotlib's missing glyphs) are about its internals, not the user's data
            warnings.simplefilter("ignore")
            warnings.simplefilter("always", PipelineWarning)
            warnings.showwarning = _show_warning
            return command(rest)
    except PipelineError as exc:
        print(f"analyse: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:
        if exc.errno != errno.ENAMETOOLONG:
            if debug:
                raise
            print(f"analyse: internal error: {one_line(_describe(exc))} (run again with "
                  "--debug for the traceback)", file=sys.stderr)
            return EXIT_FAILED
        name = str(exc.filename or "a path")
        shown = name if len(name) <= 80 else f"{name[:40]}…{name[-20:]}"
        print(f"analyse: error: {one_line(shown)}: the name is too long for its file system "
              f"({len(name)} characters)", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("analyse: interrupted", file=sys.stderr)
        return 130
    except Terminated as stop:
        print(f"analyse: {'hung up' if stop.signum == signal.SIGHUP else 'terminated'}",
              file=sys.stderr)
        return 128 + stop.signum
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    except Exception as exc:   # a bug, or a failure no check foresaw: one line, not a traceback
        if debug:
            raise
        print(f"analyse: internal error: {one_line(_describe(exc))} (run again with --debug "
              "for the traceback)", file=sys.stderr)
        return EXIT_FAILED
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


class Terminated(BaseException):
    """SIGTERM or SIGHUP: raised where the program is, so that staged outputs are removed on
    the way out (as for Ctrl-C)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _terminated(signum, frame):
    raise Terminated(signum)


def _interrupted(signum, frame):
    raise KeyboardInterrupt


_HANDLERS = {signal.SIGINT: _interrupted, signal.SIGTERM: _terminated,
             signal.SIGHUP: _terminated}


def _describe(exc: BaseException) -> str:
    """An unexpected exception in words: an operating-system error names its file."""
    if isinstance(exc, OSError) and exc.strerror:
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror}"
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__

