"""The scene matrix: seeded trials, one of each kind, with the variety real footage has, each
rendered with exact truth and analysed as ``analyse`` does, against the targets of the
accuracy contract.

Targets on every scene (``pipeline.synthetic.scenes.TARGETS``): marker centres RMS ≤ 0.05 px on
still frames and ≤ 0.15 px in motion (the acceleration phase and 30 frames of flight), no identity
swap; release and take-off within 0.15 frame, the take-off knee angle within 0.6°, the CoM
take-off velocity within 0.5 %, the efficiency within 0.005; "no take-off" said where the
robot never leaves the ground; over the matrix, the truth within ±2 reported sd in at least
90 % of the scenes for each take-off value. A scene that falls short is listed below as
an expected failure with what it measures (strict: when it passes, the test says so).
"""

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from pipeline.synthetic.raster import Scene
from pipeline.synthetic.scenes import (KINDS, TARGETS, CaseErrors, TakeoffErrors, evaluate,
                                       scene_matrix)

SLOW = pytest.mark.slow      # every scene rendered and analysed end to end

SEED = 0
CASES = scene_matrix(seed=SEED)
BY_NAME = {c.name: c for c in CASES}

SHORT: dict[tuple[str, str], str] = {
    # (scene, "markers" or "events"): what it measures, where a scene falls short
    ("s17", "markers"): "12 px red stickers differing from links and wall in hue only, "
                        "MPEG-4 part 2 (4:2:0 chroma): centres 0.15 px RMS still, 0.21 px "
                        "moving, read through the chroma's half resolution and its codec "
                        "texture (the take-off is within every target)",
}


def expect(name, what):
    reason = SHORT.get((name, what))
    marks = [SLOW] + ([pytest.mark.xfail(strict=True, reason=reason)] if reason else [])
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


@SLOW
def test_the_matrix_draws_the_scenes_real_footage_has(measured, folder):
    assert len(CASES) >= 25 and {c.kind for c in CASES} == set(KINDS)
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
    assert measured(name).shortfalls("markers") == []


@pytest.mark.parametrize("name", [expect(c.name, "events") for c in CASES])
def test_events_hold_on_every_scene(measured, name):
    assert measured(name).shortfalls("events") == []


@SLOW
@pytest.mark.parametrize("seed, index, kind", [
    (4, 5, "long smear"), (4, 22, "occluder across a knee"), (1, 18, "quadrant markers"),
    (3, 18, "quadrant markers")])
def test_scenes_of_other_seeds_hold(tmp_path, seed, index, kind):
    """Scenes of other seeds' matrices: a long smear at 1000 fps whose knees meet at the
    legs' stop and turn back (a smear modelled along their motion before the gap put them
    off along it), a paddle over a knee drawing its centre more than half a radius off in one
    frame (no measurement of it), and 14 px quadrant markers whose saddles the links and the
    pixel grid pulled off on still frames: the marker targets hold."""
    case = scene_matrix(seed=seed)[index]
    assert case.kind == kind
    assert evaluate(case, tmp_path).shortfalls("markers") == []


@SLOW
def test_uncertainties_are_honest(measured):
    """The truth within ±2 reported sd in at least 90 % of the scenes that take off, for each
    of take-off time, knee angle, CoM velocity, efficiency and launch angle."""
    takeoffs = [measured(c.name).takeoff for c in CASES if c.takes_off]
    assert all(to is not None for to in takeoffs)
    inside = [to.within_two_sd() for to in takeoffs]
    for value in ("frame", "angle", "velocity", "efficiency", "launch"):
        assert sum(i[value] for i in inside) >= math.ceil(0.9 * len(inside)), value


def test_shortfalls_name_every_target_missed_and_only_those():
    """Each target checked on its own side of the limit: just inside passes, just outside
    (or NaN, or a refusal) is named."""
    jumping = next(c for c in CASES if c.takes_off)
    grounded = next(c for c in CASES if not c.takes_off)
    inside = {k: 0.99 * v for k, v in TARGETS.items()}

    def errors(case, over=(), nan=(), takeoff=True, said=False, error=None):
        v = {k: (1.01 * TARGETS[k] if k in over else math.nan if k in nan else inside[k])
             for k in TARGETS}
        to = TakeoffErrors(v["takeoff_frames"], 0.1, -v["angle_deg"], 0.3,
                           v["velocity_percent"], 0.3, -v["efficiency"], 0.003,
                           v["launch_angle_deg"], 0.3)
        return CaseErrors(case, v["still_px"], v["moving_px"], 1.0, 0, -v["release_frames"],
                          0.1, to if takeoff else None, said, error)

    assert errors(jumping).takeoff.within_two_sd() == dict.fromkeys(
        ("frame", "angle", "velocity", "efficiency", "launch"), True)
    wide = dataclasses.replace(errors(jumping).takeoff, angle_deg=0.61, velocity_percent=math.nan)
    assert wide.within_two_sd() == {"frame": True, "angle": False, "velocity": False,
                                    "efficiency": True, "launch": True}
    assert errors(jumping).shortfalls("markers") == []
    assert errors(jumping).shortfalls("events") == []
    for key in TARGETS:
        part = "markers" if key.endswith("_px") else "events"
        for case in (errors(jumping, over=[key]), errors(jumping, nan=[key])):
            missed = case.shortfalls(part)
            assert len(missed) == 1 and f"(target {TARGETS[key]:g})" in missed[0], (key, missed)
            other = "events" if part == "markers" else "markers"
            assert case.shortfalls(other) == []
    assert dataclasses.replace(errors(jumping), swapped=3).shortfalls("markers") == [
        "3 frames swapped"]
    assert errors(jumping, takeoff=False).shortfalls("events") == ["no take-off measured"]
    assert errors(grounded, takeoff=False, said=True).shortfalls("events") == []
    # a robot that never leaves the ground: its release counts, the take-off values do not
    assert errors(grounded, takeoff=False, said=True, over=["angle_deg"]).shortfalls(
        "events") == []
    assert errors(grounded, takeoff=False, said=True,
                  over=["release_frames"]).shortfalls("events") != []
    assert errors(grounded, takeoff=False).shortfalls("events") == ["no take-off not said"]
    assert errors(jumping, error="video x: no robot").shortfalls("markers") == [
        "refused: video x: no robot"]
    with pytest.raises(ValueError):
        errors(jumping).shortfalls("everything")
