"""Video sources: open a clip, read its metadata and stream grey frames in bounded memory.

Readers share one small contract (as pims does): ``width``, ``height``, ``container_fps``,
``fps`` (the capture rate: ``--fps`` if given, else the container's), ``claimed_frames`` (what
the container says), and :meth:`VideoSource.frames`, a generator of ``(index, frame)`` with
``frame`` a 2-D array of grey levels (luma): ``uint8``, or ``uint16`` for deeper footage, whose
significant bits are ``bit_depth`` (values up to ``2**bit_depth − 1``, never rounded to 8
bits). Three readers:

* :class:`PyAVVideo` — PyAV: the luma plane straight from the decoder, no colour conversion,
  frame-threaded; the fastest, and the decoder's error reports reveal damaged data it would
  otherwise conceal;
* :class:`OpenCVVideo` — OpenCV/FFmpeg with ``CAP_PROP_CONVERT_RGB`` off: the luma plane too
  (a fallback: it cannot see damage the decoder concealed);
* :class:`ImageFolder` — a folder of numbered images (``frame_000001.png`` ...): TIFF through
  ``tifffile``, the rest through OpenCV, 8 or 16 bits;
* :class:`~pipeline.frames.highspeed.MrawVideo`,
  :class:`~pipeline.frames.highspeed.CineVideo` — Photron MRAW and Phantom cine clips
  (:mod:`pipeline.frames.highspeed`).

A clip that cannot be opened, holds no decodable frame or decodes to fewer frames than its
container claims raises :class:`~pipeline.errors.VideoError` naming the file.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import stat
import sys
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from ..errors import PipelineError, VideoError, check_argument
from .highspeed import CINE_SUFFIXES, MRAW_SUFFIXES, CineVideo, MrawVideo
from .source import (PLAYBACK_RATE_LIMIT_FPS, READ_AHEAD_FRAMES, CoarseClock, FrameRateWarning,
                     VideoSource, clock_from_timestamps, missing_frames)

log = logging.getLogger(__name__)

__all__ = ["VideoSource", "OpenCVVideo", "PyAVVideo", "ImageFolder", "open_video", "to_8bit",
           "FrameRateWarning", "PLAYBACK_RATE_LIMIT_FPS", "available_backends"]

IMAGE_SUFFIXES = {".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg", ".pgm"}


def _reason(exc: Exception) -> str:
    """An FFmpeg error in words (its text without the raw error number and the path)."""
    text = getattr(exc, "strerror", None)
    return str(text) if text else str(exc)


def _quiet_opencv(silent: bool = False) -> None:
    """OpenCV logs a warning for the raw luma read; it is expected here (``silent``: and its
    errors about a damaged file, which the program says itself)."""
    logging_ = getattr(getattr(cv2, "utils", None), "logging", None)
    if logging_ is not None:
        logging_.setLogLevel(logging_.LOG_LEVEL_SILENT if silent else
                             logging_.LOG_LEVEL_ERROR)


class OpenCVVideo(VideoSource):
    """OpenCV/FFmpeg reader returning the decoder's luma plane (planar YUV and grey), else grey
    from its BGR conversion (RGB, packed YUV)."""

    backend = "opencv"

    def __init__(self, path: Path, fps: float | None = None) -> None:
        super().__init__(path, fps)
        _quiet_opencv()
        cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
        if not cap.isOpened():
            raise VideoError(f"video {path}: cannot be opened (not a video, or truncated or "
                             "corrupt)")
        self.width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        self.height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        rate = cap.get(cv2.CAP_PROP_FPS)
        self.container_fps = float(rate) if rate and np.isfinite(rate) and rate > 0 else None
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self.claimed_frames = count if count > 0 else None
        cap.release()
        # OpenCV does not say the pixel format; with its conversion off it hands over the
        # first plane as 8-bit, which is the luma only for planar YUV and grey
        pix_fmt = stream_pixel_format(path)
        deep = DEEP_FORMAT.fullmatch(pix_fmt or "")
        if deep:
            raise VideoError(f"video {path}: {deep.group(1)}-bit frames ({pix_fmt}), which the "
                             "OpenCV reader would cut to 8 bits: use --backend pyav")
        self._raw = pix_fmt is None or pix_fmt in LUMA_FORMATS
        self.has_colour = _has_colour(pix_fmt)
        self.chroma_step = _chroma_step(pix_fmt)
        if self.width <= 0 or self.height <= 0:
            raise VideoError(f"video {path}: has no video stream (not a video, or corrupt)")
        _read_clock(self)

    def _decode(self) -> Iterator[np.ndarray]:
        _quiet_opencv()
        cap = cv2.VideoCapture(str(self.path), cv2.CAP_FFMPEG)
        colour = self.has_colour and (self.colour_out or self.projection is not None)
        raw = self._raw and not colour and cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        h, w = self.height, self.width
        try:
            while True:
                ok, frame = cap.read()
                if not ok:
                    return
                if colour and frame.ndim == 3:
                    yield frame if self.colour_out else self.projection.apply(frame)
                elif frame.ndim == 2 and frame.shape[0] >= h and frame.shape[1] >= w and raw:
                    yield frame[:h, :w]            # the luma plane (planar YUV)
                elif frame.ndim == 3:
                    yield cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
                else:
                    frame = frame.reshape(-1)[: h * w].reshape(h, w) if frame.size >= h * w \
                        else None
                    if frame is None:
                        raise VideoError(f"video {self.path}: unexpected decoded frame layout")
                    yield frame
        finally:
            cap.release()


class PyAVVideo(VideoSource):
    """PyAV reader returning the luma plane without conversion (multi-threaded decoding)."""

    backend = "pyav"

    def __init__(self, path: Path, fps: float | None = None, threads: int = 2) -> None:
        import av

        super().__init__(path, fps)
        self._av = av
        self.threads = max(int(threads), 1)
        try:
            with av.open(str(path)) as container:
                if not container.streams.video:
                    raise VideoError(f"video {path}: has no video stream (not a video, or "
                                     "corrupt)")
                stream = container.streams.video[0]
                self.width = stream.codec_context.width
                self.height = stream.codec_context.height
                rate = stream.average_rate or stream.base_rate
                self.container_fps = float(rate) if rate else None
                self.claimed_frames = int(stream.frames) or None
                pix_fmt = stream.codec_context.pix_fmt or ""
        except VideoError:
            raise
        except Exception as exc:  # PyAV raises many FFmpeg error classes
            raise VideoError(f"video {path}: cannot be opened (not a video, or truncated or "
                             f"corrupt: {_reason(exc)})") from None
        if not self.width or not self.height:
            raise VideoError(f"video {path}: has no video stream (not a video, or corrupt)")
        deep = DEEP_FORMAT.fullmatch(pix_fmt)
        if deep:
            self.bit_depth = int(deep.group(1))
        self.has_colour = _has_colour(pix_fmt)
        self.chroma_step = _chroma_step(pix_fmt)
        _read_clock(self)

    def _decode(self) -> Iterator[np.ndarray]:
        av = self._av
        import av.logging as avlog

        h, w = self.height, self.width
        try:
            container = av.open(str(self.path))
        except Exception as exc:
            raise VideoError(f"video {self.path}: cannot be opened ({_reason(exc)})") from None
        previous = avlog.get_level()
        avlog.set_level(avlog.ERROR)
        try:
            # decoders conceal damaged data; their error messages are how corruption shows
            with container, avlog.Capture(local=False) as logs:
                stream = container.streams.video[0]
                if self.threads > 1:  # FFmpeg's frame threads (2: measured best)
                    stream.thread_type = "AUTO"
                    stream.thread_count = self.threads
                else:
                    stream.thread_count = 1
                n = 0
                colour = self.has_colour and (self.colour_out or self.projection is not None)
                try:
                    for n, frame in enumerate(container.decode(stream), start=1):
                        errors = [m for lvl, _, m in logs if lvl is not None and lvl <= 16]
                        if errors:
                            raise VideoError(f"video {self.path}: corrupt: the decoder reports "
                                             f"damaged data near frame {n - 1} "
                                             f"({errors[0].strip()})")
                        if colour and not self.colour_out and frame.format.name in YUV420:
                            planes = [np.frombuffer(p, np.uint8).reshape(
                                -1, p.line_size)[:, :(w if k == 0 else (w + 1) // 2)]
                                for k, p in enumerate(frame.planes[:3])]
                            yield self.projection.apply_yuv420(
                                planes[0][:h], planes[1][:(h + 1) // 2],
                                planes[2][:(h + 1) // 2],
                                full_range=frame.format.name == "yuvj420p")
                        elif colour:
                            bgr = _bgr(frame)
                            yield bgr if self.colour_out else self.projection.apply(bgr)
                        elif frame.format.name in LUMA_FORMATS:
                            plane = frame.planes[0]
                            yield np.frombuffer(plane, np.uint8).reshape(
                                h, plane.line_size)[:, :w]
                        elif self.bit_depth > 8:        # a deep format (DEEP_FORMAT)
                            plane = frame.planes[0]
                            yield np.frombuffer(plane, "<u2").reshape(
                                h, plane.line_size // 2)[:, :w]
                        else:      # RGB, packed YUV, palette: grey from BGR (as OpenCV)
                            yield cv2.cvtColor(_bgr(frame), cv2.COLOR_BGR2GRAY)
                except av.error.FFmpegError as exc:
                    raise VideoError(f"video {self.path}: corrupt: decoding failed after {n} "
                                     f"frames ({_reason(exc)})") from None
        finally:
            avlog.set_level(previous)


def _bgr(frame) -> np.ndarray:
    """A decoded frame in BGR, converted on this thread alone: PyAV keeps its converter
    from call to call, and a converter's own threads are not copied into a process forked
    from this one (a batch's worker), which would wait on them forever."""
    return frame.to_ndarray(format="bgr24", threads=1)


def _has_colour(pix_fmt: str | None) -> bool:
    """Whether frames of this pixel format have 8-bit colour (chroma planes or RGB)."""
    return bool(pix_fmt) and not pix_fmt.startswith(("gray", "ya", "mono")) and \
        DEEP_FORMAT.fullmatch(pix_fmt) is None and not re.search(r"(9|1[0-6])(le|be)$", pix_fmt)


def _chroma_step(pix_fmt: str | None) -> int:
    """Pixels a chroma sample spans (the wider way) in this pixel format."""
    return 2 if pix_fmt and re.search(r"4(20|22|11|10|40)|nv(12|21|16)", pix_fmt) else 1


YUV420 = frozenset(("yuv420p", "yuvj420p"))
"""Planar 4:2:0 formats a projection of colour is computed from directly (the planes)."""
LUMA_FORMATS = frozenset(("gray", "yuv420p", "yuvj420p", "yuv422p", "yuvj422p", "yuv444p",
                          "yuvj444p", "yuv410p", "yuv411p", "yuvj411p", "yuv440p", "yuvj440p",
                          "nv12", "nv21", "nv16", "nv24", "nv42", "yuva420p", "yuva422p",
                          "yuva444p"))
"""8-bit pixel formats whose first plane is the luma, used as it is (both readers)."""
DEEP_FORMAT = re.compile(r"(?:gray|yuva?4[0-4]{2}p|yuvj4[0-4]{2}p)(9|1[0-6])le")
"""Pixel formats with more than 8 bits whose first plane is the luma (little-endian words):
read as ``uint16`` with that many significant bits (PyAV only)."""


def container_timestamps(path: Path) -> tuple[list[float], float] | None:
    """Each frame's presentation time in a video file's first video stream (s, in
    presentation order) and the stream's time base, from its packets (no decoding); ``None``
    where PyAV is missing or the container gives no timestamps."""
    try:
        import av

        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            base = stream.time_base
            stamps = sorted(p.pts for p in container.demux(stream) if p.pts is not None
                            and p.size)
    except Exception:       # PyAV missing, or its many FFmpeg error classes
        return None
    if not stamps or base is None:
        return None
    return [float(ts * base) for ts in stamps], float(base)


def _read_clock(source: VideoSource) -> None:
    """Set a video file's clock from its container's timestamps: the frame rate from its
    frame interval (an average rate would count a gap as slower frames), and, where frames
    are missing or repeat a timestamp, each frame's place (:class:`~pipeline.frames.source.Clock`;
    a warning names them); where the frames were captured at uneven times, each one's offset
    from its place (a note says so)."""
    stamps = container_timestamps(source.path)
    if stamps is None:
        return
    try:
        clock = clock_from_timestamps(stamps[0], path=source.path, tick_s=stamps[1])
    except CoarseClock as exc:              # frames in the order the file holds them
        log.info("%s", exc)
        return
    if not np.isfinite(clock.interval_s):
        return
    declared = source.container_fps
    if not declared or abs(declared * clock.interval_s - 1.0) > 1e-4:
        source.container_fps = round(1.0 / clock.interval_s, 6)
    if clock.offsets_s is not None:
        off = np.asarray(clock.offsets_s)
        source.capture_offsets_s = list(clock.offsets_s)
        source.notes.append(f"video {source.path}: the frames were captured at uneven times "
                            f"(by the container's timestamps: sd {np.std(off) * 1e3:.3g} ms, "
                            f"at most {np.max(np.abs(off)) * 1e3:.3g} ms off an even clock of "
                            f"{1 / clock.interval_s:.6g} fps): each is timed by its timestamp")
    if clock.even:
        return
    source.frame_numbers = list(clock.places)
    source.repeated_frames = clock.repeated
    missing, repeated = clock.missing, clock.repeated
    if missing:
        source.notes.append(f"video {source.path}: the timestamps skip {len(missing)} "
                            f"frame(s) ({_frames_text(missing)}), tracked as gaps")
    if repeated:
        source.notes.append(f"video {source.path}: {len(repeated)} frame(s) repeat the previous "
                            f"frame's timestamp ({_frames_text(repeated)}), left out")


def _frames_text(frames: list[int], most: int = 5) -> str:
    """``frames 3, 4, 9`` (the first ``most``, then how many more)."""
    head = ", ".join(str(f) for f in frames[:most])
    more = f" and {len(frames) - most} more" if len(frames) > most else ""
    return f"frame{'s' if len(frames) > 1 else ''} {head}{more}"


def stream_pixel_format(path: Path) -> str | None:
    """The pixel format of a video file's first video stream, as FFmpeg (PyAV) names it;
    ``None`` if PyAV cannot tell."""
    try:
        import av

        with av.open(str(path)) as container:
            return container.streams.video[0].codec_context.pix_fmt
    except Exception:       # PyAV missing, or its many FFmpeg error classes
        return None


def _check_numbering(path: Path, numbered: list[tuple[int, Path]], *,
                     allow_gaps: bool = False) -> None:
    """The frames' numbers must run on one by one: a missing frame would shift every later
    one on the clock (a take-off a whole frame late), and two files with one number leave the
    order to chance. Either is an error naming the first such frame; with ``allow_gaps`` the
    numbers are the clock, and only a doubled number is an error."""
    for (a, pa), (b, pb) in zip(numbered, numbered[1:]):
        if b == a:
            raise VideoError(f"video {path}: {pa.name} and {pb.name} both give frame number "
                             f"{a}")
        if b != a + 1 and not allow_gaps:
            missing = f"frame {a + 1}" if b == a + 2 else f"frames {a + 1}-{b - 1}"
            raise VideoError(f"video {path}: {missing} missing (between {pa.name} and "
                             f"{pb.name}); the clock of every later frame would be wrong "
                             "(pass --allow-gaps if the numbers are the capture's frame "
                             "numbers)")


class ImageFolder(VideoSource):
    """A folder of numbered images, in the order of the number in their names (the last
    run of digits). With ``allow_gaps`` the numbers are the frames' places on the clock, so a
    frame the camera dropped is a gap (:attr:`frame_numbers`), not a shift of all later ones.
    """

    backend = "images"

    def __init__(self, path: Path, fps: float | None = None, *,
                 allow_gaps: bool = False) -> None:
        super().__init__(path, fps)
        files = [p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES]
        numbered = []
        for p in files:
            digits = re.findall(r"\d+", p.stem)
            if digits:
                numbered.append((int(digits[-1]), p.name, p))
        if not numbered:
            raise VideoError(f"video {path}: the folder holds no numbered images")
        numbered.sort()
        _check_numbering(path, [(n, p) for n, _, p in numbered], allow_gaps=allow_gaps)
        self.files = [p for _, _, p in numbered]
        first, declared = _read_grey(self.files[0])
        self.height, self.width = first.shape
        self.dtype = first.dtype
        self.bit_depth = significant_bits(first, declared)
        self.container_fps = None
        self.claimed_frames = len(self.files)
        first_number = numbered[0][0]
        if numbered[-1][0] - first_number + 1 != len(numbered):
            self.frame_numbers = [n - first_number for n, _, _ in numbered]
            missing = missing_frames(self.frame_numbers)
            self.notes.append(f"video {path}: {len(missing)} frame(s) missing from the "
                              f"numbering (first: {missing[0] + first_number}), tracked as "
                              "gaps")

    def _decode(self) -> Iterator[np.ndarray]:
        for p in self.files:
            img, _ = _read_grey(p)
            if img.shape != (self.height, self.width):
                raise VideoError(f"video {p}: size {img.shape[1]}x{img.shape[0]} differs from "
                                 f"the first image's {self.width}x{self.height}")
            if img.dtype != self.dtype:
                raise VideoError(f"video {p}: {img.dtype} grey levels, but the first image's "
                                 f"are {self.dtype}")
            yield img


LIBRARY_LINES = (b"libpng ", b"Corrupt JPEG", b"Premature end of JPEG", b"Invalid JPEG",
                 b"Warning: ", b"[ERROR:", b"[ WARN:")
"""What the image libraries under OpenCV print straight to the process's stderr about a
damaged file (which the program says in its own words)."""


@contextlib.contextmanager
def _library_lines_held() -> Iterator[None]:
    """The process's stderr (file descriptor 2) caught while the block runs: the image
    libraries' own lines (:data:`LIBRARY_LINES`) are dropped, anything else written meanwhile
    (another thread's) is passed on."""
    try:
        sys.stderr.flush()
        read, write = os.pipe()
        saved = os.dup(2)
    except (OSError, ValueError):
        yield
        return
    os.set_blocking(read, False)
    os.dup2(write, 2)
    os.close(write)
    caught = bytearray()
    try:
        yield
    finally:
        os.dup2(saved, 2)            # the pipe's last writer closed: it reads to its end
        os.close(saved)
        with contextlib.suppress(BlockingIOError):
            while chunk := os.read(read, 65536):
                caught += chunk
        os.close(read)
        kept = [ln for ln in bytes(caught).splitlines(keepends=True)
                if not ln.lstrip().startswith(LIBRARY_LINES)]
        if kept:
            os.write(2, b"".join(kept))


def read_image(path: Path, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray | None:
    """``cv2.imread`` without the image libraries' own lines on stderr (``None``: not a
    readable image, for the caller to say so)."""
    _quiet_opencv(silent=True)
    with _library_lines_held():
        return cv2.imread(str(path), flags)


def to_8bit(frame: np.ndarray, bit_depth: int) -> np.ndarray:
    """A frame's grey levels cut to 8 bits, for pictures only (never for measuring)."""
    if frame.dtype == np.uint8:
        return frame
    return np.minimum(frame >> max(bit_depth - 8, 0), 255).astype(np.uint8)


TIFF_SUFFIXES = {".tif", ".tiff"}
CAMERA_SUFFIXES = MRAW_SUFFIXES | CINE_SUFFIXES
"""High-speed camera files (:mod:`pipeline.frames.highspeed`)."""


def _read_grey(path: Path) -> tuple[np.ndarray, int | None]:
    """One image as grey levels at its own depth (``uint8`` or ``uint16``; colour to grey by
    the luma weights) and the bits per sample its header declares (``None``: not said).
    TIFF through ``tifffile`` (OpenCV would drop 16-bit TIFFs it cannot decode, and reports
    no bits per sample), the rest through OpenCV."""
    declared = None
    try:
        if path.suffix.lower() in TIFF_SUFFIXES:
            import tifffile

            with tifffile.TiffFile(path) as tif:
                page = tif.pages[0]
                img = page.asarray()
                declared = int(page.bitspersample)
                top = page.tags.get("MaxSampleValue")       # the significant bits, if said
                if top is not None and np.ndim(top.value) == 0 and 0 < int(top.value):
                    declared = min(declared, int(top.value).bit_length())
                rgb = page.photometric == tifffile.PHOTOMETRIC.RGB
            if img.ndim == 3 and rgb:
                img = img[..., 2::-1] if img.shape[-1] >= 3 else img
        else:
            img = read_image(path)
    except Exception as exc:        # tifffile raises its own and numpy's errors
        raise VideoError(f"video {path}: not a readable image ({_reason(exc)})") from None
    if img is None:
        raise VideoError(f"video {path}: not a readable image")
    if img.dtype not in (np.uint8, np.uint16):
        raise VideoError(f"video {path}: {img.dtype} samples; 8- or 16-bit unsigned grey "
                         "levels are read")
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else
                           cv2.COLOR_BGRA2GRAY)
    if img.ndim != 2:
        raise VideoError(f"video {path}: an image of shape {img.shape} is not a grey or "
                         "colour frame")
    return img, declared


def significant_bits(frame: np.ndarray, declared: int | None = None) -> int:
    """The grey levels' significant bits: 8 for ``uint8``; for ``uint16``, what the header
    declares when it is less than 16, else the fewest of 10, 12, 14 and 16 bits that hold the
    frame's largest value (cameras store 10–12-bit samples in 16-bit words, most often in the
    low bits)."""
    if frame.dtype == np.uint8:
        return 8
    if declared is not None and 8 < declared < 16:
        return int(declared)
    need = int(frame.max()).bit_length()
    return next(b for b in (10, 12, 14, 16) if b >= need)


def check_present(path: Path, what: str = "video",
                  error: type[PipelineError] = VideoError) -> None:
    """An ``error`` naming ``path`` where nothing is there: not found, or a symbolic link
    to nothing."""
    if not path.exists():
        if path.is_symlink():
            raise error(f"{what} {path}: a symbolic link to nothing (broken, or a loop)")
        raise error(f"{what} {path}: file not found")


def check_regular(path: Path, what: str = "video") -> None:
    """Refuse (:class:`~pipeline.errors.VideoError`, naming it) a FIFO, device or socket
    where a file is read: reading one would wait for ever, or never end."""
    try:
        mode = Path(path).stat().st_mode
    except OSError:
        return                         # a missing file is the reader's to name
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        kind = "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else \
            "a device"
        raise VideoError(f"{what} {path}: is {kind}, not a file")


def available_backends() -> list[str]:
    """Readers usable here for video files, fastest first."""
    out = []
    try:
        import av  # noqa: F401

        out.append("pyav")
    except ImportError:
        pass
    out.append("opencv")
    return out


def open_video(path: str | Path, *, fps: float | None = None, backend: str = "auto",
               threads: int = 2, allow_gaps: bool = False,
               places: list[int | None] | None = None) -> VideoSource:
    """Open a video file or a folder of numbered images.

    Parameters
    ----------
    path
        Video file (anything FFmpeg reads: mp4, avi, mov, mkv), Photron MRAW (its ``.cihx``,
        ``.cih`` or ``.mraw``), Phantom ``.cine`` or folder of images.
    fps
        Capture rate, overriding the container's (high-speed exports often claim 30 fps).
    backend
        ``"auto"`` (PyAV if installed, else OpenCV), ``"pyav"`` or ``"opencv"``.
    threads
        Decoding threads of the PyAV reader; with more than one, every reader also decodes
        :data:`~pipeline.frames.source.READ_AHEAD_FRAMES` frames ahead in a thread while the caller
        works (1: one core, where other processes use the others).
    allow_gaps
        A folder of images whose numbering skips frames is read with the numbers as the
        clock (the missing frames become gaps in the tracks), not refused.
    places
        Each decoded frame's place on the clock, ``None`` for a frame not to read, instead of
        the file's own clock (:attr:`~pipeline.frames.source.VideoSource.frame_numbers`): a clock
        mended for timing faults (:mod:`pipeline.timing`).
    """
    check_argument("open_video", "path", path, "path", optional=False)
    check_argument("open_video", "fps", fps, "number")
    check_argument("open_video", "threads", threads, "count", optional=False)
    if backend not in ("auto", "pyav", "opencv"):
        raise ValueError(f"open_video: backend must be 'auto', 'pyav' or 'opencv', got "
                         f"{backend!r}")
    path = Path(path)
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise VideoError(f"video {path}: the frame rate must be > 0, got {fps!r}")
    check_present(path)
    source = _reader(path, fps, backend, threads, allow_gaps)
    source.read_ahead = READ_AHEAD_FRAMES if threads > 1 else 0
    if places is not None:
        source.frame_numbers = list(places)
        source.repeated_frames = [i for i, p in enumerate(places) if p is None]
    return source


def _reader(path: Path, fps: float | None, backend: str, threads: int, allow_gaps: bool
            ) -> VideoSource:
    if path.is_dir():
        return ImageFolder(path, fps, allow_gaps=allow_gaps)
    check_regular(path)
    if path.stat().st_size == 0:
        raise VideoError(f"video {path}: the file is empty")
    if path.suffix.lower() in CAMERA_SUFFIXES:
        return (CineVideo if path.suffix.lower() in CINE_SUFFIXES else MrawVideo)(path, fps)
    if backend == "auto":
        backend = available_backends()[0]
    if backend == "pyav":
        return PyAVVideo(path, fps, threads)
    if backend == "opencv":
        return OpenCVVideo(path, fps)
    raise ValueError(f"unknown video backend {backend!r}")
