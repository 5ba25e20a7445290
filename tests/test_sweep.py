"""Design studies: the paper's design findings, the presets' outputs, what-if changes."""

import math

import numpy as np
import pandas as pd
import pytest

from pipeline import sweep
from pipeline.cli import main
from pipeline.model import baton as baton_model, prismatic as prismatic_model
from pipeline.model.bounds import force_to_weight_ratio
from pipeline.model.linkage import simulate
from pipeline.robot import Masses

CHARGED = math.radians(25.0)


@pytest.fixture(scope="module")
def payload_table(demonstrator):
    return sweep.payload(demonstrator)


def test_payload_model_reaches_the_papers_figures(payload_table, demonstrator):
    """Section 6.2: 200 g shared between body and foot; at ~78 % body-mass fraction the
    efficiency is ~0.6 with h/d ~2.4; all 405.6 g at the body gives ~0.8."""
    p = payload_table[payload_table["model"] == "payload"]
    assert p["total_mass_kg"].to_numpy() == pytest.approx(0.4056, abs=1e-9)
    best = p.loc[p["body_mass_fraction"].idxmax()]
    assert best["body_mass_fraction"] == pytest.approx(0.78, abs=0.005)
    assert best["efficiency"] == pytest.approx(0.6, abs=0.05)
    assert best["normalised_jump_height"] == pytest.approx(2.4, abs=0.1)
    # efficiency and height grow as the payload moves up
    assert np.all(np.diff(p["efficiency"]) > 0)
    assert np.all(np.diff(p["normalised_jump_height"]) > 0)
    for model in ("body-foot", "body-knees"):
        g = payload_table[payload_table["model"] == model]
        assert g["total_mass_kg"].to_numpy() == pytest.approx(0.4056, abs=1e-9)
        top = g.loc[g["body_mass_fraction"].idxmax()]
        assert top["body_mass_fraction"] == 1.0
        assert top["efficiency"] == pytest.approx(0.8, abs=0.03)
    # the batched numbers are the scipy model's
    spec = demonstrator.replace(masses_kg=Masses(0.4056, 0.0, 0.0, 0.0, 0.0))
    ref = simulate(spec, charged_angle_rad=CHARGED).takeoff
    assert top["efficiency"] == pytest.approx(ref.efficiency, rel=1e-4)
    # all the mass at the foot never leaves the ground; the body-foot model's take-off is
    # delayed (unsprung foot), the body-knees model's premature (centripetal knees)
    bf = payload_table[payload_table["model"] == "body-foot"]
    assert not bf.iloc[0]["took_off"] and bf.iloc[0]["efficiency"] == 0.0
    assert (bf[bf["took_off"]]["classification"] != "premature").all()
    bk = payload_table[payload_table["model"] == "body-knees"]
    assert (bk.iloc[:-1]["classification"] == "premature").all()


def test_force_preset(demonstrator):
    table = sweep.force(demonstrator, alphas=np.array([2.0, 5.0, 12.0, 50.0]))
    assert set(table["model"]) == {"as built", "knees moved to the body",
                                   "knees moved to the foot", "all mass at the body",
                                   "all mass at the foot"}
    built = table[table["model"] == "as built"]
    assert built["force_to_weight"].to_numpy() == pytest.approx([2.0, 5.0, 12.0, 50.0])
    assert np.all(np.diff(built["efficiency"]) > 0)
    assert (table[table["model"] == "all mass at the foot"]["efficiency"] == 0).all()
    up = table[table["model"] == "knees moved to the body"]["efficiency"].to_numpy()
    down = table[table["model"] == "knees moved to the foot"]["efficiency"].to_numpy()
    assert np.all(up[1:] > built["efficiency"].to_numpy()[1:])
    assert np.all(down[2:] < built["efficiency"].to_numpy()[2:])
    assert table.attrs["current_alpha"] == pytest.approx(
        force_to_weight_ratio(demonstrator, CHARGED))


def test_height_preset_bounds(demonstrator):
    table = sweep.height(demonstrator, alphas=np.array([5.0, 20.0]))
    assert table["ideal_spring_h_per_d"].tolist() == [5.0, 20.0, 5.0, 20.0]
    assert table["linear_spring_h_per_d"].tolist() == [2.0, 9.5, 2.0, 9.5]
    assert (table["normalised_jump_height"] < table["ideal_spring_h_per_d"]).all()
    built = table[table["model"] == "as built"]["normalised_jump_height"].to_numpy()
    free = table[table["model"] == "inertia removed"]["normalised_jump_height"].to_numpy()
    assert np.all(free > built)


