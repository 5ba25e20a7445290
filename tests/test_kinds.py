"""Robot kinds beyond the rhombus: the prismatic hopper's and the baton's specs, their models
against the paper's closed forms and a numerical integration of the energy, and their analysis
from rendered footage (the matrix of filmed hops: the rhombus's targets, each within 3
reported sds)."""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from pipeline import G_MPS2
from pipeline.cli import main
from pipeline.errors import SpecError
from pipeline.model import baton as paper_baton
from pipeline.model.baton import BatonRobot
from pipeline.model.prismatic import Hopper, takeoff_closed_form
from pipeline.robot import BatonSpec, PrismaticSpec, RobotSpec, load_robot
from pipeline.synthetic.hopper import HOPPER_KINDS, hopper_matrix, render_hopper
from pipeline.synthetic.raster import Sensor, default_camera

from test_analyse import assert_valid_summary

HOPPER = """name = "test hopper"
kind = "prismatic"
natural_length_m = 0.2
[spring]
stiffness_N_per_m = 600.0
charged_length_m = 0.1
[masses_kg]
body = 0.2
foot = 0.05
"""

BATON = """name = "test baton"
kind = "baton"
rod_length_m = 0.15
[spring]
stiffness_Nm_per_rad = 1.2
natural_angle_deg = 95.0
charged_angle_deg = 8.0
[masses_kg]
body = 0.2
foot = 0.03
"""

TARGETS = {"frame": 0.15, "velocity_pct": 0.5, "efficiency": 0.005, "launch_deg": 0.5}
"""The scene matrix's targets (the rhombus's), and the launch angle's of a leaning hop."""


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# -- the spec -------------------------------------------------------------------------------
def test_a_prismatic_spec_loads_and_reads_back_as_itself(tmp_path):
    spec = load_robot(write(tmp_path / "h.toml", HOPPER))
    assert isinstance(spec, PrismaticSpec) and spec.kind == "prismatic"
    assert spec.joints == ("B", "F") and spec.stroke.column == "spring_length_m"
    assert spec.total_mass_kg == pytest.approx(0.25) and spec.damping_Ns_per_m == 0.0
    again = load_robot(write(tmp_path / "again.toml", spec.to_toml()))
    assert again.replace(source=spec.source) == spec
    # the demonstrator is a rhombus, with or without the key
    assert load_robot().kind == "rhomboid" and isinstance(load_robot(), RobotSpec)
    baton = load_robot(write(tmp_path / "b.toml", BATON))
    assert isinstance(baton, BatonSpec) and baton.stroke.column == "rod_angle_rad"
    assert baton.charged_angle_rad == pytest.approx(math.radians(8.0))
    assert load_robot(write(tmp_path / "b2.toml", baton.to_toml())).replace(
        source=baton.source) == baton


@pytest.mark.parametrize("change, key", [
    (("natural_length_m = 0.2\n", ""), "natural_length_m is missing"),
    (('kind = "prismatic"', 'kind = "pogo"'), "kind must be one of"),
    (("charged_length_m = 0.1", "charged_length_m = 0.3"), "spring.charged_length_m must be "
                                                           "below the natural length"),
    (("stiffness_N_per_m = 600.0", "stiffness_N_per_m = -1.0"), "spring.stiffness_N_per_m "
                                                                "must be > 0"),
    (("foot = 0.05", "foot = 0.05\nknees = 0.1"), "masses_kg.knees is not a known key"),
    (("body = 0.2", 'body = "heavy"'), "masses_kg.body must be a number"),
])
def test_a_bad_prismatic_spec_names_the_file_and_the_key(tmp_path, change, key):
    path = write(tmp_path / "bad.toml", HOPPER.replace(*change))
    with pytest.raises(SpecError) as err:
        load_robot(path)
    assert str(path) in str(err.value) and key in str(err.value)


