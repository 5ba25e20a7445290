"""Take-off analysis of spring-driven jumping robots from high-speed video.

Stages: :mod:`pipeline.frames` → :mod:`pipeline.markers` → :mod:`pipeline.tracking` →
:mod:`pipeline.calibrate` → :mod:`pipeline.smoothing` → :mod:`pipeline.kinematics` →
:mod:`pipeline.fit` ↔ :mod:`pipeline.model` → report. :mod:`pipeline.synthetic` makes footage
with exact ground truth from the model.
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
