"""Take-off analysis of spring-driven jumping robots from high-speed video.

The Python interface (each name imported when first used, so that the command line starts
fast)::

    import pipeline
    result = pipeline.analyse_video("clip.mp4")           # the shipped demonstrator's spec
    result.summary.takeoff.knee_angle                     # Estimate(value, sd, "deg")
    result.timeseries                                     # DataFrame, unit-suffixed columns

Opening and tracking a video (:func:`open_video`, :func:`track_video`), importing tracks
(:func:`read_tracks`), analysing a video or tracks (:func:`analyse_video`,
:func:`analyse_tracks`), loading a robot spec and a camera file (:func:`load_robot`,
:func:`load_camera`), running a batch (:func:`load_manifest`, :func:`trials_from_videos`,
:func:`run_batch`) and reading results folders back (:func:`load_result`,
:func:`load_batch`); see the guide's "Using it from Python".

Stages: :mod:`pipeline.frames` → :mod:`pipeline.markers` → :mod:`pipeline.tracking` →
:mod:`pipeline.calibrate` → :mod:`pipeline.smoothing` → :mod:`pipeline.kinematics` →
:mod:`pipeline.fit` ↔ :mod:`pipeline.model` → :mod:`pipeline.summary` → report; one trial
from its inputs to its folder in :mod:`pipeline.trial`, many in :mod:`pipeline.batch`.
:mod:`pipeline.synthetic` makes footage with exact ground truth from the model.
"""

import os
from importlib.metadata import PackageNotFoundError, version

# OpenCV's FFmpeg reader and OpenCV itself print their own log lines (a truncated file's
# "moov atom not found"); the program reports every failure itself, in one line. Set before
# cv2 is first imported; a user's own setting wins.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")

DISTRIBUTION = "takeoff-analysis"
"""The name the package is installed under (``pip install takeoff-analysis``; the import name
``pipeline`` is taken on the package index by an unrelated project)."""

try:
    __version__ = version(DISTRIBUTION)
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

G_MPS2 = 9.81
"""Gravitational acceleration used throughout (m/s²)."""


_API = {
    # functions
    "open_video": "frames.video", "track_video": "analysis", "read_tracks": "importers",
    "analyse_video": "analysis", "analyse_tracks": "analysis", "load_robot": "robot",
    "load_camera": "calibrate", "load_manifest": "manifest",
    "trials_from_videos": "manifest", "run_batch": "batch", "load_result": "results",
    "load_batch": "results",
    # what they take and return
    "RobotSpec": "robot", "CameraCalibration": "calibrate", "VideoSource": "frames.source",
    "TrackedVideo": "analysis", "Tracks": "tracking", "TrialResult": "analysis",
    "Kinematics": "kinematics", "FitResult": "fit", "TrialSummary": "summary",
    "Estimate": "summary", "Trial": "trial", "TrialOptions": "trial", "Outcome": "trial",
    "BatchRun": "batch", "RollingShutter": "capture",
    "SavedTrial": "results", "SavedBatch": "results", "PipelineError": "errors",
    "PipelineWarning": "errors",
}
"""The public names and the modules they live in."""

__all__ = ["DISTRIBUTION", "__version__", "G_MPS2", *_API]


def __getattr__(name: str):
    """A public name, imported from its module when first asked for (PEP 562)."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'pipeline' has no attribute {name!r}")
    from importlib import import_module

    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_API})
