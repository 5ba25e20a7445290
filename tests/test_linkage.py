import math
import time

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pipeline import G_MPS2, columns as col
from pipeline.model.linkage import Linkage, components, joint_positions, simulate
from pipeline.robot import Masses, Payload

# the paper's energy split at take-off (%): GPE, KE_y of CoM, residual EPE, KE_x, KE_y rel, rot
PAPER_FRACTIONS = {"gpe": 6, "ke_y_com": 51, "epe_residual": 19, "ke_x": 16, "ke_y_relative": 8}


@pytest.fixture(scope="module")
def demo_result(demonstrator, charged_angle):
    return simulate(demonstrator, charged_angle_rad=charged_angle)


def test_demonstrator_takeoff_matches_the_paper(demo_result):
    r = demo_result
    assert r.took_off and r.reason is None
    assert 0.045 <= r.takeoff.time_s <= 0.052
    assert r.stored_energy_J == pytest.approx(5.0, abs=0.05)
    fractions = r.takeoff.energy.fractions(r.stored_energy_J)
    for key, percent in PAPER_FRACTIONS.items():
        assert 100 * fractions[key] == pytest.approx(percent, abs=1.5), key
    assert 0 <= 100 * fractions["ke_rot"] < 1.0
    assert r.takeoff.classification == "premature"
    assert r.takeoff.efficiency == pytest.approx(fractions["ke_y_com"])
    v = r.takeoff.com_vy_mps
    assert r.takeoff.jump_height_m == pytest.approx(v * v / (2 * G_MPS2))
    assert r.takeoff.normalised_jump_height == pytest.approx(r.takeoff.jump_height_m / 0.30)


def test_energy_is_conserved_over_the_phase(demo_result):
    total = demo_result.timeseries[col.TOTAL].to_numpy()
    assert len(total) > 400
    assert np.max(np.abs(total / demo_result.stored_energy_J - 1.0)) < 1e-6


def test_takeoff_is_zero_ground_reaction(demo_result):
    ts = demo_result.timeseries
    assert ts[col.GRF].iloc[-1] == pytest.approx(0.0, abs=1e-6)
    assert (ts[col.GRF].iloc[:-1] > 0).all()
    assert ts[col.COM_AY].iloc[-1] == pytest.approx(-G_MPS2, abs=1e-6)


def random_spec(spec, rng):
    m = rng.uniform(0.0, 0.2, size=5)
    return spec.replace(masses_kg=Masses(*m), payload_kg=Payload(*rng.uniform(0, 0.05, 3)))


def paper_lumped(spec):
    """m_A, m_B, m_C, m_D of the paper from its mass list m1..m8."""
    mb, mk = spec.body_mass_kg, spec.knee_mass_kg / 2
    mu, ml = spec.masses_kg.upper_links / 2, spec.masses_kg.lower_links / 2
    m = [None, mb, mu, mu, mk, mk, ml, ml, spec.foot_mass_kg]
    s = lambda a, b: sum(m[a:b + 1])  # noqa: E731  inclusive sum m_a..m_b
    m_A = s(2, 7) + 3 * s(4, 5)
    m_B = s(1, 7) + 3 * s(1, 5) + 5 * s(1, 3) + 7 * m[1]
    m_C = s(2, 7) - s(4, 5)
    m_D = s(1, 7) + s(1, 5) + s(1, 3) + m[1]
    return m_A, m_B, m_C, m_D


def test_lagrangian_agrees_with_the_papers_lumped_coefficients(demonstrator):
    rng = np.random.default_rng(1)
    theta = np.linspace(0.2, 3.1, 50)
    rate = rng.uniform(-50, 150, size=theta.shape)
    for spec in [demonstrator] + [random_spec(demonstrator, rng) for _ in range(5)]:
        lk = Linkage.from_spec(spec)
        m_A, m_B, m_C, m_D = paper_lumped(spec)
        L, k, ti, g = spec.segment_length_m, lk.stiffness_per_knee, lk.natural_angle_rad, G_MPS2
        s, c = np.sin(theta / 2), np.cos(theta / 2)
        # Lagrangian: L²θ̇²/32 (m_A s² + m_B c²) + L²θ̇²/96 m_C − m_D g L/2 s − k(θi−θ)²
        ke = L**2 * rate**2 / 32 * (m_A * s**2 + m_B * c**2) + L**2 * rate**2 / 96 * m_C
        assert_allclose(0.5 * lk.inertia(theta) * rate**2, ke, rtol=1e-12)
        assert_allclose(lk.g * lk.length_m * lk.sum_mb * s, m_D * g * L / 2 * s, rtol=1e-12)
        # the paper's angular acceleration
        num = (2 * k * (ti - theta) - L**2 * rate**2 / 64 * np.sin(theta) * (m_A - m_B)
               - m_D * L * g / 4 * c)
        den = L**2 / 16 * (m_A * s**2 + m_B * c**2) + L**2 / 48 * m_C
        assert_allclose(lk.acceleration(theta, rate), num / den, rtol=1e-10)
        # and its CoM take-off velocity ẏ_CG = m_D/(4 m_T) ẏ_B
        assert_allclose(lk.com_velocity(theta, rate),
                        m_D / (4 * spec.total_mass_kg) * L * rate * c, rtol=1e-12)


