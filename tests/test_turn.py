"""A robot turning about its B–F axis out of the camera's plane (:mod:`pipeline.turn`): the
turn told from the links' known length, on closed-form poses and on rendered trials drawn in
exact perspective, and the take-off measured square-on."""

import math

import numpy as np
import pytest

from pipeline.geometry import knee_angles, unturned
from pipeline.turn import measure_turn
from pipeline.synthetic.scenes import evaluate, scene_matrix

L = 0.15
FPS = 1000.0


def rhombus(theta, turn=0.0):
    """B, A, D, F of the rhombus opened to ``theta``, turned by ``turn`` about its upright
    B–F axis and seen from afar (across foreshortened by cos)."""
    half, wide = L * math.sin(theta / 2), L * math.cos(theta / 2) * math.cos(turn)
    return np.array([[0.0, 2 * half], [-wide, half], [wide, half], [0.0, 0.0]])


def opening(rate_radps, n=60, start=10, noise_m=0.0, seed=0):
    """A robot held at 25° for ``start`` frames, then opening towards 120° and turning at
    ``rate_radps`` from there on; each joint off by Gaussian noise of ``noise_m``."""
    rng = np.random.default_rng(seed)
    tau = np.clip(np.arange(n) - start, 0, None) / FPS
    theta = np.radians(25.0) + np.radians(95.0) * np.clip(tau / 0.05, 0, 1) ** 2
    world = np.stack([rhombus(th, rate_radps * t) for th, t in zip(theta, tau)])
    return world + rng.normal(0.0, noise_m, world.shape), theta, rate_radps * tau


@pytest.mark.parametrize("rate_degps", [50.0, 100.0, 200.0])
def test_a_steady_turn_is_told_from_the_links_length(rate_degps):
    """Exact poses: the turn at every frame within 0.05°, and a noise-free robot's knee
    angles restored exactly by putting the joints back square-on."""
    world, theta, turned = opening(math.radians(rate_degps))
    turn = measure_turn(world, L, 10.0, len(world), FPS)
    for k in (30, 45, 59):
        assert turn.angle(k).value == pytest.approx(math.degrees(turned[k]), abs=0.05)
    back = unturned(world, turn.cos(len(world)))
    np.testing.assert_allclose(knee_angles(back)[0], theta, atol=2e-3)
    assert turn.significant(59)


def test_noise_alone_is_no_turn_and_a_turn_stands_out_of_it():
    """Joints with 0.1 mm noise (0.05 px at 500 px/m): a robot that does not turn is not
    taken for one (in 50 seeds, at most 2 read significant: 3 sd), and its sd holds the
    truth; a turn of 100°/s stands out."""
    significant = 0
    for seed in range(50):
        world, _, _ = opening(0.0, noise_m=1e-4, seed=seed)
        turn = measure_turn(world, L, 10.0, len(world), FPS)
        significant += turn.significant(50)
    assert significant <= 2
    world, _, turned = opening(math.radians(100.0), noise_m=1e-4, seed=1)
    turn = measure_turn(world, L, 10.0, len(world), FPS)
    at = turn.angle(50)
    assert turn.significant(50)
    assert abs(at.value - math.degrees(turned[50])) <= 3 * at.sd


LOOKS = scene_matrix(2, seed=11)
TURNS = [(LOOKS[1], 100.0), (LOOKS[0], 200.0), (LOOKS[0], 0.0)]


@pytest.mark.slow
@pytest.mark.parametrize("case, rate", TURNS, ids=[f"{c.kind} {r:g} deg/s" for c, r in TURNS])
def test_a_robot_turning_out_of_the_plane_is_measured_square_on(tmp_path_factory, case, rate):
    """Rendered in exact perspective, turning 100 and 200°/s from the release (4.8° and 9.6°
    at the take-off): the turn at the take-off within 3 of its sds, the take-off within the
    scene matrix's targets and 3 reported sd; a robot that does not turn is left as seen."""
    import dataclasses
    import json

    import pandas as pd

    turning = dataclasses.replace(case, name=f"{case.name}_turn{rate:g}", yaw_rate_degps=rate)
    folder = tmp_path_factory.mktemp("turn")
    errors = evaluate(turning, folder)
    assert errors.shortfalls("markers") == [] and errors.shortfalls("events") == []
    to = errors.takeoff
    for error, sd in ((to.frame, to.frame_sd), (to.angle_deg, to.angle_sd_deg),
                      (to.velocity_percent, to.velocity_sd_percent),
                      (to.efficiency, to.efficiency_sd),
                      (to.launch_angle_deg, to.launch_angle_sd_deg)):
        assert abs(error) <= 3 * sd
    assert errors.warnings == ()
    truth = json.loads((folder / f"{turning.name}.truth.json").read_text())
    rows = pd.read_csv(folder / f"{turning.name}.truth.csv")
    true_turn = float(np.interp(truth["takeoff"]["frame"], rows["frame"], rows["yaw_deg"]))
    measured = errors.out_of_plane
    assert abs(measured["takeoff_deg"] - true_turn) <= 3 * measured["takeoff_sd_deg"]
    assert measured["corrected"] == (rate > 0)


@pytest.mark.slow
def test_a_turn_beyond_what_the_correction_holds_to_draws_a_warning(tmp_path_factory):
    """400°/s (19° at the take-off): a warning naming the turn and what it does to the knee
    angle seen; measured square-on, the take-off knee angle, CoM velocity and efficiency
    still within the scene matrix's targets."""
    import dataclasses

    from pipeline.synthetic.scenes import TARGETS

    case = dataclasses.replace(LOOKS[0], name="s00_turn400", yaw_rate_degps=400.0)
    errors = evaluate(case, tmp_path_factory.mktemp("turn"))
    turned = [w for w in errors.warnings if "out of the camera's plane" in w]
    assert len(turned) == 1 and "opens the knee angle seen by" in turned[0]
    assert errors.out_of_plane["takeoff_deg"] > 15.0 and errors.out_of_plane["corrected"]
    to = errors.takeoff
    assert abs(to.angle_deg) <= TARGETS["angle_deg"]
    assert abs(to.velocity_percent) <= TARGETS["velocity_percent"]
    assert abs(to.efficiency) <= TARGETS["efficiency"]
