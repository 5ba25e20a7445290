"""The loss budget (pipeline.budget): Shapley parts of the gap from the nominal model to the
measured take-off, against the model re-simulated with the true parameters."""

import math

import numpy as np
import pytest

from pipeline.budget import (BUDGET_QUANTITIES, FACTORS, loss_budget, model_parts, nominal_state,
                             shapley)
from pipeline.fit import fit
from pipeline.synthetic.footage import (budget_of, charged_trials, measured_values,
                                        stiff_damped_footage, true_parts)


def test_shapley_parts_split_an_interaction_evenly_and_add_up():
    """v(S) = Σ aᵢ + b·[spring and damping]: each of the two gets half the interaction."""
    a = {"spring": -0.05, "damping": -0.03, "charge": 0.01}
    b = 0.004

    def value(on):
        return np.array([sum(a[p] for p in on) + (b if {"spring", "damping"} <= on else 0.0)])

    parts = shapley(value, FACTORS)
    assert parts["spring"][0] == pytest.approx(a["spring"] + b / 2, abs=1e-15)
    assert parts["damping"][0] == pytest.approx(a["damping"] + b / 2, abs=1e-15)
    assert parts["charge"][0] == pytest.approx(a["charge"], abs=1e-15)
    total = sum(p[0] for p in parts.values())
    assert total == pytest.approx(value(frozenset(FACTORS))[0] - value(frozenset())[0],
                                  abs=1e-15)


@pytest.fixture(scope="module")
def soft_damped_trial(demonstrator):
    """A spring 10 % softer than the spec's, 0.002 N m s/rad damping in the knees."""
    return stiff_damped_footage(demonstrator, stiffness_factor=0.9, damping=0.002)


@pytest.mark.slow
def test_the_budget_finds_a_softer_spring_and_the_damping(soft_damped_trial, demonstrator):
    """On four noise realisations: the spring's and the damping's parts match the same split
    of the model run with the true parameters within 2 of their sds (within 3 in one of the
    four: the parts of one trial come from one fit and move together, so the realisations are
    the samples) and, in efficiency, within 0.005; the charge's part is consistent with the
    truth and the residual with zero (the footage follows the model); the parts add up to
    the gap."""
    true, motion, clips = soft_damped_trial
    worst = []
    for seed in (1, 2, 3, 4):
        misses = []
        kin, budget = budget_of(clips, demonstrator, seed)
        truth = true_parts(demonstrator, true, motion, kin)
        for q, name in enumerate(BUDGET_QUANTITIES):
            line = budget.lines[name]
            for factor in FACTORS:
                part = line.parts[factor]
                miss = abs(part.value - truth.parts[factor][q]) / part.sd
                if factor == "charge":
                    assert miss <= 2, (seed, name)
                else:
                    misses.append(miss)
            residual = line.parts["residual"]
            assert abs(residual.value) <= 2 * residual.sd, (seed, name)
            assert line.nominal + sum(p.value for p in line.parts.values()) == \
                pytest.approx(line.measured, abs=1e-9)
        eff = budget.lines["efficiency"]
        assert eff.measured < eff.nominal - 0.08         # a trial well short of the model
        for factor in ("spring", "damping"):
            assert abs(eff.parts[factor].value - truth.parts[factor][0]) <= 0.005
            assert eff.parts[factor].value < -0.02        # each costs efficiency
        worst.append(max(misses))
    worst = np.array(worst)
    assert np.sum(worst > 2) <= 1 and worst.max() <= 3, np.round(worst, 2)


@pytest.mark.slow
def test_a_trial_to_spec_has_parts_consistent_with_zero(blurred_trial, demonstrator):
    """The demonstrator rendered exactly to its spec: every part within 2 sd of zero; with a
    nominal charge in the spec, 2° short of the charge reached, the charge part is the spec
    model's own change between the two charges."""
    _, clips = blurred_trial
    kin, budget = budget_of(clips, demonstrator, 4)
    assert not budget.nominal_charge_given
    for name in BUDGET_QUANTITIES:
        for part_name, part in budget.lines[name].parts.items():
            assert abs(part.value) <= 2 * part.sd, (name, part_name)
    short = kin.charged_angle.value + math.radians(2.0)
    spec = demonstrator.replace(charged_angle_rad=short)
    fitted = fit(kin, spec)
    budget = loss_budget(spec, fitted, measured_values(kin, spec),
                         measured_charge_rad=kin.charged_angle.value,
                         measured_charge_sd_rad=kin.charged_angle.sd)
    assert budget.nominal_charge_given
    by_charge = model_parts(demonstrator, nominal_state(demonstrator, short),
                            nominal_state(demonstrator, fitted.charged_angle_rad))
    for q, name in enumerate(BUDGET_QUANTITIES):
        line = budget.lines[name]
        assert line.nominal == pytest.approx(by_charge.start[q], rel=1e-9)
        change = by_charge.end[q] - by_charge.start[q]
        assert abs(change) > 4 * line.parts["charge"].sd + 1e-12
        # the spring's and damping's parts are near zero, so the charge's is the change
        # (up to its share of their interaction)
        assert line.parts["charge"].value == pytest.approx(change, rel=0.05), name


@pytest.fixture(scope="module")
def charged_group(demonstrator):
    return charged_trials(demonstrator)


@pytest.mark.slow
def test_a_joint_fit_of_trials_at_several_charges_pins_the_natural_angle(charged_group,
                                                                         demonstrator):
    """One stroke leaves the natural angle to several degrees; five strokes from charges
    20–30° fitted together give it within 1°, and the stiffness within 1 %."""
    from pipeline.groupfit import joint_fit

    singles = [f for _, _, f in charged_group]
    assert min(math.degrees(f.natural_angle.sd) for f in singles) > 2.0
    group = joint_fit([data for _, data, _ in charged_group], demonstrator)
    assert group.success
    assert abs(math.degrees(group.natural_angle.value - demonstrator.natural_angle_rad)) <= 1.0
    assert group.stiffness_per_knee.value == pytest.approx(
        demonstrator.stiffness_per_knee_Nm_per_rad, rel=0.01)
    narrowed = min(f.natural_angle.sd for f in singles) / group.natural_angle.sd
    assert narrowed > 5
    for (motion, _, _), release in zip(charged_group, group.release_s):
        assert abs(release - motion.release_time_s) * 1000 <= 0.15
