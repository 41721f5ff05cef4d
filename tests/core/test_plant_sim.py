"""The plant driven through a trial: rigid limit, every sample solved, buckling, friction, backlash
(each on the numpy path and on the compiled kernels: ``plant_path``)."""

from __future__ import annotations

import numpy as np
import pytest

from snakecli.core import equilibrium as eqm
from snakecli.core.cables import CableModel
from snakecli.core.kinematics import forward_kinematics
from snakecli.core.plant import Plant
from snakecli.core.plant_model import PlantModel
from snakecli.core.plant_sim import plant_motion, summarize_plant
from snakecli.core.statics import statics
from snakecli.errors import Buckling
from tests.plant_fixtures import gravity_plant, plant_path, random_errors_plant  # noqa: F401 (a fixture)

pytestmark = pytest.mark.usefixtures("plant_path")


def _joint_path(seconds: float = 3.0, rate: float = 1e-3, amp: float = 0.25, seed: int = 3):
    """A smooth joint trajectory θ(t) within the limits, with its rate: (t, θ, θ̇)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds + 1e-12, rate)
    w = rng.uniform(0.3, 1.2, 24)
    ph = rng.uniform(0, 2 * np.pi, 24)
    a = amp * rng.uniform(0.3, 1.0, 24)
    th = a * (np.sin(w * t[:, None] + ph) - np.sin(ph))  # starts straight
    thd = a * w * np.cos(w * t[:, None] + ph)
    return t, th, thd


def _commands(robot, th, thd):
    cm = CableModel.of(robot.geometry, robot.cables)
    return cm.lengths(th) - cm.straight_lengths, np.einsum("mci,mi->mc", cm.jacobian(th), thd)


def test_stiff_cables_without_gravity_or_errors_give_the_rigid_result(robot):
    t, th, thd = _joint_path()
    delta, rate = _commands(robot, th, thd)
    tip_rigid = forward_kinematics(th, robot.geometry)[:, :3, 3]
    for t0 in (10.0, 45.0):  # (without pretension every cable sits on the edge of slack)
        mo = plant_motion(robot, Plant(stiffness=(1e9,) * 36, pretension=t0), t, delta, rate, coarse=np.arange(0, t.size, 150))
        assert np.linalg.norm(mo.tip - tip_rigid, axis=1).max() <= 1e-6
    # and the ideal plant (no stiffness at all) is the rigid inverse
    mo = plant_motion(robot, Plant(), t, delta, rate)
    assert mo.tension is None
    assert np.linalg.norm(mo.tip - tip_rigid, axis=1).max() <= 1e-6


def test_every_sample_is_an_equilibrium(robot, rng):
    """The interpolated-and-corrected samples are the equilibria a sample-by-sample continuation
    finds (the plant has slack cables and more than one stable branch here: the one connected to
    the previous pose is the quasi-static answer)."""
    plant = random_errors_plant(12, rng)
    t, th, thd = _joint_path(seconds=1.2, amp=0.2)
    delta, rate = _commands(robot, th, thd)
    mo = plant_motion(robot, plant, t, delta, rate, coarse=np.arange(0, t.size, 150))
    pm = PlantModel.of(robot, plant)
    ref = np.empty_like(th)
    x = mo.theta[0]
    for i in range(t.size):  # brute force: Newton at every sample from the previous one
        x = eqm.solve(pm, delta[i:i + 1], x[None]).theta[0]
        ref[i] = x
    np.testing.assert_allclose(mo.theta, ref, atol=1e-9)
    s = statics(pm, mo.theta, delta)
    step = np.linalg.solve(s.hessian, s.force[:, :, None])[:, :, 0]
    assert np.abs(step).max() < 1e-9
    np.testing.assert_allclose(mo.tension, s.tension, atol=1e-5)
    # the rates are those of the implicit function theorem (checked by differences of the poses):
    # exact at the coarse poses, within 1 % between them on this fast motion (H⁻¹ interpolated)
    pick = np.r_[1:t.size - 1:7]
    d = (mo.theta[pick + 1] - mo.theta[pick - 1]) / (t[pick + 1] - t[pick - 1])[:, None]
    kinks = np.any(mo.slack[pick + 1] != mo.slack[pick - 1], axis=1)
    assert np.abs(mo.theta_dot[pick][~kinks] - d[~kinks]).max() <= 1e-2 * np.abs(d).max()
    c = mo.coarse[1:-1]
    dc = (mo.theta[c + 1] - mo.theta[c - 1]) / (t[c + 1] - t[c - 1])[:, None]
    np.testing.assert_allclose(mo.theta_dot[c], dc, atol=1e-6)


def test_gravity_sags_the_tip_below_the_rigid_model(robot):
    t, th, thd = _joint_path(seconds=1.0, amp=0.1)
    delta, rate = _commands(robot, th, thd)
    mo = plant_motion(robot, gravity_plant(12, k=220.0, pretension=45.0), t, delta, rate)
    tip_rigid = forward_kinematics(th, robot.geometry)[:, :3, 3]
    dev = mo.tip - tip_rigid
    assert np.all(dev[:, 1] < -3.0) and np.all(dev[:, 1] > -5.0)  # ≈ 909/220 = 4.1 mm down (−y)
    s = summarize_plant(mo, tip_rigid)
    assert 3.0 < s["tip_deviation_from_rigid_mean_mm"] < 5.0
    assert s["min_tension_n"] > 0 and s["slack_events"] == 0
    assert s["peak_tension_n"] == pytest.approx(float(mo.tension.max()))


def test_a_soft_overtensioned_plant_buckles_and_says_where(robot):
    t, th, thd = _joint_path(seconds=0.5, amp=0.05)
    delta, rate = _commands(robot, th, thd)
    with pytest.raises(Buckling, match="sample 0"):
        plant_motion(robot, Plant(stiffness=(30.0,) * 36, pretension=45.0), t, delta, rate)


def test_a_pose_lost_to_slack_cables_is_not_settled_silently(robot):
    """Paying out every cable of section 1 by 5 mm: a slack, collapsed arm under gravity."""
    t = np.arange(0.0, 1.0 + 1e-12, 1e-3)
    ramp = np.clip(t / 0.5, 0, 1)[:, None]
    delta = np.zeros((t.size, 36))
    delta[:, :3] = 5.0 * ramp
    rate = np.gradient(delta, t, axis=0)
    with pytest.raises(Buckling):
        plant_motion(robot, gravity_plant(12, k=100.0, pretension=20.0), t, delta, rate, coarse=np.arange(0, t.size, 50))


def _there_and_back(robot, seconds=4.0):
    t = np.arange(0.0, seconds + 1e-12, 1e-3)
    s = np.sin(np.pi * t / seconds) ** 2  # 0 → 1 → 0
    th = np.zeros((t.size, 24))
    th[:, 0::2] = 0.15 * s[:, None]
    sd = np.pi / seconds * np.sin(2 * np.pi * t / seconds)
    thd = np.zeros_like(th)
    thd[:, 0::2] = 0.15 * sd[:, None]
    return t, th, thd


def test_friction_makes_the_pose_depend_on_the_way_there(robot):
    t, th, thd = _there_and_back(robot)
    delta, rate = _commands(robot, th, thd)
    i_up, i_down = int(0.25 * t.size), int(0.75 * t.size)  # the same command going and coming back
    np.testing.assert_allclose(delta[i_up], delta[i_down], atol=1e-9)
    base = gravity_plant(12, k=150.0, pretension=45.0)
    plain = plant_motion(robot, base, t, delta, rate, coarse=np.arange(0, t.size, 100))
    assert np.linalg.norm(plain.tip[i_up] - plain.tip[i_down]) < 1e-6
    from dataclasses import replace

    fr = replace(base, capstan_mu=0.1)
    a = plant_motion(robot, fr, t, delta, rate, coarse=np.arange(0, t.size, 100))
    b = plant_motion(robot, fr, t, delta, rate, coarse=np.arange(0, t.size, 100))
    np.testing.assert_array_equal(a.tip, b.tip)  # deterministic
    gap = np.linalg.norm(a.tip[i_up] - a.tip[i_down])
    assert gap > 0.05
    pm = PlantModel.of(robot, fr)
    s = statics(pm, a.theta[[i_up]], delta[[i_up]], direction=np.sign(-rate[[i_up]]) * (np.abs(rate[[i_up]]) > 1e-9))
    assert np.abs(s.force).max() < 1e-6 * np.abs(s.tension).max() * 19  # the balance with friction holds too


def test_backlash_is_a_play_of_the_given_width(robot):
    t, th, thd = _there_and_back(robot)
    delta, rate = _commands(robot, th, thd)
    b = np.radians(0.2)
    plain = plant_motion(robot, Plant(), t, delta, rate)
    play = plant_motion(robot, Plant(backlash=b), t, delta, rate)
    d = play.theta - plain.theta
    assert np.abs(d).max() <= b / 2 + 1e-12
    assert np.abs(d[:, 0]).max() == pytest.approx(b / 2, rel=1e-6)  # taken up in both directions
    top = int(0.5 * t.size)
    # just after the turn the output stands still until the input has come back by the width
    assert play.theta[top + 5, 0] == pytest.approx(play.theta[top, 0])


def test_a_first_sample_newton_cannot_reach_from_the_rigid_pose_is_reached_from_the_motors_zero(robot, monkeypatch):
    """When Newton from the rigid inverse of sample 0 gives up (a compensated plan's stretched first
    command on a plant unlike its model), the first equilibrium is reached from the motors' zero,
    the command stepped up: the same equilibrium as the direct solve, by a second route (the direct
    solve's failure is forced here; the homotopy's own solves are not touched)."""
    from snakecli.core import plant_sim
    from snakecli.errors import EquilibriumError

    plant = gravity_plant(12, k=150.0, pretension=45.0)
    t, th, thd = _joint_path(seconds=0.6, amp=0.2)
    th = th + 0.1  # the first pose already bent: a first command far from the motors' zero
    delta, rate = _commands(robot, th, thd)
    coarse = np.arange(0, t.size, 100)
    direct = plant_motion(robot, plant, t, delta, rate, coarse=coarse)

    real = plant_sim._solve
    calls = {"n": 0}

    def first_fails(pm, kn, d, theta0, direction=None):
        calls["n"] += 1
        if calls["n"] == 1:
            raise EquilibriumError("the plant's equilibrium did not converge in 60 Newton iterations", sample=0)
        return real(pm, kn, d, theta0, direction)

    monkeypatch.setattr(plant_sim, "_solve", first_fails)
    via_zero = plant_motion(robot, plant, t, delta, rate, coarse=coarse)
    assert calls["n"] > 2  # the homotopy ran
    np.testing.assert_allclose(via_zero.theta, direct.theta, atol=1e-9)
    np.testing.assert_allclose(via_zero.tension, direct.tension, atol=1e-5)
    # and at sample 0 the forces balance (the plant's own statics, not the solver's residual)
    pm = PlantModel.of(robot, plant)
    st = statics(pm, via_zero.theta[:1], delta[:1])
    assert np.abs(st.force).max() < 1e-6 * np.abs(st.tension).max() * 100
