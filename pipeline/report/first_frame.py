"""The picture a user reads marker positions from when the automatic robot search fails."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from ..errors import PipelineError, TrackingError
from ..markers.detect import Blob, RobotNotFound
from ..output import staged_files

__all__ = ["candidates_image", "explain_search_failure", "search_picture", "preview_picture",
           "write_search_picture", "search_failure_message", "picture_name"]

HOW_TO = ('pass --points "B=x,y A=x,y D=x,y F=x,y" (the markers\' pixel positions in the first '
          "frame analysed: B top, F foot, A left knee, D right knee) or --roi x0,y0,x1,y1 (search "
          "only there)")
HOW_TO_PAIR = ('pass --points "B=x,y F=x,y" (the markers\' pixel positions in the first frame '
               "analysed: B the body, F the foot) or --roi x0,y0,x1,y1 (search only there)")


def candidates_image(frame: np.ndarray, candidates: Sequence[Blob], *,
                     region: tuple[int, int, int, int] | None = None,
                     found: np.ndarray | None = None) -> np.ndarray:
    """The frame (BGR, pixel for pixel, so that any image viewer reads positions off it)
    with each candidate blob circled and labelled ``number: x,y`` (its centre in pixels),
    light markers in orange and dark ones in blue, and a ruler every 50 px along the top and
    left edges; the search ``region`` (``--roi``) as a white rectangle, and the markers
    ``found`` (B, A, D, F: ``(4, 2)`` px) named in green with the linkage between them."""
    grey = frame if frame.dtype == np.uint8 else cv2.normalize(frame, None, 0, 255,
                                                               cv2.NORM_MINMAX, cv2.CV_8U)
    img = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
    h, w = grey.shape[:2]
    font = cv2.FONT_HERSHEY_SIMPLEX

    def text(label, at, colour, scale=0.4):
        for dx, dy in ((-1, 0), (1, 0), (0, -1), (0, 1)):    # a dark outline, same advance
            cv2.putText(img, label, (at[0] + dx, at[1] + dy), font, scale, (0, 0, 0), 1,
                        cv2.LINE_AA)
        cv2.putText(img, label, at, font, scale, colour, 1, cv2.LINE_AA)

    for v in range(0, max(w, h), 50):
        long = v % 100 == 0
        if v < w:
            cv2.line(img, (v, 0), (v, 10 if long else 5), (255, 255, 255), 1)
            if long and v:
                text(str(v), (v - 10, 22), (255, 255, 255), 0.35)
        if v < h:
            cv2.line(img, (0, v), (10 if long else 5, v), (255, 255, 255), 1)
            if long and v:
                text(str(v), (13, v + 4), (255, 255, 255), 0.35)
    if region is not None:
        cv2.rectangle(img, region[:2], (region[2] - 1, region[3] - 1), (255, 255, 255), 1)
        text("--roi", (region[0] + 3, region[1] + 14), (255, 255, 255))
    if found is not None:
        for i, j in ((0, 1), (0, 2), (1, 3), (2, 3)):
            cv2.line(img, tuple(int(round(v)) for v in found[i]),
                     tuple(int(round(v)) for v in found[j]), (80, 220, 80), 1, cv2.LINE_AA)
        for name, (x, y) in zip("BADF", found):
            text(name, (int(x) - 16, int(y) + 16), (80, 220, 80), 0.5)
    for n, c in enumerate(candidates, start=1):
        colour = (0, 140, 255) if c.polarity > 0 else (255, 120, 0)
        centre = (int(round(c.x * 16)), int(round(c.y * 16)))
        cv2.circle(img, centre, int(round((c.radius + 2) * 16)), colour, 1, cv2.LINE_AA, 4)
        text(f"{n}: {c.x:.0f},{c.y:.0f}", (int(c.x + c.radius + 3), int(c.y - c.radius)),
             colour)
    return img


def picture_name(name: str) -> str:
    return f"{name}.first_frame.png"


def search_picture(exc: RobotNotFound) -> bytes:
    """:func:`candidates_image` of a failed search as PNG bytes."""
    return _png(candidates_image(exc.frame, exc.candidates, region=exc.region))


def preview_picture(frame: np.ndarray, detection, region=None) -> bytes:
    """:func:`candidates_image` of a search that found the robot (``detection``, a
    :class:`~pipeline.markers.detect.RobotDetection`) as PNG bytes."""
    return _png(candidates_image(frame, detection.candidates, region=region,
                                 found=detection.positions))


def _png(image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", image)
    if not ok:                                                  # pragma: no cover
        raise TrackingError("cannot encode the picture of the candidate blobs")
    return data.tobytes()


def write_search_picture(png: bytes, directory: Path, name: str) -> Path:
    """Write ``<name>.first_frame.png`` into ``directory`` (never over a file the program
    did not write) and return its path."""
    with staged_files(directory) as tmp:
        (tmp / picture_name(name)).write_bytes(png)
    return Path(directory) / picture_name(name)


def search_failure_message(failure: str, picture: Path | None, why_not: str = "", *,
                           joints: tuple[str, ...] = ("B", "A", "D", "F")) -> str:
    """The error of a failed search (``failure``, the search's own message): where the
    numbered candidate blobs are and how to give the markers (``joints``) by hand."""
    how = HOW_TO if len(joints) == 4 else HOW_TO_PAIR
    if picture is None:
        return f"{failure}; {how} (the picture of the candidate blobs could not be " \
               f"written: {why_not})"
    return f"{failure}; the candidate blobs are numbered in {picture}: {how}"


def explain_search_failure(exc: RobotNotFound, directory: Path, name: str) -> TrackingError:
    """Write the picture of a failed search into ``directory`` and return the error to raise
    instead of ``exc`` (:func:`search_failure_message`)."""
    try:
        picture, why_not = write_search_picture(search_picture(exc), directory, name), ""
    except (OSError, PipelineError) as err:     # the failure itself still gets reported
        picture, why_not = None, str(err)
    return TrackingError(search_failure_message(str(exc), picture, why_not, joints=exc.joints))
