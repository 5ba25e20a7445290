import math

import numpy as np
import pytest

from pipeline.model import baton
from pipeline.model.baton import Baton


@pytest.mark.parametrize("stiffness, expected", [(4.5, "delayed"), (5.5, "idealised"),
                                                 (10.0, "premature")])
def test_figure_baton_classes(stiffness, expected):
    b = Baton.from_normalised(stiffness, math.radians(30))
    assert baton.takeoff_closed_form(b).classification == expected
    assert baton.simulate(b)[0].classification == expected


@pytest.mark.parametrize("stiffness", [3.0, 4.5, 5.5, 7.0, 10.0, 20.0])
@pytest.mark.parametrize("natural_deg", [20.0, 30.0, 45.0])
def test_energy_integral_matches_integration(stiffness, natural_deg):
    b = Baton.from_normalised(stiffness, math.radians(natural_deg), mass_kg=0.3, length_m=0.2)
    exact = baton.takeoff_closed_form(b)
    num, ts = baton.simulate(b)
    if exact is None:  # stalls before take-off: the integration must agree
        assert num is None
        return
    for name in ("time_s", "angle_rad", "rate_radps", "com_vy_mps", "efficiency"):
        assert getattr(exact, name) == pytest.approx(getattr(num, name), rel=1e-6), name
    rate = np.sqrt(b.rate_squared(ts["knee_angle_rad"].to_numpy()[1:]))
    np.testing.assert_allclose(ts["knee_rate_radps"].to_numpy()[1:], rate, rtol=1e-6)


def test_stiffer_springs_take_off_earlier_but_faster():
    results = [baton.takeoff_closed_form(Baton.from_normalised(k, math.radians(30)))
               for k in (4.5, 5.5, 10.0)]
    angles = [r.angle_rad for r in results]
    rates = [r.rate_radps for r in results]
    assert angles == sorted(angles, reverse=True)
    assert rates == sorted(rates)


def test_spring_too_weak_to_lift():
    b = Baton.from_normalised(1.0, math.radians(30))  # k θ_i < m g d
    assert baton.takeoff_closed_form(b) is None
    assert baton.simulate(b)[0] is None
