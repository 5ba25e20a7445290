import json
import shutil
import threading
import warnings

import cv2
import numpy as np
import pytest

from pipeline.errors import VideoError
from pipeline.frames.source import READ_AHEAD_FRAMES, read_ahead
from pipeline.frames.video import FrameRateWarning, ImageFolder, available_backends, open_video

BACKENDS = available_backends()


@pytest.fixture(scope="module")
def frames_dir(tmp_path_factory, samples):
    """The first 20 frames of the demonstrator clip as a folder of numbered PNGs."""
    d = tmp_path_factory.mktemp("frames")
    with open_video(samples / "demonstrator.mp4", backend="opencv") as v:
        for i, f in v.frames(0, 20):
            cv2.imwrite(str(d / f"img{i}.png"), f)  # unpadded numbers: order by value
    return d


def test_pyav_is_available_to_the_tests():
    assert BACKENDS[0] == "pyav"


def truth(samples, name):
    return json.loads((samples / f"{name}.truth.json").read_text())


@pytest.mark.parametrize("backend", BACKENDS)
def test_reader_contract(samples, backend):
    t = truth(samples, "demonstrator")
    n, w, h = t["frames"], t["width"], t["height"]
    with open_video(samples / "demonstrator.mp4", backend=backend) as v:
        assert (v.width, v.height) == (w, h)
        assert v.container_fps == pytest.approx(1000.0)
        assert v.claimed_frames == n
        frames = [(i, f.copy()) for i, f in v.frames()]
        assert v.decoded_frames == n and len(frames) == n
        assert [i for i, _ in frames] == list(range(n))
        assert all(f.dtype == np.uint8 and f.shape == (h, w) for _, f in frames)
        part = [(i, f.copy()) for i, f in v.frames(10, 13)]
        assert [i for i, _ in part] == [10, 11, 12]
        assert np.array_equal(part[0][1], frames[10][1])
        md = v.metadata()
        assert md["frames"] == n and md["fps"] == 1000.0


def test_every_reader_gives_the_same_frames(samples, frames_dir):
    ref = None
    for backend in BACKENDS:
        with open_video(samples / "demonstrator.mp4", backend=backend) as v:
            got = [f.copy() for _, f in v.frames(0, 20)]
        if ref is None:
            ref = got
        assert all(np.array_equal(a, b) for a, b in zip(ref, got)), backend
    folder = open_video(frames_dir)
    assert isinstance(folder, ImageFolder) and folder.claimed_frames == 20
    got = [f.copy() for _, f in folder.frames()]
    assert all(np.array_equal(a, b) for a, b in zip(ref, got))


def test_frames_read_ahead_are_the_frames_read_one_by_one(samples):
    """A reader opened with threads decodes ahead in a thread: the same frames, in order,
    with the truncation check and the early stop of a range intact."""
    with open_video(samples / "demonstrator.mp4", threads=1) as v:
        assert v.read_ahead == 0
        ref = [(i, f.copy()) for i, f in v.frames()]
    with open_video(samples / "demonstrator.mp4") as v:
        assert v.read_ahead == READ_AHEAD_FRAMES > 0
        got = [(i, f.copy()) for i, f in v.frames()]
        assert v.decoded_frames == len(ref)
        part = [i for i, _ in v.frames(5, 8)]
    assert [i for i, _ in got] == [i for i, _ in ref] and part == [5, 6, 7]
    assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(ref, got))
    assert not [t for t in threading.enumerate() if t.name == "read-ahead"]


class _Counted:
    """A generator of frames 0, 1, 2, ... that fails after ``fail_after`` items, recording
    what was produced and whether it was closed."""

    def __init__(self, n: int, fail_after: int | None = None) -> None:
        self.n, self.fail_after, self.made, self.closed = n, fail_after, 0, False

    def __iter__(self):
        try:
            for i in range(self.n):
                if self.fail_after is not None and i == self.fail_after:
                    raise VideoError("video x.mp4: corrupt")
                self.made += 1
                yield i
        finally:
            self.closed = True


