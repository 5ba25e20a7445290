"""Clips of another renderer (a folder per clip holding ``truth.json``, ``robot.toml``, the
video and perhaps ``checkerboards/``), run through the command line as a user runs them, and
the targets each is held to."""

from __future__ import annotations

import json
import os
from pathlib import Path

ENV = "TAKEOFF_EXTERNAL_FOOTAGE"
"""The environment variable that names the folder of the external clips (``e1/e1.mp4`` with
its ``truth.json`` and ``robot.toml``, …)."""


def footage_folder() -> Path:
    """Where the external clips are: the folder ``TAKEOFF_EXTERNAL_FOOTAGE`` names, else
    ``shared/footage`` beside the repository (where this project's machines keep them)."""
    here = Path(__file__).resolve().parents[2]
    return Path(os.environ.get(ENV) or here.parent / "shared" / "footage")

LIMITS = {  # knee angle (deg), CoM velocity (%), efficiency, take-off frame
    "e1": (0.6, 0.5, 0.005, 0.15),
    "e2": (0.6, 0.5, 0.005, 0.15),
    "e3": (1.0, 2.0, 0.005, None),
    "e5": (0.6, 0.5, 0.005, 0.15),
    "e6": (0.6, 0.5, 0.005, 0.15),
    "e7": (0.6, 0.5, 0.005, 0.15),
    "e8": (1.0, 1.0, 0.01, 0.15),
    "e9": (0.6, 0.5, 0.005, 0.15),
    "e10": (1.5, 1.0, 0.01, 0.15),
}


def analyse(clip: Path, out: Path) -> tuple[int, dict | None, dict]:
    """The clip in folder ``clip`` through ``analyse`` into ``out`` as a user runs it
    (calibrated first from its checkerboard photos where it has them; a rolling shutter
    given as a camera's data sheet gives it; a clip whose container's timestamps are the
    capture times without ``--fps``): the exit code, the summary (``None`` where none was
    written) and the clip's truth."""
    from ..cli import main

    name = clip.name
    info = json.loads((clip / "truth.json").read_text())
    video = info["video"]
    args = [str(clip / video["file"]), "--robot", str(clip / "robot.toml"), "--out", str(out)]
    if not video.get("vfr"):
        args += ["--fps", str(video["fps"])]
    shutter = video.get("rolling_shutter")
    if shutter:
        args += ["--rolling-shutter-ms", str(shutter["readout_ms"]),
                 "--readout", shutter["direction"]]
    boards = sorted((clip / "checkerboards").glob("*.png"))
    if boards:
        camera = out.parent / f"{name}.camera.toml"
        if main(["calibrate", *map(str, boards), "--pattern", "9x6", "--square-mm", "30",
                 "-o", str(camera)]) != 0:
            raise RuntimeError(f"{name}: its checkerboards did not calibrate")
        args += ["--camera", str(camera)]
    rc = main(args)
    found = list(out.glob("*/summary.json"))
    return rc, json.loads(found[0].read_text()) if found else None, info["truth"]
