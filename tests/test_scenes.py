"""The scene matrix: 24 seeded trials with the variety real footage has, each rendered with
exact truth and analysed as ``analyse`` does, against the targets of the accuracy contract.

Targets on every scene: marker centres RMS ≤ 0.05 px on still frames and ≤ 0.15 px in motion
(the acceleration phase and 30 frames of flight), no identity swap; release and take-off
within 0.15 frame, the take-off knee angle within 0.6°, the CoM take-off velocity within
0.5 %, the efficiency within 0.005; over the matrix, the truth within ±2 reported sd in at
least 90 % of the scenes for each take-off value. A scene that falls short is listed below as
an expected failure with what it measures (strict: when it passes, the test says so).
"""

import math

import numpy as np
import pandas as pd
import pytest

from pipeline.render import Scene
from pipeline.scenes import KINDS, evaluate, scene_matrix

pytestmark = pytest.mark.slow      # every scene rendered and analysed end to end

SEED = 0
CASES = scene_matrix(24, seed=SEED)
BY_NAME = {c.name: c for c in CASES}

SHORT = {
    # the model fitted to 0.35 s of a slow extension without take-off (and to the hold's last
    # 40 frames) places the release +0.16 ± 0.34 frame late: the markers' smooth,
    # pose-dependent errors (0.01-0.03 px) in the middle of the stroke (docs/design.md)
    ("s16", "events"): "no take-off: release +0.16 frame",
}


def expect(name, what):
    reason = SHORT.get((name, what))
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(name, marks=marks, id=f"{name}-{BY_NAME[name].kind}")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("matrix")


@pytest.fixture(scope="module")
def measured(folder):
    """Each case rendered once and analysed once, on demand."""
    done = {}

    def get(name):
        if name not in done:
            done[name] = evaluate(BY_NAME[name], folder)
        return done[name]
    return get


def test_the_matrix_draws_the_scenes_real_footage_has(measured, folder):
    assert len(CASES) >= 24 and {c.kind for c in CASES} == set(KINDS)
    scenes = [c.scene for c in CASES]
    assert {s.backing_ratio > 1 for s in scenes} == {True, False}
    levels = [s.link_level for s in scenes if s.backing_ratio <= 1]
    assert min(levels) < -0.2 and max(levels) > 0.35 and any(abs(v) < 0.2 for v in levels)
    widths = [s.link_width_ratio for s in scenes]
    assert min(widths) < 0.4 and max(widths) > 0.6
    diameters = [s.marker_diameter_px for s in scenes]
    assert min(diameters) < 10 and max(diameters) > 24
    scales = [c.camera.scale_px_per_m for c in CASES]
    assert min(scales) < 450 and max(scales) > 1400
    # smear from none to more than a marker's diameter (the fastest marker of the trial)
    assert min(c.sensor.exposure_s for c in CASES) == 0.0
    longest = 0.0
    for c in CASES:
        if c.kind == "long smear":
            measured(c.name)                                   # rendered
            truth = pd.read_csv(folder / f"{c.name}.truth.csv")
            speed = max(np.nanmax(np.hypot(np.diff(truth[f"{j}_x_px"]),
                                           np.diff(truth[f"{j}_y_px"]))) for j in "BADF")
            longest = max(longest, speed * c.sensor.exposure_s * c.sensor.fps
                          / c.scene.marker_diameter_px)
    assert longest > 1.0
    assert {s.ground for s in scenes} == {"line", "plate"}
    assert any(s.textured_background for s in scenes) and max(s.uneven_lighting
                                                                for s in scenes) > 0.5
    flicker = [s for s in scenes if s.flicker_amplitude > 0]
    assert {s.flicker_hz for s in flicker} == {100.0, 120.0}
    assert max(s.flicker_amplitude for s in flicker) > 0.1
    assert {s.light_markers for s in scenes} == {True, False}
    assert {c.codec for c in CASES} == {"FFV1", "x264", "mp4v"}
    assert {c.spec.knee_stop for c in CASES} == {True, False}
    assert isinstance(scenes[0], Scene)


@pytest.mark.parametrize("name", [expect(c.name, "markers") for c in CASES])
def test_marker_centres_hold_on_every_scene(measured, name):
    e = measured(name)
    assert e.error is None, e.error
    assert e.still_rms_px <= 0.05
    assert e.moving_rms_px <= 0.15
    assert e.swapped == 0


@pytest.mark.parametrize("name", [expect(c.name, "events") for c in CASES])
def test_events_hold_on_every_scene(measured, name):
    e = measured(name)
    assert e.error is None, e.error
    assert abs(e.release_frames) <= 0.15
    if not e.case.takes_off:
        assert e.said_no_takeoff and e.takeoff is None
        return
    to = e.takeoff
    assert abs(to.frame) <= 0.15
    assert abs(to.angle_deg) <= 0.6
    assert abs(to.velocity_percent) <= 0.5
    assert abs(to.efficiency) <= 0.005


def test_uncertainties_are_honest(measured):
    """The truth within ±2 reported sd in at least 90 % of the scenes that take off, for each
    of take-off time, knee angle, CoM velocity and efficiency."""
    takeoffs = [measured(c.name).takeoff for c in CASES if c.takes_off]
    assert all(to is not None for to in takeoffs)
    for value, sd in (("frame", "frame_sd"), ("angle_deg", "angle_sd_deg"),
                      ("velocity_percent", "velocity_sd_percent"),
                      ("efficiency", "efficiency_sd")):
        inside = [abs(getattr(to, value)) <= 2 * getattr(to, sd) for to in takeoffs]
        assert sum(inside) >= math.ceil(0.9 * len(inside)), value