def test_read_ahead_hands_on_errors_and_stops_when_the_caller_does():
    items = _Counted(10, fail_after=6)
    got = []
    with pytest.raises(VideoError, match="corrupt"):
        for i in read_ahead(iter(items), 2):
            got.append(i)
    assert got == list(range(6)) and items.closed
    # a caller that stops early: the thread stops within the queue's depth and closes the
    # generator; nothing is left running
    items = _Counted(10_000)
    frames = read_ahead(iter(items), 3)
    assert [next(frames) for _ in range(5)] == list(range(5))
    frames.close()
    assert items.closed and items.made <= 5 + 3 + 1
    # an exception in the caller's loop (an interrupt) does the same
    items = _Counted(10_000)
    with pytest.raises(KeyboardInterrupt):
        for i in read_ahead(iter(items), 3):
            if i == 3:
                raise KeyboardInterrupt
    assert items.closed and items.made <= 4 + 3 + 1
    assert not [t for t in threading.enumerate() if t.name == "read-ahead"]


def test_frame_rate_override_and_playback_rate_warning(samples):
    v = open_video(samples / "payload.mp4")
    assert v.fps == pytest.approx(30.0)
    with pytest.warns(FrameRateWarning, match=r"payload.mp4.*30 fps.*--fps"):
        v.check_frame_rate()
    v = open_video(samples / "payload.mp4", fps=1000.0)
    assert v.fps == 1000.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v.check_frame_rate()
    with pytest.raises(VideoError, match="frame rate must be > 0"):
        open_video(samples / "payload.mp4", fps=0.0)


def make_bad(tmp_path, samples, kind):
    good = (samples / "demonstrator.mp4").read_bytes()
    path = tmp_path / f"{kind}.mp4"
    if kind == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif kind == "corrupt":
        data = bytearray(good)
        rng = np.random.default_rng(1)
        idx = np.arange(100_000, 300_000, 997)
        data_arr = np.frombuffer(bytes(data), np.uint8).copy()
        data_arr[idx] = rng.integers(0, 256, size=idx.size)
        path.write_bytes(data_arr.tobytes())
    elif kind == "not-a-video":
        path.write_text("frame,x,y\n1,2,3\n")
    elif kind == "empty":
        path.write_bytes(b"")
    return path


@pytest.mark.parametrize("backend, kind, message", [
    (b, k, m) for b in BACKENDS
    for k, m in (("truncated", "cannot be opened"), ("corrupt", "corrupt"),
                 ("not-a-video", "cannot be opened"), ("empty", "the file is empty"))
    # the decoder conceals damaged data; only PyAV's reader sees its error reports
    if not (b == "opencv" and k == "corrupt")])
def test_bad_files_raise_video_errors_naming_the_file(tmp_path, samples, backend, kind, message):
    path = make_bad(tmp_path, samples, kind)
    with pytest.raises(VideoError, match=message) as err:
        with open_video(path, backend=backend) as v:
            for _ in v.frames():
                pass
    assert str(path) in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("backend", BACKENDS)
