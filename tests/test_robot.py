import math
from pathlib import Path

import pytest

from pipeline.errors import SpecError
from pipeline.robot import RobotSpec, load_robot

REPO = Path(__file__).resolve().parents[1]
DEMO = REPO / "calibration" / "demonstrator.toml"


def test_demonstrator_is_the_default_and_matches_the_mass_budget():
    spec = load_robot()
    assert spec == load_robot(DEMO).replace(source=spec.source)
    assert spec.segment_length_m == 0.15
    assert spec.characteristic_length_m == pytest.approx(0.30)
    assert spec.stiffness_per_knee_Nm_per_rad == 0.7
    assert spec.natural_angle_deg == pytest.approx(178.0)
    assert spec.total_mass_kg == pytest.approx(0.2056)
    assert spec.body_mass_fraction == pytest.approx(0.56, abs=0.005)


def test_round_trip_through_toml(tmp_path):
    spec = load_robot().replace(damping_per_knee_Nms_per_rad=0.001,
                                charged_angle_rad=math.radians(26.5))
    path = tmp_path / "r.toml"
    path.write_text(spec.to_toml())
    assert load_robot(path) == spec.replace(source=str(path))


GOOD = DEMO.read_text()


@pytest.mark.parametrize("edit, key", [
    (lambda s: s.replace("segment_length_m = 0.15", "segment_length_m = 0"), "segment_length_m"),
    (lambda s: s.replace("segment_length_m = 0.15", ""), "segment_length_m"),
    (lambda s: s.replace("stiffness_per_knee_Nm_per_rad = 0.7",
                         "stiffness_per_knee_Nm_per_rad = -0.7"),
     "spring.stiffness_per_knee_Nm_per_rad"),
    (lambda s: s.replace("natural_angle_deg = 178.0", "natural_angle_deg = 181.0"),
     "spring.natural_angle_deg"),
    (lambda s: s.replace("natural_angle_deg = 178.0", "natural_angle_deg = 0.0"),
     "spring.natural_angle_deg"),
    (lambda s: s.replace("natural_angle_deg = 178.0",
                         "natural_angle_deg = 178.0\ncharged_angle_deg = 179.0"),
     "spring.charged_angle_deg"),
    (lambda s: s.replace("natural_angle_deg = 178.0",
                         "natural_angle_deg = 178.0\ncharged_angle_deg = -5"),
     "spring.charged_angle_deg"),
    (lambda s: s.replace("foot = 0.0105", "foot = -0.01"), "masses_kg.foot"),
    (lambda s: s.replace("foot = 0.0105", "feet = 0.0105"), "masses_kg.feet"),
    (lambda s: s.replace("knees = 0.0634", "knees = \"heavy\""), "masses_kg.knees"),
    (lambda s: "colour = 'red'\n" + s, "colour"),
    (lambda s: "\n".join(l if not l.startswith(("body", "upper", "knees", "lower", "foot"))
                         else l.split("=")[0] + "= 0.0" for l in s.splitlines()), "masses_kg"),
])
def test_bad_spec_names_file_and_key(tmp_path, edit, key):
    path = tmp_path / "bad.toml"
    path.write_text(edit(GOOD))
    with pytest.raises(SpecError, match=rf"robot spec {path}: {key}\b"):
        load_robot(path)


def test_unreadable_specs(tmp_path):
    with pytest.raises(SpecError, match="file not found"):
        load_robot(tmp_path / "missing.toml")
    path = tmp_path / "x.toml"
    path.write_text("name = [unclosed")
    with pytest.raises(SpecError, match=rf"{path}: not valid TOML"):
        load_robot(path)


def test_spec_built_in_code_is_validated_too():
    spec = load_robot()
    with pytest.raises(SpecError, match="natural_angle_deg must be in"):
        spec.replace(natural_angle_rad=math.radians(200))


def test_payload_adds_to_the_joint_masses(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(GOOD + "\n[payload_kg]\nbody = 0.15\nfoot = 0.05\n")
    spec = load_robot(path)
    assert spec.total_mass_kg == pytest.approx(0.4056)
    assert spec.body_mass_kg == pytest.approx(0.2655)
    assert spec.foot_mass_kg == pytest.approx(0.0605)
    assert isinstance(spec, RobotSpec)
