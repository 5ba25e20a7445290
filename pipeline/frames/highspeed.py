"""High-speed camera files: Photron MRAW with its ``.cih``/``.cihx`` header, Phantom ``.cine``.

MRAW headers are read by ``pyMRAW`` (its parser of both header kinds, and its decoder of 12-bit
packed data, one frame at a time); ``.cine`` by ``pims`` (its reader of the Vision Research
file format: headers, tagged blocks, one frame at a time). ``pycine`` was not chosen: it
requires the full ``opencv-python``, which conflicts with the headless OpenCV this project
uses. Frames are streamed, never loaded as a whole. What the header says is the clip's truth:
the frame rate, the exposure, the image size, the frame count, the significant bits and the
first frame's number relative to the trigger. ``--fps`` and ``--exposure-ms`` still override
them, with a warning where they disagree
(:meth:`pipeline.frames.source.VideoSource.check_frame_rate`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import VideoError
from .source import VideoSource

__all__ = ["MrawVideo", "CineVideo", "MRAW_SUFFIXES", "CINE_SUFFIXES", "clip_files"]

MRAW_SUFFIXES = {".cih", ".cihx", ".mraw"}
CINE_SUFFIXES = {".cine"}


def _header_of(path: Path) -> Path:
    """The header of an MRAW clip given as its header or as its ``.mraw`` (the header beside
    it, ``.cihx`` before ``.cih``)."""
    if path.suffix.lower() != ".mraw":
        return path
    for suffix in (".cihx", ".cih"):
        header = path.with_suffix(suffix)
        if header.exists():
            return header
    raise VideoError(f"video {path}: no .cihx or .cih header beside it (the frame rate, size and "
                     "bit depth are in it)")


def _cihx_fields(header: Path) -> dict[str, str]:
    """Fields of a ``.cihx`` that pyMRAW's parser leaves out or reads in the wrong unit: the
    start frame, the colour type and the shutter (``shutterSpeed`` is the reciprocal of the
    exposure in s; ``shutterSpeedNsec`` the exposure in ns). The XML follows a binary preamble
    in the file."""
    import xml.etree.ElementTree as ET

    text = header.read_bytes().decode("utf-8", errors="ignore")
    start, end = text.find("<cih>"), text.rfind("</cih>")
    if start < 0 or end < 0:
        raise VideoError(f"video {header}: no <cih> element (not a Photron .cihx header)")
    try:
        root = ET.fromstring(text[start:end + len("</cih>")])
    except ET.ParseError as exc:
        raise VideoError(f"video {header}: not readable XML ({exc})") from None
    paths = {"start_frame": "frameInfo/startFrame", "colour": "imageDataInfo/colorInfo/type",
             "shutter_ns": "recordInfo/shutterSpeedNsec", "shutter": "recordInfo/shutterSpeed"}
    return {k: el.text.strip() for k, p in paths.items()
            if (el := root.find(p)) is not None and el.text}


def _shutter_s(value) -> float:
    """An exposure from a Photron header: ``1/N`` or a number N ≥ 1 (reciprocal seconds), or
    seconds below 1; NaN when unreadable."""
    text = str(value).strip()
    try:
        if "/" in text:
            num, den = text.split("/")
            return float(num) / float(den)
        v = float(text)
    except (ValueError, ZeroDivisionError):
        return math.nan
    return 1.0 / v if v >= 1.0 else v


def clip_files(path: Path) -> list[Path]:
    """The files a clip consists of: an MRAW clip's header and raw frames, else the file."""
    path = Path(path)
    if path.suffix.lower() in MRAW_SUFFIXES:
        header = _header_of(path) if path.suffix.lower() == ".mraw" else path
        return [header, header.with_suffix(".mraw")]
    return [path]