def test_truncated_avi_is_detected_by_its_frame_count(tmp_path, backend):
    from pipeline.robot import load_robot
    from pipeline.synthetic.clips import render_trial

    render_trial(load_robot(), tmp_path / "c.avi", n_frames=40, seed=0)
    data = (tmp_path / "c.avi").read_bytes()
    (tmp_path / "cut.avi").write_bytes(data[: len(data) // 2])
    # the half-written last frame shows as damage (PyAV) or as missing frames (OpenCV)
    with pytest.raises(VideoError, match=r"cut.avi: (corrupt: the decoder reports damaged|"
                                         r"truncated or corrupt: the container claims 40 "
                                         r"frames but only \d+ could be decoded)"):
        open_video(tmp_path / "cut.avi", backend=backend).count_frames()


def test_missing_paths_and_empty_folders(tmp_path):
    with pytest.raises(VideoError, match="file not found"):
        open_video(tmp_path / "nope.mp4")
    (tmp_path / "d").mkdir()
    with pytest.raises(VideoError, match="no numbered images"):
        open_video(tmp_path / "d")
    shutil.copy(__file__, tmp_path / "d" / "x1.png")
    with pytest.raises(VideoError, match="not a readable image"):
        open_video(tmp_path / "d")


@pytest.mark.parametrize("change, message", [
    ("drop", r"frame 7 missing \(between img6.png and img8.png\)"),
    ("drop three", r"frames 7-9 missing \(between img6.png and img10.png\)"),
    ("double", r"img05.png and img5.png both give frame number 5"),
])
def test_image_sequences_must_number_every_frame_once(frames_dir, tmp_path, change, message):
    """A frame missing from a numbered sequence would put every later frame a frame early on
    the clock; two files with one number leave the order to chance: both are errors naming
    the first such frame."""
    folder = tmp_path / "seq"
    shutil.copytree(frames_dir, folder)
    if change == "drop":
        (folder / "img7.png").unlink()
    elif change == "drop three":
        for k in (7, 8, 9):
            (folder / f"img{k}.png").unlink()
    else:
        shutil.copy(folder / "img5.png", folder / "img05.png")
    with pytest.raises(VideoError, match=message):
        open_video(folder)
    if change != "double":       # with --allow-gaps the numbers are the clock
        with open_video(folder, fps=1000, allow_gaps=True) as v:
            got = dict(v.frames())
            missing = v.metadata()["missing_frames"]
        whole = dict(open_video(frames_dir).frames())
        assert missing == ([7] if change == "drop" else [7, 8, 9])
        assert sorted(got) == [i for i in range(20) if i not in missing]
        assert all(np.array_equal(got[i], whole[i]) for i in got)
        assert dict(open_video(folder, allow_gaps=True).frames(8, 12)).keys() == \
            ({8, 9, 10, 11} - set(missing))
    else:
        with pytest.raises(VideoError, match=message):
            open_video(folder, allow_gaps=True)


def test_image_sequences_may_start_at_any_number(frames_dir, tmp_path):
    """A capture's frame numbers rarely start at 0: the first file is frame 0 of the clip."""
    folder = tmp_path / "seq"
    folder.mkdir()
    for k in range(5, 20):
        shutil.copy(frames_dir / f"img{k}.png", folder / f"shot_{k + 1000:05d}.png")
    (folder / "shot_01010.png").unlink()
    with open_video(folder, fps=1000, allow_gaps=True) as v:
        assert sorted(dict(v.frames())) == [i for i in range(15) if i != 5]


@pytest.fixture(scope="module")
def deep_clip(tmp_path_factory, demonstrator):
    """Eight 12-bit frames of a trial as 16-bit TIFFs and as FFV1 (gray12le) in .mkv."""
    from pipeline.synthetic.clips import render_trial
    from pipeline.synthetic.raster import Sensor

    d = tmp_path_factory.mktemp("deep")
    for target in ("tif", "clip.mkv"):
        render_trial(demonstrator, d / target, sensor=Sensor(bit_depth=12), n_frames=8,
                     seed=2)
    return d


def test_deep_frames_keep_their_bits(deep_clip):
    """12-bit frames come back exactly, as uint16 with 12 significant bits, from TIFFs
    (tifffile) and from FFV1 (PyAV); OpenCV, which would cut them to 8 bits, refuses."""
    import tifffile

    written = [tifffile.imread(p) for p in sorted((deep_clip / "tif").glob("*.tif"))]
    assert len(written) == 8 and written[0].dtype == np.uint16
    assert 2 ** 11 <= max(int(w.max()) for w in written) < 2 ** 12
    for path in (deep_clip / "tif", deep_clip / "clip.mkv"):
        with open_video(path, fps=1000, backend="pyav") as v:
            got = [f.copy() for _, f in v.frames()]
            assert v.bit_depth == 12 and v.metadata()["bit_depth"] == 12
        assert len(got) == 8 and all(np.array_equal(a, b) for a, b in zip(got, written))
    with pytest.raises(VideoError, match=r"clip.mkv: 12-bit frames \(gray12le\), which the "
                                         r"OpenCV reader would cut to 8 bits: use --backend "
                                         r"pyav"):
        open_video(deep_clip / "clip.mkv", backend="opencv")


def test_deep_images_from_other_software(deep_clip, tmp_path):
    """TIFFs that do not say their significant bits (12-bit samples in the low bits of 16-bit
    words), colour TIFFs and 16-bit PNGs: the grey levels at full depth, the bits from the
    data; samples that are not unsigned integers are refused by name."""
    import tifffile

    first = tifffile.imread(deep_clip / "tif" / "frame_000000.tif")
    (tmp_path / "plain").mkdir()
    tifffile.imwrite(tmp_path / "plain" / "f_1.tif", first)           # no MaxSampleValue
    tifffile.imwrite(tmp_path / "plain" / "f_2.tif", first)
    with open_video(tmp_path / "plain", fps=1000) as v:
        assert v.bit_depth == 12 and np.array_equal(next(v.frames())[1], first)
    (tmp_path / "rgb").mkdir()
    rgb = np.stack([first, first, first], axis=-1)
    tifffile.imwrite(tmp_path / "rgb" / "f_1.tif", rgb, photometric="rgb")
    cv2.imwrite(str(tmp_path / "rgb" / "f_2.png"), rgb)              # 16-bit PNG (BGR)
    with open_video(tmp_path / "rgb", fps=1000) as v:
        frames = [f for _, f in v.frames()]
    assert all(f.dtype == np.uint16 and np.abs(f.astype(int) - first).max() <= 1
               for f in frames)
    (tmp_path / "float").mkdir()
    tifffile.imwrite(tmp_path / "float" / "f_1.tif", first.astype(np.float32))
    with pytest.raises(VideoError, match=r"f_1.tif: float32 samples; 8- or 16-bit unsigned"):
        open_video(tmp_path / "float")


def _formats(codec):
    import av

    return sorted(f.name for f in av.codec.Codec(codec, "w").video_formats or ())


PIXEL_FORMAT_CLIPS = ([("ffv1", ".mkv", f) for f in _formats("ffv1")]
                      + [("rawvideo", ".avi", f) for f in ("bgr24", "rgb24", "yuyv422",
                                                           "uyvy422", "nv12", "nv21",
                                                           "rgb565le")])


@pytest.mark.parametrize("codec, suffix, pix_fmt", PIXEL_FORMAT_CLIPS,
                         ids=[f"{c}-{p}" for c, _, p in PIXEL_FORMAT_CLIPS])
def test_both_readers_give_one_grey_level_per_pixel_format(tmp_path, codec, suffix, pix_fmt):
    """Every pixel format FFmpeg's lossless FFV1 (and raw AVI, for packed formats) can hold:
    the two readers give the same frames, the luma plane as it was encoded where the format
    has one; deeper than 8 bits the PyAV reader gives all the bits and OpenCV refuses."""
    import av

    from pipeline.frames.video import DEEP_FORMAT, LUMA_FORMATS

    rng = np.random.default_rng(0)
    rgb = cv2.GaussianBlur(rng.integers(20, 235, size=(48, 64, 3)).astype(np.uint8), (0, 0), 2)
    path = tmp_path / f"clip{suffix}"
    planes = []
    try:
        with av.open(str(path), "w") as out:
            stream = out.add_stream(codec, rate=1000)
            stream.width, stream.height, stream.pix_fmt = 64, 48, pix_fmt
            for k in range(3):
                frame = av.VideoFrame.from_ndarray(np.roll(rgb, 5 * k, 1), format="rgb24")
                frame = frame.reformat(format=pix_fmt)
                luma = frame.planes[0]
                planes.append(np.frombuffer(luma, np.uint8).reshape(48, luma.line_size)[:, :64]
                              if pix_fmt in LUMA_FORMATS else None)
                for packet in stream.encode(frame):
                    out.mux(packet)
            for packet in stream.encode():
                out.mux(packet)
    except (av.error.FFmpegError, ValueError):
        pytest.skip(f"FFmpeg here cannot write {pix_fmt} with {codec}")
    with open_video(path, fps=1000, backend="pyav") as v:
        pyav = [f.copy() for _, f in v.frames()]
        deep = DEEP_FORMAT.fullmatch(pix_fmt)
        assert v.bit_depth == (int(deep.group(1)) if deep else 8)
    assert len(pyav) == 3 and all(f.shape == (48, 64) for f in pyav)
    if deep:
        assert pyav[0].dtype == np.uint16 and int(pyav[0].max()) < 2 ** int(deep.group(1))
        with pytest.raises(VideoError, match=r"would cut to 8 bits: use --backend pyav"):
            open_video(path, fps=1000, backend="opencv")
        return
    with open_video(path, fps=1000, backend="opencv") as v:
        opencv = [f.copy() for _, f in v.frames()]
    assert all(np.array_equal(a, b) for a, b in zip(pyav, opencv))
    for got, plane in zip(pyav, planes):
        if plane is not None:
            assert np.array_equal(got, plane)          # the luma plane, as encoded
