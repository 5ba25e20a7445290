import math

import numpy as np
import pytest
from scipy.integrate import quad

from pipeline.model.bounds import (charging_force, force_to_weight_ratio, ideal_spring_height,
                                   linear_spring_height, peak_charging_force,
                                   stiffness_for_force_to_weight)


def test_charging_work_equals_stored_energy(demonstrator, charged_angle):
    """∫ F dy_B from the charged pose to the natural angle is the stored energy."""
    L = demonstrator.segment_length_m
    work, _ = quad(lambda th: charging_force(demonstrator, th) * L * math.cos(th / 2),
                   charged_angle, demonstrator.natural_angle_rad, epsrel=1e-12)
    assert work == pytest.approx(demonstrator.elastic_energy_J(charged_angle), rel=1e-9)


def test_peak_force_is_at_the_charged_angle(demonstrator, charged_angle):
    theta = np.linspace(charged_angle, demonstrator.natural_angle_rad, 200)
    assert peak_charging_force(demonstrator, charged_angle) == pytest.approx(
        charging_force(demonstrator, theta).max())
    # the module's 0.37 N m / 60 N budget: springs chosen for half of it
    assert 20 < peak_charging_force(demonstrator, charged_angle) < 30


def test_stiffness_for_a_force_to_weight_ratio(demonstrator, charged_angle):
    k = stiffness_for_force_to_weight(demonstrator, 20.0, charged_angle)
    spec = demonstrator.replace(stiffness_per_knee_Nm_per_rad=float(k))
    assert force_to_weight_ratio(spec, charged_angle) == pytest.approx(20.0)


def test_height_bounds():
    alpha = np.array([1.0, 5.0, 20.0])
    np.testing.assert_allclose(ideal_spring_height(alpha), alpha)
    np.testing.assert_allclose(linear_spring_height(alpha), [0.0, 2.0, 9.5])
