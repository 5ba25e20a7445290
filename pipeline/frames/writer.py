"""Frames out: video files written through PyAV (FFmpeg), frame by frame.

:class:`PyAVWriter` encodes frames as they come: H.264 at a constant quality for rendered
footage (:meth:`PyAVWriter.h264`) and for watching (:meth:`PyAVWriter.viewing`), lossless FFV1
at more than 8 bits (:meth:`PyAVWriter.deep_ffv1`), with timestamps where given.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np

__all__ = ["PyAVWriter", "VIEWING_FPS"]

VIEWING_FPS = 30.0
"""The rate a video made for watching plays at unless told (an overlay of a high-speed clip:
the capture in slow motion)."""


class PyAVWriter:
    """Frames through PyAV: ``codec`` with the stream's ``pix_fmt`` and ``options``, each
    frame handed over as ``frame_format``."""

    def __init__(self, path: Path, fps: float, width: int, height: int, *, codec: str,
                 pix_fmt: str, frame_format: str, options: dict | None = None,
                 container_options: dict | None = None) -> None:
        import av

        self._av = av
        self.container = av.open(str(path), "w", options=container_options or {})
        self.stream = self.container.add_stream(codec, rate=Fraction(fps).limit_denominator(
            1000))
        self.stream.width, self.stream.height = width, height
        self.stream.pix_fmt = pix_fmt
        if options:
            self.stream.options = options
        self.format = frame_format

    @classmethod
    def h264(cls, path: Path, fps: float, width: int, height: int, colour: bool, crf: int,
             preset: str) -> "PyAVWriter":
        """H.264 (libx264) at a constant quality (CRF): small files, and at a low CRF the small
        motions that marker timing depends on survive the compression. "grain" keeps fine
        detail (without it the first sub-pixel steps of a marker that starts to move are
        dropped as noise); one thread and no rate-control lookahead make a rendered trial the
        same file every time (with it, libx264 here gives a different bitstream now and then
        from the same frames)."""
        return cls(path, fps, width, height, codec="libx264", pix_fmt="yuv420p",
                   frame_format="bgr24" if colour else "gray",
                   options={"crf": str(crf), "preset": preset, "tune": "grain", "threads": "1",
                            "x264-params": "rc-lookahead=0:mbtree=0"})

    @classmethod
    def viewing(cls, path: Path, fps: float, width: int, height: int) -> "PyAVWriter":
        """H.264 (libx264, yuv420p) of colour frames for watching: browsers and players take
        it; the index up front (``faststart``) lets a browser play it while it loads. Width
        and height must be even (yuv420p)."""
        writer = cls(path, fps, width, height, codec="libx264", pix_fmt="yuv420p",
                     frame_format="bgr24", options={"crf": "20", "preset": "veryfast"},
                     container_options={"movflags": "+faststart"}
                     if Path(path).suffix.lower() in (".mp4", ".mov", ".m4v") else None)
        return writer

    @classmethod
    def deep_ffv1(cls, path: Path, fps: float, width: int, height: int, bits: int
                  ) -> "PyAVWriter":
        """Lossless FFV1 at 9–16 bits (``gray{bits}le``): what the PyAV reader delivers back
        exactly."""
        fmt = f"gray{bits}le" if bits < 16 else "gray16le"
        return cls(path, fps, width, height, codec="ffv1", pix_fmt=fmt, frame_format=fmt)

    TIME_BASE = Fraction(1, 1_000_000)
    """Timestamps given with :meth:`write` are written to the microsecond."""

    def write(self, frame: np.ndarray, time_s: float | None = None) -> None:
        """Encode ``frame``, at ``time_s`` on the container's clock where given (else the
        next tick at the stream's rate)."""
        vf = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format=self.format)
        if time_s is not None:
            if self.stream.codec_context.time_base != self.TIME_BASE:
                self.stream.codec_context.time_base = self.TIME_BASE
                self.stream.time_base = self.TIME_BASE
            vf.pts = round(time_s / self.TIME_BASE)
            vf.time_base = self.TIME_BASE
        for packet in self.stream.encode(vf):
            self.container.mux(packet)

    def release(self) -> None:
        for packet in self.stream.encode():
            self.container.mux(packet)
        self.container.close()
