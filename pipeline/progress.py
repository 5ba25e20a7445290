"""Where a run is: the stages the analysis passes, told to whoever listens (the command line
shows them on a terminal). Nobody listening, a stage costs nothing.

    with progress.listening(print):
        pipeline.analyse_video("clip.mp4")     # prints "tracking", "smoothing and fit", ...
"""

from __future__ import annotations

import contextlib
import contextvars
from typing import Callable, Iterator

__all__ = ["STAGES", "stage", "listening"]

STAGES = ("tracking", "smoothing and fit", "loss budget", "figures and report")
"""The stages of one trial's analysis, in their order (a trial from imported tracks skips
the tracking)."""

_listener: contextvars.ContextVar[Callable[[str], None] | None] = contextvars.ContextVar(
    "stage listener", default=None)


def stage(name: str) -> None:
    """The run enters stage ``name`` (one of :data:`STAGES`)."""
    listener = _listener.get()
    if listener is not None:
        listener(name)


@contextlib.contextmanager
def listening(listener: Callable[[str], None]) -> Iterator[None]:
    """Within the block, each stage entered is passed to ``listener``."""
    token = _listener.set(listener)
    try:
        yield
    finally:
        _listener.reset(token)