@pytest.mark.parametrize("change, key", [
    (("rod_length_m = 0.15\n", ""), "rod_length_m is missing"),
    (("natural_angle_deg = 95.0", "natural_angle_deg = 200.0"), "spring.natural_angle_deg "
                                                               "must be in (0, 180]"),
    (("charged_angle_deg = 8.0", "charged_angle_deg = 120.0"), "spring.charged_angle_deg must "
                                                               "be below the natural angle"),
    (("stiffness_Nm_per_rad = 1.2", "stiffness_N_per_m = 1.2"), "spring.stiffness_N_per_m is "
                                                                "not a known key"),
])
def test_a_bad_baton_spec_names_the_file_and_the_key(tmp_path, change, key):
    path = write(tmp_path / "bad.toml", BATON.replace(*change))
    with pytest.raises(SpecError) as err:
        load_robot(path)
    assert str(path) in str(err.value) and key in str(err.value)


# -- the model ------------------------------------------------------------------------------
@pytest.mark.parametrize("k, body, foot, d, charged", [
    (600.0, 0.2, 0.05, 0.2, 0.1), (1500.0, 0.1, 0.1, 0.15, 0.06), (300.0, 0.3, 0.01, 0.25, 0.15),
])
def test_the_hopper_meets_the_papers_closed_forms(k, body, foot, d, charged):
    """Undamped and charged to s_c, the hopper's stance (integrated) is the paper's prismatic
    model of natural length d − s_c: take-off time, spring length d + m_F g/k, CoM velocity and
    efficiency from the closed forms; its energy parts add up to the stored energy."""
    h = Hopper(body, foot, k, d)
    to = h.stance(charged).takeoff
    closed = takeoff_closed_form(h.undamped_equivalent(charged))
    assert to.time_s == pytest.approx(closed.time_s, rel=1e-7)
    assert to.stroke == pytest.approx(d + foot * G_MPS2 / k, abs=1e-9)
    assert to.com_vy_mps == pytest.approx(closed.com_vy_mps, rel=1e-7)
    assert to.efficiency == pytest.approx(closed.efficiency, rel=1e-7)
    assert to.classification == closed.classification == "delayed"
    assert sum(to.energy_fractions.values()) == pytest.approx(1.0, abs=1e-7)


@pytest.mark.parametrize("ratio, natural_deg", [(2.0, 100.0), (5.0, 90.0), (3.0, 120.0)])
def test_the_baton_meets_the_papers_closed_forms(ratio, natural_deg):
    """Without a foot's mass, charged flat and undamped, the baton's stance (integrated) is
    the paper's baton: the take-off angle (the first root of F_R), its time (the energy
    integral's quadrature), the CoM velocity and efficiency; premature, as stiff batons are."""
    m, d = 0.2, 0.15
    b = BatonRobot(m, 0.0, ratio * m * G_MPS2 * d, math.radians(natural_deg), d)
    to = b.stance(0.0).takeoff
    closed = paper_baton.takeoff_closed_form(b.as_paper_baton())
    assert to.time_s == pytest.approx(closed.time_s, rel=1e-7)
    assert to.stroke == pytest.approx(closed.angle_rad, abs=1e-8)
    assert to.com_vy_mps == pytest.approx(closed.com_vy_mps, rel=1e-7)
    assert to.efficiency == pytest.approx(closed.efficiency, rel=1e-7)
    assert to.classification == closed.classification == "premature"
    assert sum(to.energy_fractions.values()) == pytest.approx(1.0, abs=1e-7)


def test_damping_dissipates_what_its_integral_says():
    """With damping the parts still add up: the dissipated part is ∫ c ṡ² dt over the stance
    (quadrature of the integrated motion), and the efficiency falls."""
    h = Hopper(0.2, 0.05, 600.0, 0.2, damping_Ns_per_m=0.8)
    stance = h.stance(0.1)
    to = stance.takeoff
    lost, _ = quad(lambda t: 0.8 * float(stance.solution(t)[1]) ** 2, 0.0, to.time_s,
                   limit=200, epsabs=1e-12)
    assert to.energy_fractions["dissipated"] == pytest.approx(lost / h.stored_energy_J(0.1),
                                                              rel=1e-5)
    assert to.efficiency < Hopper(0.2, 0.05, 600.0, 0.2).stance(0.1).takeoff.efficiency