def test_kinetic_energy_matches_component_kinematics(demonstrator, demo_result):
    """½ M θ̇² against the sum over parts of ½ m v² + ½ I ω², with v by finite differences."""
    ts = demo_result.timeseries.iloc[::50]
    theta, rate = ts[col.KNEE_ANGLE].to_numpy(), ts[col.KNEE_RATE].to_numpy()
    L, h = demonstrator.segment_length_m, 1e-6
    ke = np.zeros_like(theta)
    for part in components(demonstrator):
        pos = lambda th: np.stack([part.a * L * np.cos(th / 2),  # noqa: E731
                                   part.b * L * np.sin(th / 2)])
        v = (pos(theta + h) - pos(theta - h)) / (2 * h) * rate
        ke += 0.5 * part.mass_kg * (v**2).sum(axis=0) + 0.5 * part.inertia_kgm2 * (rate / 2) ** 2
    energy = ts[[col.KE_X, col.KE_Y_COM, col.KE_Y_REL, col.KE_ROT]].sum(axis=1).to_numpy()
    assert_allclose(energy, ke, rtol=1e-7, atol=1e-12)


def test_joint_positions_are_a_rhombus_with_knee_angle_theta():
    theta = np.radians([25.0, 90.0, 170.0])
    p = joint_positions(theta, 0.15)
    for knee in ("A", "D"):
        ba, fa = p["B"] - p[knee], p["F"] - p[knee]
        assert_allclose(np.linalg.norm(ba, axis=-1), 0.15)
        assert_allclose(np.linalg.norm(fa, axis=-1), 0.15)
        cos = (ba * fa).sum(-1) / 0.15**2
        assert_allclose(np.arccos(cos), theta)
    assert (p["A"][:, 0] < 0).all() and (p["D"][:, 0] > 0).all()


def test_knee_mass_moved_to_the_body_raises_efficiency(demonstrator, charged_angle,
                                                       demo_result):
    m = demonstrator.masses_kg
    moved = demonstrator.replace(masses_kg=Masses(m.body + m.knees, m.upper_links, 0.0,
                                                  m.lower_links, m.foot))
    r = simulate(moved, charged_angle_rad=charged_angle)
    assert demo_result.takeoff.efficiency == pytest.approx(0.5, abs=0.03)
    assert r.takeoff.efficiency == pytest.approx(0.75, abs=0.03)


def test_payload_at_the_knees_is_the_same_as_knee_mass(demonstrator, charged_angle):
    m = demonstrator.masses_kg
    a = simulate(demonstrator.replace(payload_kg=Payload(knees=0.05)),
                 charged_angle_rad=charged_angle)
    b = simulate(demonstrator.replace(masses_kg=Masses(m.body, m.upper_links, m.knees + 0.05,
                                                       m.lower_links, m.foot)),
                 charged_angle_rad=charged_angle)
    assert a.takeoff.com_vy_mps == pytest.approx(b.takeoff.com_vy_mps, rel=1e-9)


def test_all_mass_at_the_foot_never_takes_off(demonstrator, charged_angle):
    r = simulate(demonstrator.replace(masses_kg=Masses(0, 0, 0, 0, 0.2056)),
                 charged_angle_rad=charged_angle)
    assert not r.took_off and r.takeoff is None
    assert "all of the mass is at the foot" in r.reason


@pytest.mark.parametrize("stiffness, why", [(0.001, "does not overcome the weight"),
                                            (0.05, "stopped extending")])
def test_weak_springs_report_no_takeoff_quickly(demonstrator, charged_angle, stiffness, why):
    start = time.perf_counter()
    r = simulate(demonstrator.replace(stiffness_per_knee_Nm_per_rad=stiffness),
                 charged_angle_rad=charged_angle)
    assert time.perf_counter() - start < 30
    assert not r.took_off and why in r.reason
    assert r.final[col.KNEE_ANGLE] >= charged_angle  # the furthest state is reported


def test_body_foot_model_takes_off_delayed_or_idealised(demonstrator, charged_angle):
    """No rotating mass: take-off needs the springs to pull the foot up, past θ₀."""
    r = simulate(demonstrator.replace(masses_kg=Masses(0.1, 0, 0, 0, 0.1)),
                 charged_angle_rad=charged_angle)
    assert r.took_off
    assert r.takeoff.knee_angle_rad > demonstrator.natural_angle_rad
    assert r.takeoff.classification in ("delayed", "idealised")


def test_damping_dissipates_and_the_books_still_balance(demonstrator, charged_angle,
                                                        demo_result):
    r = simulate(demonstrator.replace(damping_per_knee_Nms_per_rad=0.002),
                 charged_angle_rad=charged_angle)
    ts = r.timeseries
    assert ts[col.DISSIPATED].iloc[-1] > 0.01
    assert np.max(np.abs(ts[col.TOTAL] / r.stored_energy_J - 1)) < 1e-6
    assert r.takeoff.com_vy_mps < demo_result.takeoff.com_vy_mps


def test_charged_angle_is_checked(demonstrator):
    with pytest.raises(ValueError, match="charged_angle_rad"):
        simulate(demonstrator, charged_angle_rad=math.pi + 0.1)