class MrawVideo(VideoSource):
    """A Photron MRAW clip (monochrome; 8, 12 packed or 16 bits per pixel)."""

    backend = "mraw"

    def __init__(self, path: Path, fps: float | None = None) -> None:
        super().__init__(path, fps)
        header = _header_of(path)
        try:
            import pyMRAW          # (imported when needed: it compiles its decoders on import)

            cih = pyMRAW.get_cih(str(header))
        except Exception as exc:        # its parser raises KeyError, ValueError, ExpatError
            raise VideoError(f"video {header}: not a readable Photron header "
                             f"({type(exc).__name__}: {exc})") from None
        self.header = cih
        try:
            self.width = int(cih["Image Width"])
            self.height = int(cih["Image Height"])
            self.claimed_frames = int(cih["Total Frame"])
            self.container_fps = float(cih["Record Rate(fps)"])
            self.bits_per_pixel = int(cih["Color Bit"])
            effective = int(cih.get("EffectiveBit Depth", self.bits_per_pixel))
            side = str(cih.get("EffectiveBit Side", "Lower")).lower()
            fmt = str(cih.get("File Format", "MRaw")).lower()
            if header.suffix.lower() == ".cihx":
                extra = _cihx_fields(header)
                colour = extra.get("colour", "mono").lower()
                self.first_frame_number = int(extra.get("start_frame", 0))
                shutter = float(extra["shutter_ns"]) * 1e-9 if "shutter_ns" in extra \
                    else _shutter_s(extra.get("shutter", "nan"))
            else:
                colour = str(cih.get("Color Type", "Mono")).lower()
                self.first_frame_number = int(cih.get("Start Frame", 0))
                ns = cih.get("Shutter Type2(nsec)")
                shutter = float(ns) * 1e-9 if ns not in (None, "") \
                    else _shutter_s(cih.get("Shutter Speed(s)", "nan"))
        except (KeyError, ValueError) as exc:
            raise VideoError(f"video {header}: the header lacks or garbles {exc}") from None
        if fmt != "mraw":
            raise VideoError(f"video {header}: file format {fmt!r}; only MRAW is read")
        if "colo" in colour:          # "Raw" is a monochrome sensor's raw data
            raise VideoError(f"video {header}: colour type {colour!r}; only monochrome MRAW "
                             "is read")
        if self.bits_per_pixel not in (8, 12, 16):
            raise VideoError(f"video {header}: {self.bits_per_pixel} bits per pixel; MRAW is "
                             "read at 8, 12 (packed) or 16")
        # 12-bit samples in the low bits of 16-bit words keep their 12 bits; in the high bits
        # they span the 16-bit range
        self.bit_depth = 8 if self.bits_per_pixel == 8 else \
            16 if side == "higher" else min(effective, self.bits_per_pixel)
        self.exposure_s = shutter if math.isfinite(shutter) and shutter > 0 else None
        self.raw = header.with_suffix(".mraw")
        if not self.raw.exists():
            raise VideoError(f"video {header}: its frames, {self.raw.name}, are not beside it")
        self.frame_bytes = self.width * self.height * self.bits_per_pixel // 8
        have = self.raw.stat().st_size // self.frame_bytes
        if have < self.claimed_frames:
            raise VideoError(f"video {self.raw}: truncated: the header says "
                             f"{self.claimed_frames} frames but the file holds {have}")
        self.header_trusted = True

    def _decode(self) -> Iterator[np.ndarray]:
        h, w = self.height, self.width
        dtype = {8: np.uint8, 12: np.uint8, 16: "<u2"}[self.bits_per_pixel]
        count = self.frame_bytes if self.bits_per_pixel == 12 else h * w
        import pyMRAW

        for i in range(self.claimed_frames):
            data = np.memmap(self.raw, dtype=dtype, mode="r", offset=i * self.frame_bytes,
                             shape=(count,))
            chunk = np.array(data)            # this frame's bytes only
            if self.bits_per_pixel == 12:      # two pixels in three bytes
                chunk.flags.writeable = False  # (the decoder's compiled signature)
                yield pyMRAW.nb_read_uint12(chunk).reshape(h, w)
            else:
                yield chunk.reshape(h, w)


DECIMATION_TOLERANCE = 0.01
"""A clip saved with every k-th recorded frame: the frames' time stamps give the record rate
over k to within this fraction."""


class CineVideo(VideoSource):
    """A Phantom ``.cine`` clip (monochrome, uncompressed; 8 or 16 bits per pixel, 10- and
    12-bit packed as pims reads them).

    The frame rate is the setup's record rate, unless the frames' own time stamps show the
    clip was saved with every k-th frame (Phantom Camera Control's decimation): then the
    record rate over k. The exposure is the median of the frames' own exposures (the tagged
    block), else the setup's shutter. ``first_frame_number`` is the first frame's number
    relative to the trigger."""

    backend = "cine"

    def __init__(self, path: Path, fps: float | None = None) -> None:
        super().__init__(path, fps)
        try:
            from pims.cine import Cine

            cine = Cine(str(path))
        except Exception as exc:       # struct.error, KeyError, TypeError from a bad file
            raise VideoError(f"video {path}: not a readable Phantom cine file "
                             f"({type(exc).__name__}: {exc})") from None
        self._cine = cine
        try:
            setup, bitmap = cine.setup_fields_dict, cine.bitmapinfo_dict
            self.width, self.height = int(bitmap["bi_width"]), int(bitmap["bi_height"])
            self.claimed_frames = len(cine)
            self.first_frame_number = int(cine.header_dict["first_image_no"])
            record_fps = float(setup["frame_rate"])
            real_bpp = int(setup.get("real_bpp", bitmap["bi_bit_count"]))
            shutter = float(setup.get("shutter_ns", 0)) * 1e-9
            exposures = [e for e in (cine.all_exposures or []) if e > 0]
            stamps = np.array([t.timestamp() + frac for t, frac in
                               (cine.frame_time_stamps or [])])
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            cine.close()
            raise VideoError(f"video {path}: the cine header lacks or garbles {exc}") from None
        if cine.cfa != 0:
            cine.close()
            raise VideoError(f"video {path}: a colour (CFA {cine.cfa}) cine; only monochrome "
                             "is read")
        if cine.compression != 0:
            cine.close()
            raise VideoError(f"video {path}: compressed cine (compression "
                             f"{cine.compression}); save it uncompressed")
        self.record_fps = record_fps
        self.container_fps = _saved_rate(record_fps, stamps)
        self.bit_depth = 8 if bitmap["bi_bit_count"] == 8 else min(max(real_bpp, 9), 16)
        exposure = float(np.median(exposures)) if exposures else shutter
        self.exposure_s = exposure if exposure > 0 else None
        self.header_trusted = True

    def _decode(self) -> Iterator[np.ndarray]:
        for j in range(self.claimed_frames):
            yield np.asarray(self._cine.get_frame(j))

    def close(self) -> None:
        self._cine.close()


def _saved_rate(record_fps: float, stamps: np.ndarray) -> float:
    """The rate of the frames as saved: ``record_fps``, or that over k when the time stamps
    show every k-th frame was kept (or the stamps' own rate when neither fits)."""
    steps = np.diff(stamps)
    steps = steps[steps > 0]
    if len(steps) < 2 or not record_fps > 0:
        return record_fps
    ratio = record_fps * float(np.median(steps))
    k = max(round(ratio), 1)
    if abs(ratio - k) <= DECIMATION_TOLERANCE * k:
        return record_fps / k
    return 1.0 / float(np.median(steps))