def test_a_hopper_too_weak_to_lift_is_a_result():
    """A spring whose charged push is below the body's weight holds it; one that lifts the
    body but whose pull at the top cannot lift the foot turns back: neither leaves the
    ground, each says why."""
    stance = Hopper(0.2, 0.05, 20.0, 0.2).stance(0.15, t_max_s=0.5)
    assert stance.takeoff is None and "below the body's weight" in stance.reason
    stance = Hopper(0.2, 0.05, 40.0, 0.2).stance(0.1, t_max_s=0.5)
    assert stance.takeoff is None and "falls back" in stance.reason


# -- the analysis of a rendered hop ---------------------------------------------------------
@pytest.fixture(scope="module")
def hop(tmp_path_factory):
    """A plain hop rendered at 1000 fps (H.264), analysed through the command line."""
    folder = tmp_path_factory.mktemp("hop")
    spec = load_robot(write(folder / "hopper.toml", HOPPER))
    truth = render_hopper(spec, folder / "hop.mp4", camera=default_camera(
        480, 480, scale_px_per_m=700.0), sensor=Sensor(exposure_s=0.3e-3), flight_frames=30,
        seed=3, preset="veryfast")
    code = main([str(folder / "hop.mp4"), "--robot", str(folder / "hopper.toml"), "--out",
                 str(folder / "out")])
    summary = json.loads((folder / "out" / "hop" / "summary.json").read_text())
    return folder, code, summary, truth


def test_a_hop_is_measured_within_the_matrix_targets(hop):
    _, code, s, truth = hop
    assert code == 0
    to, tt = s["takeoff"], truth["takeoff"]
    assert abs(to["frame"] - tt["frame"]) <= min(TARGETS["frame"], 3 * to["time_sd_s"] * 1e3
                                                 + 1e-3)
    v_err = to["com_vertical_velocity_mps"] - tt["com_vertical_velocity_mps"]
    assert abs(v_err) <= min(TARGETS["velocity_pct"] / 100 * tt["com_vertical_velocity_mps"],
                             3 * to["com_vertical_velocity_sd_mps"])
    assert abs(s["efficiency"] - truth["efficiency"]) <= min(TARGETS["efficiency"],
                                                             3 * s["efficiency_sd"])
    assert abs(to["spring_length_m"] - tt["spring_length_m"]) <= 3 * to["spring_length_sd_m"]
    assert to["classification"] == tt["classification"] == "delayed"
    assert s["calibration"]["scale_source"] == "charged length"
    assert abs(s["fit"]["parameters"]["stiffness_N_per_m"] - 600.0) <= \
        3 * s["fit"]["parameters"]["stiffness_sd_N_per_m"] + 1.0


def test_a_hops_loss_budget_adds_up_and_finds_no_loss_where_there_is_none(hop):
    """The budget of a hop true to its spec: its parts add up to measured − nominal, and
    the spring's, the damping's and the charge's parts are each within 3 of their sds of 0
    (the clip's robot is the spec's, charged as the spec says)."""
    _, _, s, _ = hop
    budget = s["loss_budget"]
    assert set(budget) == {"efficiency", "com_vertical_velocity_mps", "takeoff_spring_length_m",
                           "nominal_charge_given"} and budget["nominal_charge_given"]
    for key in ("efficiency", "com_vertical_velocity_mps", "takeoff_spring_length_m"):
        line = budget[key]
        parts = ("spring", "damping", "charge", "residual")
        assert sum(line[p] for p in parts) == pytest.approx(line["measured"] - line["nominal"],
                                                            abs=1e-9)
        for p in parts:
            assert abs(line[p]) <= 3 * line[f"{p}_sd"] + 1e-9, (key, p, line)


