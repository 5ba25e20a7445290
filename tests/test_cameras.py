"""High-speed camera files: Photron MRAW read against real headers, with frames the tests write
to the layout Photron's file format uses (the raw file is the frames one after the other, no
header: 8 bits as bytes, 16 bits as little-endian words, 12 bits packed as two pixels in three
bytes, first pixel's high 8 bits, its low 4 bits with the second pixel's high 4, the second's
low 8; the header, `.cih` text or `.cihx` XML after a binary preamble, gives the size, rate,
shutter, start frame and bits)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.errors import VideoError
from pipeline.frames.video import FrameRateWarning, open_video
from pipeline.synthetic.footage import CIHX, write_mraw

HEADERS = Path(__file__).parent / "data" / "photron"


@pytest.mark.parametrize("name, shape, bits, fps, shutter_s, start, depth", [
    ("ball_12bit.cihx", (15, 384, 384), 12, 30000.0, 20e-6, 52, 12),
    ("beam.cihx", (4, 80, 1024), 16, 50000.0, 5e-6, 0, 12),
    ("sample_60k_16bit.cih", (12, 368, 896), 16, 60000.0, 1.25e-6, 49300, 12),
])
def test_real_photron_headers_with_frames_of_their_layout(tmp_path, name, shape, bits, fps,
                                                          shutter_s, start, depth):
    """Every frame comes back exactly (12-bit packed decoded, words kept at their 12 bits),
    streamed; the header's rate, shutter, start frame and bits are the clip's."""
    header = tmp_path / name
    shutil.copy(HEADERS / name, header)
    frames = np.random.default_rng(1).integers(0, 2 ** depth, size=shape, dtype=np.uint16)
    write_mraw(frames, header.with_suffix(".mraw"), bits)
    for given in (header, header.with_suffix(".mraw")):
        with open_video(given) as v:
            got = [f.copy() for _, f in v.frames()]
            assert (v.width, v.height, v.claimed_frames) == (shape[2], shape[1], shape[0])
            assert v.fps == fps and v.exposure_s == pytest.approx(shutter_s, rel=1e-9)
            assert v.first_frame_number == start and v.bit_depth == depth
            meta = v.metadata()
        assert len(got) == shape[0] and all(np.array_equal(a, b) for a, b in zip(got, frames))
        assert meta["first_frame_number"] == start and meta["bit_depth"] == depth
    # a part of the clip decodes only that part
    with open_video(header) as v:
        assert [i for i, _ in v.frames(2, 4)] == [2, 3]


def test_broken_mraw_clips_are_named(tmp_path):
    header = tmp_path / "ball_12bit.cihx"
    shutil.copy(HEADERS / header.name, header)
    with pytest.raises(VideoError, match=r"ball_12bit.cihx: its frames, ball_12bit.mraw, are "
                                         r"not beside it"):
        open_video(header)
    frames = np.zeros((14, 384, 384), np.uint16)                 # one frame short
    write_mraw(frames, header.with_suffix(".mraw"), 12)
    with pytest.raises(VideoError, match=r"truncated: the header says 15 frames but the file "
                                         r"holds 14"):
        open_video(header)
    (tmp_path / "lone.mraw").write_bytes(b"\0" * 100)
    with pytest.raises(VideoError, match=r"lone.mraw: no .cihx or .cih header beside it"):
        open_video(tmp_path / "lone.mraw")
    colour = tmp_path / "colour.cih"
    colour.write_text((HEADERS / "sample_60k_16bit.cih").read_text().replace(
        "Color Type : Mono", "Color Type : Color"))
    write_mraw(np.zeros((12, 368, 896), np.uint16), colour.with_suffix(".mraw"), 16)
    with pytest.raises(VideoError, match=r"colour.cih: colour type 'color'; only monochrome"):
        open_video(colour)
    (tmp_path / "junk.cihx").write_bytes(b"\x00\x01 not xml")
    (tmp_path / "junk.mraw").write_bytes(b"\0" * 100)
    with pytest.raises(VideoError, match=r"junk.cihx: not a readable Photron header"):
        open_video(tmp_path / "junk.cihx")


@pytest.mark.slow
def test_a_rendered_trial_from_mraw_takes_its_clock_and_shutter_from_the_header(
        demonstrator, tmp_path, capsys):
    """A 12-bit trial written as packed MRAW with a .cihx: analysed without --fps or
    --exposure-ms, the header's record rate and shutter are used (no playback-rate warning),
    the take-off meets the accuracy targets against the truth; --fps against the header
    draws a warning."""
    import tifffile

    from pipeline.synthetic.clips import render_trial
    from pipeline.synthetic.raster import Sensor

    truth = render_trial(demonstrator, tmp_path / "tif", sensor=Sensor(bit_depth=12,
                                                                       exposure_s=0.5e-3),
                         seed=6)
    frames = np.stack([tifffile.imread(p) for p in sorted((tmp_path / "tif").glob("*.tif"))])
    n, h, w = frames.shape
    (tmp_path / "trial.cihx").write_bytes(b"\x00\x10binary preamble\x00" + CIHX.format(
        w=w, h=h, n=n, fps=1000, reciprocal=2000, ns=500000).encode())
    write_mraw(frames, tmp_path / "trial.mraw", 12)
    out = tmp_path / "out"
    assert main([str(tmp_path / "trial.cihx"), "--out", str(out)]) == 0
    assert "warning" not in capsys.readouterr().err
    s = json.loads((out / "trial" / "summary.json").read_text())
    assert s["video"]["fps"] == 1000 and s["video"]["header_exposure_s"] == 0.5e-3
    assert s["video"]["first_frame_number"] == -n and s["video"]["bit_depth"] == 12
    assert s["tracking"]["exposure_s"] == 0.5e-3
    to, tt = s["takeoff"], truth["takeoff"]
    assert abs(to["frame"] - tt["frame"]) <= 0.15
    assert abs(to["knee_angle_deg"] - tt["knee_angle_deg"]) <= 0.6
    assert abs(to["com_vertical_velocity_mps"] / tt["com_vertical_velocity_mps"] - 1) <= 0.005
    assert abs(s["efficiency"] - truth["efficiency"]) <= 0.005
    with open_video(tmp_path / "trial.mraw", fps=500) as v:
        with pytest.warns(FrameRateWarning, match=r"--fps 500 differs from the record rate in "
                                                  r"the camera's header \(1000 fps\)"):
            v.check_frame_rate()


def test_an_exposure_given_by_hand_overrides_the_header_with_a_warning(tmp_path):
    from pipeline.analysis import _exposure
    from pipeline.errors import MeasurementError, PipelineWarning

    header = tmp_path / "beam.cihx"
    shutil.copy(HEADERS / header.name, header)
    write_mraw(np.zeros((4, 80, 1024), np.uint16), header.with_suffix(".mraw"), 16)
    with open_video(header) as v:
        assert _exposure(v, None) == pytest.approx(5e-6)
        with pytest.warns(PipelineWarning, match=r"--exposure-ms 0.01 differs from the shutter "
                                                 r"in the camera's header \(0.005 ms\)"):
            assert _exposure(v, 1e-5) == 1e-5
    with open_video(header, fps=100_000) as v:     # 10 µs frames: a 5 µs shutter fits
        assert _exposure(v, None) == pytest.approx(5e-6)
    with open_video(header, fps=300_000) as v:
        with pytest.warns(FrameRateWarning):
            v.check_frame_rate()
        with pytest.raises(MeasurementError, match=r"shutter \(0.005 ms\) is longer than the "
                                                   r"frame interval at 300000 fps"):
            _exposure(v, None)


PHANTOM = Path(__file__).parent / "data" / "phantom" / "cine_781.cine"


def cine_images(data: bytes):
    """Where each image's pixels lie in a cine file, by the Vision Research layout:
    CINEFILEHEADER (ImageCount at byte 20, OffImageOffsets at 32), BITMAPINFOHEADER at 44
    (biWidth, biHeight at 48, 52; biBitCount at 58; biSizeImage at 64), the images' 64-bit
    offsets, and at each a 32-bit annotation size, the annotation, then the pixels, bottom
    row first."""
    import struct

    count, = struct.unpack_from("<I", data, 20)
    images_at, = struct.unpack_from("<I", data, 32)
    width, height = struct.unpack_from("<ii", data, 48)
    bits, = struct.unpack_from("<H", data, 58)
    size, = struct.unpack_from("<I", data, 64)
    offsets = struct.unpack_from(f"<{count}q", data, images_at)
    starts = [o + struct.unpack_from("<I", data, o)[0] for o in offsets]
    return starts, (height, width), bits, size


def test_a_real_phantom_cine_and_its_clock(tmp_path):
    """The real recording's header: 9000 fps as saved (every 10th of 90 000 recorded), the
    frames' exposure, 12 bits, the first frame's number; with its pixels replaced by known
    ones (rows written bottom first, as the format stores them) every frame comes back
    exactly, top row first."""
    with open_video(PHANTOM) as v:
        assert (v.width, v.height, v.claimed_frames) == (256, 256, 15)
        assert v.fps == 9000.0 and v.record_fps == 90000.0 and v.bit_depth == 12
        assert v.exposure_s == pytest.approx(9.70e-6, abs=0.01e-6)
        assert v.first_frame_number == -5417
        real = [f.copy() for _, f in v.frames()]
    assert len(real) == 15 and real[0].dtype == np.uint16 and 2000 < real[0].max() < 4096
    data = bytearray(PHANTOM.read_bytes())
    starts, shape, bits, size = cine_images(bytes(data))
    assert bits == 16 and size == 2 * shape[0] * shape[1]
    known = np.random.default_rng(3).integers(0, 4096, size=(len(starts),) + shape,
                                              dtype=np.uint16)
    for at, frame in zip(starts, known):
        data[at:at + size] = frame[::-1].astype("<u2").tobytes()
    copy = tmp_path / "known.cine"
    copy.write_bytes(bytes(data))
    with open_video(copy) as v:
        got = [f.copy() for _, f in v.frames()]
    assert all(np.array_equal(a, b) for a, b in zip(got, known))
    (tmp_path / "bad.cine").write_bytes(bytes(data[:300]))
    with pytest.raises(VideoError, match=r"bad.cine: not a readable Phantom cine file"):
        open_video(tmp_path / "bad.cine")


def test_a_batch_knows_an_mraw_clip_by_its_frames_too(tmp_path):
    """The batch's input key covers the raw frames, not only the header: new frames under an
    unchanged header are analysed again, not reused."""
    from pipeline.trial import video_hash

    header = tmp_path / "beam.cihx"
    shutil.copy(HEADERS / header.name, header)
    frames = np.zeros((4, 80, 1024), np.uint16)
    write_mraw(frames, header.with_suffix(".mraw"), 16)
    before = video_hash(header)
    assert video_hash(header.with_suffix(".mraw")) == before
    frames[2, 40, 500] = 7
    write_mraw(frames, header.with_suffix(".mraw"), 16)
    assert video_hash(header) != before
