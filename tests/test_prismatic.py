import numpy as np
import pytest

from pipeline.model import prismatic
from pipeline.model.prismatic import Prismatic

FRACTIONS = np.linspace(0.05, 1.0, 8)
ALPHAS = [2, 3, 5, 10, 20, 50]


@pytest.mark.parametrize("beta", FRACTIONS)
@pytest.mark.parametrize("alpha", ALPHAS)
def test_closed_forms_match_integration(beta, alpha):
    p = Prismatic.from_ratios(force_to_weight=alpha, body_mass_fraction=beta,
                              total_mass_kg=0.2, natural_length_m=0.3)
    assert p.force_to_weight == pytest.approx(alpha)
    exact = prismatic.takeoff_closed_form(p)
    num, ts = prismatic.simulate(p)
    for name in ("time_s", "body_y_m", "body_vy_mps", "com_vy_mps", "efficiency"):
        assert getattr(exact, name) == pytest.approx(getattr(num, name), rel=1e-6), name
    assert exact.classification == num.classification
    assert ts["grf_N"].iloc[-1] == pytest.approx(0.0, abs=1e-6 * p.total_kg * 9.81)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_body_mass_fraction_one_takes_off_at_the_natural_length(alpha):
    p = Prismatic.from_ratios(force_to_weight=alpha, body_mass_fraction=1.0)
    to = prismatic.takeoff_closed_form(p)
    assert to.body_y_m == pytest.approx(p.natural_length_m, rel=1e-12)
    assert to.classification == "idealised"
    # all the stored energy goes to the CoM: kinetic + potential gained
    assert to.efficiency == pytest.approx(1 - p.total_kg * p.g * p.natural_length_m
                                          / p.stored_energy_J, rel=1e-9)


def test_unsprung_mass_delays_takeoff():
    to = prismatic.takeoff_closed_form(
        Prismatic.from_ratios(force_to_weight=10, body_mass_fraction=0.1))
    assert to.classification == "delayed" and to.body_y_m > 1.0


def test_designs_that_cannot_take_off():
    weak = Prismatic.from_ratios(force_to_weight=0.8, body_mass_fraction=0.5)
    assert "force-to-weight" in weak.no_takeoff_reason()
    assert prismatic.takeoff_closed_form(weak) is None
    assert prismatic.simulate(weak)[0] is None
    footonly = Prismatic.from_ratios(force_to_weight=10, body_mass_fraction=0.0)
    assert prismatic.takeoff_closed_form(footonly) is None
    assert prismatic.simulate(footonly)[0] is None
