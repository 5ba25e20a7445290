"""The batched sweep simulator against the scipy linkage model."""

import math

import numpy as np
import pytest

from pipeline.model.batched import NO_TAKEOFF_REASONS, simulate_batch, stack_linkages
from pipeline.model.linkage import Linkage, simulate
from pipeline.robot import Masses, Payload


def random_designs(demonstrator, n, seed):
    rng = np.random.default_rng(seed)
    designs, angles = [], []
    for _ in range(n):
        masses = Masses(*rng.uniform(0.0, 0.15, 5))
        designs.append(demonstrator.replace(
            masses_kg=masses,
            payload_kg=Payload(*rng.uniform(0.0, 0.1, 3) * (rng.random() < 0.3)),
            segment_length_m=float(rng.uniform(0.05, 0.3)),
            stiffness_per_knee_Nm_per_rad=float(np.exp(rng.uniform(np.log(0.005), np.log(5)))),
            natural_angle_rad=math.radians(rng.uniform(110.0, 180.0)),
            damping_per_knee_Nms_per_rad=float(rng.uniform(0.0, 0.003) * (rng.random() < 0.5))))
        angles.append(math.radians(rng.uniform(10.0, 70.0)))
    return designs, np.array(angles)


def edge_designs(demonstrator):
    """Massless legs: all at the body, body and foot, body and knees, all at the foot."""
    m = demonstrator.total_mass_kg
    out = []
    for body, knees, foot in ((1.0, 0, 0), (0.6, 0, 0.4), (0.5, 0.5, 0), (0.1, 0, 0.9),
                              (0.0, 0, 1.0)):
        out.append(demonstrator.replace(masses_kg=Masses(body * m, 0.0, knees * m, 0.0,
                                                         foot * m)))
    return out


def test_batched_agrees_with_scipy_on_random_designs(demonstrator):
    designs, angles = random_designs(demonstrator, 150, seed=3)
    designs += edge_designs(demonstrator)
    angles = np.concatenate([angles, np.full(5, math.radians(25.0))])
    batch = simulate_batch(stack_linkages(designs), angles)
    took_off = 0
    for i, (spec, angle) in enumerate(zip(designs, angles)):
        ref = simulate(spec, charged_angle_rad=float(angle))
        assert batch.took_off[i] == ref.took_off, (i, ref.reason)
        if not ref.took_off:
            # the same reason (the texts of the batch are the scipy model's, without details)
            assert ref.reason.startswith(NO_TAKEOFF_REASONS[int(batch.reason_code[i])]), \
                (ref.reason, batch.reason_code[i])
            assert batch.efficiency[i] == 0.0
            continue
        took_off += 1
        to = ref.takeoff
        assert batch.com_vy_mps[i] == pytest.approx(to.com_vy_mps, rel=1e-4)
        assert batch.efficiency[i] == pytest.approx(to.efficiency, rel=1e-4)
        assert batch.time_s[i] == pytest.approx(to.time_s, rel=1e-4)
        assert batch.classification[i] == to.classification
        for key, value in to.energy.fractions(to.stored_energy_J).items():
            column = {"gpe": "gpe_J", "ke_y_com": "ke_y_com_J", "epe_residual": "epe_J",
                      "ke_x": "ke_x_J", "ke_y_relative": "ke_y_rel_J", "ke_rot": "ke_rot_J",
                      "dissipated": "dissipated_J"}[key]
            assert batch.energy_fractions[column][i] == pytest.approx(value, abs=1e-6)
    assert 60 <= took_off < len(designs)   # both kinds are in the sample


def test_batch_shape_broadcasting_and_table(demonstrator):
    lk = Linkage.from_spec(demonstrator)
    k = np.array([0.5, 0.7, 1.0])
    batch = simulate_batch(Linkage(**{**lk.__dict__, "stiffness_per_knee": k}),
                           math.radians(25.0))
    assert len(batch) == 3 and batch.took_off.all()
    assert np.all(np.diff(batch.com_vy_mps) > 0)        # stiffer springs launch faster
    table = batch.frame()
    assert {"efficiency", "com_vertical_velocity_mps", "takeoff_knee_angle_deg",
            "fraction_ke_y_com", "reason"} <= set(table.columns)
    ref = simulate(demonstrator, charged_angle_rad=math.radians(25.0)).takeoff
    assert table["takeoff_knee_angle_deg"][1] == pytest.approx(ref.knee_angle_deg, abs=1e-4)
    with pytest.raises(ValueError, match="charged angles"):
        simulate_batch(lk, 0.0)
