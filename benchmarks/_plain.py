"""Plain decoding, the reference the speed ratios are measured against."""

from __future__ import annotations

import time
from pathlib import Path

from pipeline.frames.video import open_video


def plain_decoding(clip: Path, *, read_ahead: bool = False) -> tuple[int, float]:
    """Frames in ``clip`` and the seconds the project's fastest reader takes to decode them
    all, frames discarded: FFmpeg's own threads, without the read-ahead thread (which only
    pays while the caller works on the frames), or with it (``read_ahead``: as tracking reads
    the clip)."""
    with open_video(clip) as src:
        if not read_ahead:
            src.read_ahead = 0
        start = time.perf_counter()
        n = sum(1 for _ in src.frames())
        return n, time.perf_counter() - start