def test_prismatic_and_baton_presets():
    table = sweep.prismatic()
    for f, g in table.groupby("body_mass_fraction"):
        p = prismatic_model.Prismatic.from_ratios(force_to_weight=10.0, body_mass_fraction=f,
                                                  natural_length_m=0.3)
        closed = prismatic_model.takeoff_closed_form(p)
        assert g["takeoff_time_s"].iloc[0] == pytest.approx(closed.time_s, rel=1e-8)
        assert g["grf_weights"].iloc[-1] == pytest.approx(0.0, abs=1e-6)
        assert g["com_ay_g"].iloc[-1] == pytest.approx(-1.0, abs=1e-6)
    classes = table.groupby("body_mass_fraction")["classification"].first()
    assert classes[1.0] == "idealised" and classes[0.1] == "delayed"
    table = sweep.baton()
    classes = table.groupby("normalised_stiffness")["classification"].first()
    assert classes.to_dict() == {4.5: "delayed", 5.5: "idealised", 10.0: "premature"}
    g = table[table["normalised_stiffness"] == 10.0]
    parts = g[["grf_spring_weights", "grf_gravity_weights", "grf_centripetal_weights"]]
    assert parts.sum(axis=1).to_numpy() == pytest.approx(g["grf_weights"].to_numpy(), abs=1e-9)
    b = baton_model.Baton.from_normalised(10.0, math.radians(30.0))
    assert g["takeoff_angle_deg"].iloc[0] == pytest.approx(
        math.degrees(baton_model.takeoff_closed_form(b).angle_rad), abs=1e-6)


def test_what_if_moving_the_knees_to_the_body(demonstrator):
    table = sweep.what_if(demonstrator, moves=[("knees", "body")], stiffness_factors=(1.0, 0.5))
    assert len(table) == 22
    full = table[(table["share_moved"] == 1.0) & (table["stiffness_factor"] == 1.0)].iloc[0]
    moved = demonstrator.replace(masses_kg=Masses(
        demonstrator.masses_kg.body + demonstrator.masses_kg.knees,
        demonstrator.masses_kg.upper_links, 0.0, demonstrator.masses_kg.lower_links,
        demonstrator.masses_kg.foot))
    ref = simulate(moved, charged_angle_rad=CHARGED).takeoff
    assert full["efficiency"] == pytest.approx(ref.efficiency, rel=1e-4)
    assert full["efficiency"] == pytest.approx(0.75, abs=0.02)      # the paper: ~0.75
    assert full["total_mass_kg"] == pytest.approx(demonstrator.total_mass_kg)
    none = table[(table["share_moved"] == 0.0) & (table["stiffness_factor"] == 1.0)].iloc[0]
    base = simulate(demonstrator, charged_angle_rad=CHARGED).takeoff
    assert none["com_vertical_velocity_mps"] == pytest.approx(base.com_vy_mps, rel=1e-4)
    with pytest.raises(ValueError, match="SOURCE:TARGET"):
        sweep.parse_move("knees:wings")


@pytest.mark.slow
@pytest.mark.parametrize("preset", sweep.PRESETS)
def test_sweep_command_writes_table_and_figures(preset, tmp_path, capsys):
    assert main(["sweep", preset, "--out", str(tmp_path)]) == 0
    folder = tmp_path / f"sweep-{preset}"
    table = pd.read_csv(folder / f"{preset}.csv")
    assert len(table) > 10
    assert (folder / f"{preset}.png").stat().st_size > 10_000
    assert (folder / f"{preset}.svg").read_text().lstrip().startswith("<?xml")
    out = capsys.readouterr().out
    assert f"wrote {folder}/" in out


def test_sweep_what_if_command(tmp_path, capsys, demonstrator):
    robot = tmp_path / "robot.toml"
    robot.write_text(demonstrator.to_toml())
    assert main(["sweep", "--robot", str(robot), "--move", "knees:body",
                 "--stiffness-factor", "1,0.02", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "100%" in out and "—" in out          # the weak springs never lift the robot
    table = pd.read_csv(tmp_path / "sweep-what-if" / "what-if.csv")
    weak = table[table["stiffness_factor"] == 0.02]
    assert (~weak["took_off"]).all() and (weak["efficiency"] == 0).all()
    assert weak["reason"].str.contains("does not overcome the weight").all()


@pytest.mark.parametrize("args, message", [
    (["sweep"], "give a preset or --move"),
    (["sweep", "payload", "--move", "knees:body"], "not both"),
    (["sweep", "--move", "knees:wings"], "SOURCE:TARGET"),
    (["sweep", "--stiffness-factor", "-1"], "must be > 0"),
    (["sweep", "flying"], "invalid choice"),
])
def test_sweep_usage_errors(args, message, tmp_path, capsys):
    assert main([*args, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