def test_a_hop_summary_has_the_kinds_keys_and_holds_to_the_schema(hop):
    import jsonschema

    _, _, s, _ = hop
    to = s["takeoff"]
    for key in ("com_vertical_velocity_mps", "classification", "spring_length_m",
                "spring_length_sd_m", "com_horizontal_velocity_mps",
                "com_horizontal_velocity_sd_mps", "com_speed_mps", "com_speed_sd_mps",
                "launch_angle_deg", "launch_angle_sd_deg"):
        assert key in to
    assert "knee_angle_deg" not in to and "charged_knee_angle_deg" not in s
    assert s["robot"]["kind"] == "prismatic" and "efficiency" in s
    assert_valid_summary(s)
    broken = {**s, "takeoff": {k: v for k, v in to.items() if k != "spring_length_m"}}
    with pytest.raises(jsonschema.ValidationError):
        assert_valid_summary(broken)


def test_a_hop_without_a_scale_is_a_clear_error(hop, tmp_path, capsys):
    """Without a camera file or the charged length the B-F distance, which changes, sets no
    scale: an error naming both ways, exit 1, no results."""
    folder, *_ = hop
    spec = write(tmp_path / "free.toml", HOPPER.replace("charged_length_m = 0.1\n", ""))
    code = main([str(folder / "hop.mp4"), "--robot", str(spec), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1
    assert "scale_m_per_px" in err and "charged_length_m" in err and str(spec) in err
    assert not list(tmp_path.glob("o/*/summary.json"))


def test_a_hop_from_points_and_the_points_a_kind_needs(hop, tmp_path, capsys):
    """--points gives B and F by hand (the same take-off as the search's); the rhombus's four
    names for a hopper are an error naming the markers it has."""
    folder, _, s, _ = hop
    tracks = (folder / "out" / "hop" / "tracks.csv").read_text().splitlines()
    first = {row.split(",")[2]: row.split(",")[3:5] for row in tracks[1:3]}
    points = " ".join(f"{k}={float(x):.1f},{float(y):.1f}" for k, (x, y) in first.items())
    assert main([str(folder / "hop.mp4"), "--robot", str(folder / "hopper.toml"), "--points",
                 points, "--out", str(tmp_path / "p")]) == 0
    again = json.loads((tmp_path / "p" / "hop" / "summary.json").read_text())
    assert again["takeoff"]["frame"] == pytest.approx(s["takeoff"]["frame"], abs=0.01)
    code = main([str(folder / "hop.mp4"), "--robot", str(folder / "hopper.toml"), "--points",
                 points + " A=1,1 D=2,2", "--out", str(tmp_path / "q")])
    assert code == 1 and "has the markers B, F" in capsys.readouterr().err


def test_a_hop_is_no_rhombus(hop, tmp_path, capsys):
    """Analysed as the demonstrator (the default spec), a hop's search fails and says which
    spec lies beside the clip."""
    folder, *_ = hop
    shutil.copy(folder / "hopper.toml", folder / "hop.robot.toml")
    try:
        code = main([str(folder / "hop.mp4"), "--out", str(tmp_path / "r")])
    finally:
        (folder / "hop.robot.toml").unlink()
    err = capsys.readouterr().err
    assert code == 1 and "hop.robot.toml lies beside the clip" in err


@pytest.fixture(scope="module")
def baton_hop(tmp_path_factory):
    """A baton rendered at 1000 fps (its rod charged to the left), analysed through the
    command line."""
    folder = tmp_path_factory.mktemp("baton")
    spec = load_robot(write(folder / "baton.toml", BATON))
    truth = render_hopper(spec, folder / "baton.mp4", camera=default_camera(
        640, 480, scale_px_per_m=900.0), sensor=Sensor(exposure_s=0.3e-3), flight_frames=30,
        seed=5, preset="veryfast", side=-1.0)
    code = main([str(folder / "baton.mp4"), "--robot", str(folder / "baton.toml"), "--out",
                 str(folder / "out")])
    def no_nan(name):
        raise AssertionError(f"summary.json holds {name}: JSON has none (null: not measured)")

    summary = json.loads((folder / "out" / "baton" / "summary.json").read_text(),
                         parse_constant=no_nan)
    return code, summary, truth


def test_a_baton_is_measured_within_the_matrix_targets(baton_hop):
    """The rod's scale from its length, its angle from the ground on the side it lies, the
    take-off premature, its velocity leaning away from that side."""
    code, s, truth = baton_hop
    assert code == 0
    to, tt = s["takeoff"], truth["takeoff"]
    assert abs(to["frame"] - tt["frame"]) <= TARGETS["frame"]
    assert abs(to["frame"] - tt["frame"]) <= 3 * to["time_sd_s"] * truth["fps"] + 1e-3
    v_err = to["com_vertical_velocity_mps"] - tt["com_vertical_velocity_mps"]
    assert abs(v_err) <= min(TARGETS["velocity_pct"] / 100 * tt["com_vertical_velocity_mps"],
                             3 * to["com_vertical_velocity_sd_mps"])
    assert abs(s["efficiency"] - truth["efficiency"]) <= min(TARGETS["efficiency"],
                                                             3 * s["efficiency_sd"])
    assert abs(to["rod_angle_deg"] - tt["rod_angle_deg"]) <= 3 * to["rod_angle_sd_deg"]
    assert abs(to["launch_angle_deg"] - tt["launch_angle_deg"]) <= 0.5
    assert to["classification"] == tt["classification"] == "premature"
    assert to["com_horizontal_velocity_mps"] > 0      # charged to the left, it flies right
    assert s["calibration"]["scale_source"] == "rod length"
    assert s["charged_rod_angle_deg"] == pytest.approx(8.0, abs=3 * s["charged_rod_angle_sd_deg"]
                                                       + 0.05)
    assert {"stiffness_Nm_per_rad", "natural_angle_deg", "damping_Nms_per_rad"} <= \
        set(s["fit"]["parameters"])
    assert_valid_summary(s)


# -- any set of markers, without a model ---------------------------------------------------
def markers_spec(energy_J: float) -> str:
    """The demonstrator as a marker set: its mass budget as point masses at B, A, D, F and
    four uniform links, one of them rigid of 0.15 m (the scale)."""
    links = "".join(f'[[links]]\nbetween = ["{a}", "{b}"]\nmass_kg = 0.00405\n'
                    + ("length_m = 0.15\n" if (a, b) == ("B", "A") else "")
                    for a, b in (("B", "A"), ("B", "D"), ("A", "F"), ("D", "F")))
    return (f'name = "demonstrator as markers"\nkind = "markers"\nground = ["F"]\n'
            f"stored_energy_J = {energy_J!r}\n[masses_kg]\nB = 0.1155\nA = 0.0317\n"
            f"D = 0.0317\nF = 0.0105\n{links}")


@pytest.mark.parametrize("change, key", [
    (('ground = ["F"]', 'ground = ["Q"]'), "ground must name one or more of the markers"),
    (("stored_energy_J = 5.0\n", ""), "stored_energy_J or a [spring] gives the stored energy"),
    (('between = ["B", "A"]', 'between = ["B", "Z"]'), "links[0].between must name two"),
    (("F = 0.0105", "F = -1.0"), "masses_kg.F must be >= 0"),
])
def test_a_bad_marker_set_names_the_file_and_the_key(tmp_path, change, key):
    path = write(tmp_path / "bad.toml", markers_spec(5.0).replace(*change))
    with pytest.raises(SpecError) as err:
        load_robot(path)
    assert str(path) in str(err.value) and key in str(err.value)


def test_the_demonstrator_measured_as_a_marker_set_without_a_model(samples, tmp_path, capsys):
    """The shipped demonstrator clip, its markers given by hand and analysed model-free (its
    masses as point masses and links, its stored energy given): the take-off (the foot's
    lift-off alone), the CoM velocity and the efficiency meet the matrix targets, each within
    3 sd; no class, no fit, said so; a marker set without --points is an error naming it."""
    import csv

    truth = json.loads((samples / "demonstrator.truth.json").read_text())
    with (samples / "demonstrator.truth.csv").open() as table:
        row = next(csv.DictReader(table))
    points = " ".join(f"{j}={float(row[f'{j}_x_px']):.1f},{float(row[f'{j}_y_px']):.1f}"
                      for j in "BADF")
    spec = write(tmp_path / "markers.toml", markers_spec(truth["stored_energy_J"]))
    video = str(samples / "demonstrator.mp4")
    assert main([video, "--robot", str(spec), "--out", str(tmp_path / "none")]) == 1
    assert "found by its points: give --points B=x,y A=x,y D=x,y F=x,y" in \
        capsys.readouterr().err
    assert main([video, "--robot", str(spec), "--points", points, "--out",
                 str(tmp_path / "o")]) == 0
    s = json.loads((tmp_path / "o" / "demonstrator" / "summary.json").read_text())
    to, tt = s["takeoff"], truth["takeoff"]
    assert abs(to["frame"] - tt["frame"]) <= min(TARGETS["frame"], 3 * to["time_sd_s"] * 1e3)
    v_err = to["com_vertical_velocity_mps"] - tt["com_vertical_velocity_mps"]
    assert abs(v_err) <= min(TARGETS["velocity_pct"] / 100 * tt["com_vertical_velocity_mps"],
                             3 * to["com_vertical_velocity_sd_mps"])
    assert abs(s["efficiency"] - truth["efficiency"]) <= min(TARGETS["efficiency"],
                                                             3 * s["efficiency_sd"])
    assert to["classification"] == s["classification"] == "unclassified"
    assert s["fit"] is None and s["quality"]["spec"].startswith("model-free")
    assert s["calibration"]["scale_source"] == "link length"
    assert_valid_summary(s)
    report = (tmp_path / "o" / "demonstrator" / "report.html").read_text()
    assert "model-free" in report and "No model is fitted" in report


def test_a_marker_set_takes_its_stored_energy_from_a_spring(hop, tmp_path):
    """A hop as a marker set of two with a linear spring between them, scaled by a camera
    file: the stored energy ½k(d − s)² at the distance measured standing, the efficiency
    over it as the hopper's analysis finds it."""
    folder, _, hopper, truth = hop
    camera = write(tmp_path / "camera.toml", "image_width_px = 480\nimage_height_px = 480\n"
                   "camera_matrix = [[600.0, 0.0, 239.5], [0.0, 600.0, 239.5], "
                   "[0.0, 0.0, 1.0]]\ndistortion = [0.0, 0.0, 0.0, 0.0, 0.0]\n"
                   f"scale_m_per_px = {1 / 700.0!r}\n")
    spec = write(tmp_path / "pair.toml", 'name = "hop as markers"\nkind = "markers"\n'
                 'ground = ["F"]\n[masses_kg]\nB = 0.2\nF = 0.05\n[spring]\n'
                 'between = ["B", "F"]\nstiffness_N_per_m = 600.0\nnatural_length_m = 0.2\n')
    first = (folder / "out" / "hop" / "tracks.csv").read_text().splitlines()[1:3]
    points = " ".join(f"{r.split(',')[2]}={float(r.split(',')[3]):.1f},"
                      f"{float(r.split(',')[4]):.1f}" for r in first)
    assert main([str(folder / "hop.mp4"), "--robot", str(spec), "--camera", str(camera),
                 "--points", points, "--out", str(tmp_path / "o")]) == 0
    s = json.loads((tmp_path / "o" / "hop" / "summary.json").read_text())
    assert s["stored_energy_J"] == pytest.approx(truth["stored_energy_J"],
                                                 abs=3 * s["stored_energy_sd_J"] + 1e-3)
    assert abs(s["efficiency"] - truth["efficiency"]) <= min(TARGETS["efficiency"],
                                                             3 * s["efficiency_sd"])
    assert abs(s["takeoff"]["frame"] - truth["takeoff"]["frame"]) <= TARGETS["frame"]


def test_the_rhombus_only_commands_say_so(tmp_path, capsys):
    spec = write(tmp_path / "h.toml", HOPPER)
    assert main(["simulate", "--robot", str(spec)]) == 1
    assert "handles only rhomboid robots" in capsys.readouterr().err


# -- the matrix of filmed hops --------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("case", hopper_matrix(seed=0), ids=lambda c: f"{c.name} {c.kind}")
def test_filmed_hops_meet_the_matrix_targets_within_three_sd(case, tmp_path):
    """Each look of the matrix (:data:`~pipeline.synthetic.hopper.HOPPER_KINDS`): take-off
    within 0.15 frame, CoM velocity within 0.5 %, efficiency within 0.005, each within 3 of
    its reported sds; the class as the truth's (a foot-heavy hop: delayed); a leaning hop's
    launch angle within 0.5° (gravity from its flight)."""
    from pipeline.analysis import analyse_video

    path, truth = case.render(tmp_path)
    r = analyse_video(path, spec=case.spec, gravity="flight" if case.lean_deg else "standing")
    s, tt = r.summary, truth["takeoff"]
    to = s.takeoff
    fps = truth["fps"]
    frame_err = to.frame - tt["frame"]
    assert abs(frame_err) <= TARGETS["frame"] and abs(frame_err) <= 3 * to.time.sd * fps + 1e-3
    v_err = to.com_vertical_velocity.value - tt["com_vertical_velocity_mps"]
    assert abs(v_err) <= TARGETS["velocity_pct"] / 100 * tt["com_vertical_velocity_mps"]
    assert abs(v_err) <= 3 * to.com_vertical_velocity.sd
    e_err = s.efficiency.value - truth["efficiency"]
    assert abs(e_err) <= TARGETS["efficiency"] and abs(e_err) <= 3 * s.efficiency.sd
    stroke = to.rod_angle if case.spec.kind == "baton" else to.spring_length
    true = tt["rod_angle_deg" if case.spec.kind == "baton" else "spring_length_m"]
    assert abs(stroke.value - true) <= 3 * stroke.sd
    # the class as the truth's, where the truth lies clear (3 sd) of the idealised band's edges
    band = case.spec.stroke
    edges = [band.shown(band.natural + e * band.tolerance) for e in (-1.0, 1.0)]
    if min(abs(true - e) for e in edges) > 3 * stroke.sd:
        assert to.classification == tt["classification"]
    if case.kind == "foot-heavy":
        assert to.classification == tt["classification"] == "delayed"
    if case.lean_deg:
        a_err = to.launch_angle.value - tt["launch_angle_deg"]
        assert abs(a_err) <= TARGETS["launch_deg"] and abs(a_err) <= 3 * to.launch_angle.sd
    assert not [w for w in s.warnings if "does not fit" in w or "model" in w]


def test_the_hop_matrix_shows_each_look():
    cases = hopper_matrix(seed=0)
    assert [c.kind for c in cases] == list(HOPPER_KINDS)
    assert {c.spec.kind for c in cases} == {"prismatic", "baton"}
    heavy = next(c for c in cases if c.kind == "foot-heavy").spec
    assert heavy.foot_kg >= 0.8 * heavy.body_kg
    assert {c.lean_deg for c in cases} == {0.0, 5.0, -15.0}
    assert math.isclose(next(c for c in cases if "500" in c.kind).sensor.fps, 500.0)
    assert np.all([c.spec.charged_length_m < c.spec.natural_length_m for c in cases
                   if c.spec.kind == "prismatic"])


def test_the_shipped_specs_of_every_kind_load(samples):
    """calibration/'s specs, one per kind, and the samples' specs beside their clips."""
    root = samples.parent / "calibration"
    kinds = {load_robot(root / name).kind for name in ("demonstrator.toml",
                                                        "prismatic_hopper.toml", "baton.toml",
                                                        "demonstrator_markers.toml")}
    assert kinds == {"rhomboid", "prismatic", "baton", "markers"}
    for name in ("hopper", "baton"):
        spec = load_robot(samples / f"{name}.robot.toml")
        assert spec == load_robot(root / ("prismatic_hopper.toml" if name == "hopper" else
                                          "baton.toml")).replace(source=spec.source)


def test_a_batch_of_hops_reports_their_kind(hop, tmp_path, capsys):
    """Two hops in a batch: the group's mean ± sd of the spring length at take-off, the
    velocity and the efficiency; the batch table's stroke column is the kind's; no joint fit,
    said so."""
    import pandas as pd

    folder, _, s, _ = hop
    (tmp_path / "one").mkdir()
    shutil.copy(folder / "hop.mp4", tmp_path / "one" / "one.mp4")
    # the same clip twice is refused as one trial counted twice: a second rendered hop
    spec = load_robot(folder / "hopper.toml")
    render_hopper(spec, tmp_path / "two" / "two.mp4", camera=default_camera(
        480, 480, scale_px_per_m=700.0), sensor=Sensor(exposure_s=0.3e-3), flight_frames=30,
        seed=9, preset="veryfast")
    assert main([str(tmp_path / "one" / "one.mp4"), str(tmp_path / "two" / "two.mp4"),
                 "--robot", str(folder / "hopper.toml"), "--out", str(tmp_path / "out"),
                 "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert "spring length" in out and "the joint fit is the rhomboid linkage's" in out
    groups = pd.read_csv(tmp_path / "out" / "batch_groups.csv")
    assert groups["takeoff.spring_length_m.mean"].iloc[0] == pytest.approx(
        s["takeoff"]["spring_length_m"], abs=1e-3)
    report = (tmp_path / "out" / "batch_report.html").read_text()
    assert "take-off spring length (m)" in report and "take-off knee angle (°)" not in report


def test_the_kinds_bad_input_is_one_line_each(hop, samples, tmp_path, capsys):
    """An exposure longer than a frame (a hopper), rendering a marker set, the rhombus-only
    preview given two points, a marker set's points in a later frame: each a one-line error
    naming its option, exit 1, nothing written."""
    folder, *_ = hop
    markers = str(samples.parent / "calibration" / "demonstrator_markers.toml")
    points = "B=199.5,410.0 A=133.6,424.6 D=265.4,424.6 F=199.5,439.2"
    for argv, said in (
            ([str(folder / "hop.mp4"), "--robot", str(folder / "hopper.toml"),
              "--exposure-ms", "3", "--out", str(tmp_path / "a")], "--exposure-ms"),
            (["render", "--robot", markers, str(tmp_path / "m.mp4")], "no model to render"),
            (["track", str(folder / "hop.mp4"), "--preview", "--points", "B=1,2 F=3,4",
              "--out", str(tmp_path / "p")], "the rhombus's markers B, A, D, F"),
            ([str(samples / "demonstrator.mp4"), "--robot", markers, "--points", points,
              "--points-frame", "5", "--out", str(tmp_path / "f")], "without --points-frame")):
        assert main(argv) == 1, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and said in err, err
    assert not list(tmp_path.rglob("summary.json")) and not (tmp_path / "m.mp4").exists()
    # a marker set's own names keep their case (b and f are not the rhombus's B and F)
    spec = load_robot(write(tmp_path / "lower.toml", markers_spec(5.0).replace(
        "B = 0.1155", "b = 0.1155").replace('["B", ', '["b", ')))
    assert spec.joints[0] == "b"
