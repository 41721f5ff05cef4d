"""Calibration: the identification model's Jacobian, hold averaging, and fits on random plants."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from snakecli.core.cables import CableModel
from snakecli.core.calibration_fit import fit_plant, hold_means
from snakecli.core.calibration_plan import calibration_plan, choose_poses
from snakecli.core.identification import IdentificationModel
from snakecli.core.plant import Plant
from snakecli.core.plant_random import random_plant
from snakecli.core.plant_sim import cable_displacements
from snakecli.core.tracker_sim import simulate_tracker
from snakecli.errors import InputError
from tests.plant_fixtures import hold_tip_path


def test_identification_jacobian_matches_finite_differences(robot, rng):
    prior = random_plant(robot, 77).known
    cm = CableModel.of(robot.geometry, robot.cables)
    poses = rng.uniform(-0.15, 0.15, (5, 24))
    model = IdentificationModel(robot, prior, cm.lengths(poses) - cm.straight_lengths, np.array([0, 0, 0, 1, 1]))
    phi = model.initial() + rng.normal(0, 0.01, model.layout.size)
    phi[model.layout.compliance] = 1.1
    _pred, J = model.jacobian(phi)
    for j in range(model.layout.size):
        h = 1e-3 if "pretension" in model.layout.names[j] else 1e-5
        e = np.zeros_like(phi)
        e[j] = h
        d = (model.predict(phi + e) - model.predict(phi - e)) / (2 * h)
        assert np.abs(J[:, :, j] - d).max() <= 1e-5 * max(np.abs(d).max(), 1e-3), model.layout.names[j]


def test_hold_means_drop_the_settling_part_and_outliers():
    rng = np.random.default_rng(3)
    t = np.arange(0, 10, 1 / 15)
    p = np.zeros((t.size, 3))
    p[t < 1.0] = 5.0  # still settling at the start of the hold
    p += rng.normal(0, 0.01, p.shape)
    p[40] += 3.0  # a bumped point
    hm = hold_means(t, p, np.ones(t.size, bool), [(0.0, 4.0), (9.8, 10.0)])
    assert hm.hold.tolist() == [0]  # the second hold has too few points
    assert hm.outliers[0] == 1
    np.testing.assert_allclose(hm.mean[0], 0.0, atol=0.01)
    assert hm.sem[0] == pytest.approx(0.01 / np.sqrt(hm.points[0]), rel=0.3)


def _calibration_data(robot, truth, prior, *, poses=40, seed=1, rec_seed=5, tracker=None):
    """(delta, hold means, chosen poses); ``tracker``, a dict, gets the simulated recording's true
    tracker_from_robot under ``"frame"``."""
    fast = replace(robot, limits=replace(robot.limits, v_max=50.0, a_max=25.0, j_max=50.0))
    ps = choose_poses(fast, prior, poses, seed)
    plan, holds = calibration_plan(fast, ps.poses, 2.0)
    t, tip = hold_tip_path(plan, holds, fast, truth)
    rec = simulate_tracker(t, tip, seed=rec_seed)
    if tracker is not None:
        tracker["frame"] = rec.tracker_from_robot
    idx = np.searchsorted(plan.t, [a + 1e-9 for a, _b in holds])
    delta = cable_displacements(plan.motor_position[idx], robot.actuation)
    return delta, hold_means(rec.t, rec.position, np.ones(rec.t.size, bool), holds), ps


@pytest.mark.parametrize("seed", [4242, 9001])
def test_calibration_recovers_a_random_plant(robot, seed):
    drawn = random_plant(robot, seed)
    truth, prior = drawn.truth, drawn.known
    tracker: dict = {}
    delta, hm, ps = _calibration_data(robot, truth, prior, seed=seed, tracker=tracker)
    assert ps.condition < 1e4
    res = fit_plant(robot, prior, delta, [hm])
    P = {p.name: p for p in res.parameters}
    k_ratio = np.array(truth.stiffness) / np.array(prior.stiffness)
    k_est = 1.0 / P["compliance scale"].value
    assert k_est == pytest.approx(k_ratio[0], rel=0.05)  # stiffness within 5 %
    np.testing.assert_allclose(np.array(res.plant.stiffness), np.array(truth.stiffness), rtol=0.05)
    # pitch and tool errors within their reported uncertainty: every one within 3σ, and the
    # normalised errors (value − truth)/σ of all 14 have an RMS of about 1 (σ neither too small
    # nor padded: a σ twice too large would give ≈ 0.5, one twice too small ≈ 2)
    z = []
    for i, e in enumerate(truth.pitch_error):
        p = P[f"pitch error, joint {i + 1} to {i + 2}"]
        assert abs(p.value - e) <= 3 * p.sigma, p
        z.append((p.value - e) / p.sigma)
    for a, e in zip("xyz", truth.tool_offset_error):
        p = P[f"tool offset error {a}"]
        assert abs(p.value - e) <= 3 * p.sigma, p
        z.append((p.value - e) / p.sigma)
    assert 0.4 <= np.sqrt(np.mean(np.square(z))) <= 1.6, z
    rms_before = np.sqrt(np.mean(res.residual_before ** 2))
    rms_after = np.sqrt(np.mean(res.residual_after ** 2))
    assert rms_before > 0.5 and rms_after < 0.02  # most of a millimetre before, the tracker's noise after
    assert not res.rigid
    # the tracker-to-robot frame, fitted with the plant, is the simulated tracker's true pose within
    # its reported uncertainty (every rotation-vector and translation component within 3σ)
    assert_frame_within_sigma(res.frames[0], tracker["frame"], [P[f"frame 1 rotation {a}"].sigma for a in "xyz"],
                              [P[f"frame 1 translation {a}"].sigma for a in "xyz"])


def assert_frame_within_sigma(fitted, true, sigma_rotvec, sigma_t, k: float = 3.0):
    """A fitted tracker_from_robot (R, t) against the true one (a Rigid), component by component
    in the fit's own parameters (rotation vector rad, translation mm) within k σ; the σ are no
    padding either (each below 5 mrad and 0.5 mm: the frame is measured, not assumed)."""
    from scipy.spatial.transform import Rotation

    R, t = fitted
    rv = Rotation.from_matrix(R).as_rotvec()
    rv_true = Rotation.from_matrix(true.rotation).as_rotvec()
    angle = np.linalg.norm(rv_true)
    if angle > 0 and np.linalg.norm(rv - rv_true) > 1.0:  # the same rotation written the other way round π
        rv_true = rv_true * (1.0 - 2.0 * np.pi / angle)
    s_rv, s_t = np.asarray(sigma_rotvec), np.asarray(sigma_t)
    assert np.all(s_rv < 5e-3) and np.all(s_t < 0.5), (s_rv, s_t)
    assert np.all(np.abs(rv - rv_true) <= k * s_rv), ((rv - rv_true) / s_rv)
    assert np.all(np.abs(t - true.translation) <= k * s_t), ((t - true.translation) / s_t)


def test_a_pure_geometry_plant_gets_no_elasticity(robot, rng):
    drawn = random_plant(robot, 31337)
    # inextensible cables whose lengths fit (no zero offsets), built with pitch and tool errors
    truth = replace(drawn.truth, stiffness=(), pretension=0.0, zero_offset=())
    delta, hm, _ps = _calibration_data(robot, truth, drawn.known, poses=30)
    res = fit_plant(robot, drawn.known, delta, [hm])
    c = next(p for p in res.parameters if p.name == "compliance scale")
    assert c.value - 2 * c.sigma <= 0.0 and res.rigid  # not significantly elastic
    assert res.plant.stiffness == () and not res.plant.elastic
    for i, e in enumerate(truth.pitch_error):
        p = next(q for q in res.parameters if q.name == f"pitch error, joint {i + 1} to {i + 2}")
        assert abs(p.value - e) <= 3 * p.sigma + 1e-3


def test_too_few_holds_are_refused(robot):
    drawn = random_plant(robot, 5)
    delta, hm, _ps = _calibration_data(robot, drawn.truth, drawn.known, poses=12)
    with pytest.raises(InputError, match=r"only 12 usable holds \(need at least \d+"):
        fit_plant(robot, drawn.known, delta, [hm])


def test_rigid_prior_fits_the_geometry_only(robot):
    truth = Plant(pitch_error=tuple(np.linspace(-0.2, 0.2, 11)), tool_offset_error=(0.5, -0.3, 0.8),
                  zero_offset=tuple(np.random.default_rng(1).normal(0, 0.1, 36)))
    delta, hm, _ps = _calibration_data(robot, truth, None, poses=30)
    res = fit_plant(robot, None, delta, [hm])
    assert "compliance scale" not in {p.name for p in res.parameters}
    assert np.sqrt(np.mean(res.residual_after ** 2)) < 0.02
    P = {p.name: p for p in res.parameters}
    assert abs(P["tool offset error z"].value - 0.8) <= 3 * P["tool offset error z"].sigma


def test_a_one_sided_approach_gives_every_hold_the_same_friction_state(robot):
    """With --approach-deg every cable's last motion before each hold has the same sign at every
    hold (the plant's friction state, from the plan's own motor records by the plant's rule),
    straight moves leave them mixed."""
    from snakecli.core.calibration_plan import one_sided_approach
    from snakecli.core.plant_model import friction_directions

    fast = replace(robot, limits=replace(robot.limits, v_max=50.0, a_max=25.0, j_max=50.0))
    ps = choose_poses(fast, random_plant(robot, 11).known, 12, 3)
    states = {}
    for name, approach in (("direct", None), ("one side", one_sided_approach(fast, ps.poses, np.radians(0.5)))):
        plan, holds = calibration_plan(fast, ps.poses, 2.0, approach=approach)
        rate = cable_displacements(plan.motor_velocity.astype(float) * robot.actuation.counts_per_turn / 60.0,
                                   robot.actuation)
        state = friction_directions(rate)
        idx = np.searchsorted(plan.t, [a + 1e-9 for a, _b in holds])
        states[name] = state[idx]
        # the holds themselves are where they were
        np.testing.assert_allclose(plan.joint_angle[idx], ps.poses, atol=1e-12)
    assert np.all(states["one side"] == states["one side"][0]) and np.all(states["one side"] != 0)
    assert not np.all(states["direct"] == states["direct"][0])
