"""The compiled plant kernels (``snakecli.core.kernels.plant``) against their oracle, the numpy code.

Statics (tensions, taut set, force, Hessian, response), Newton solves (poses, tensions, slack,
eigenvalues, iterations, the errors) and whole plant runs (joints, rates, tip, tensions, slack
counts, every solver decision, buckling reports) on plants with gravity, elasticity, geometric
errors and zero offsets, friction, backlash, slack cables, buckling and the least-squares stand-in
for inextensible cables. Tolerances: the two paths sum the same terms in a different order, and
every solve stops at a step of 1e-10 rad (chord) or 1e-11 rad (Newton), so poses agree to
TOL_THETA, tensions (k ≈ 200 N/mm times the length's rounding) to TOL_TENSION.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from snakecli.core import equilibrium as eqm
from snakecli.core import kernels
from snakecli.core import plant_sim
from snakecli.core.cables import CableModel
from snakecli.core.plant import Plant
from snakecli.core.plant_model import PlantModel
from snakecli.core.plant_sim import plant_motion, summarize_plant
from snakecli.core.statics import statics
from snakecli.errors import Buckling, EquilibriumError
from tests.plant_fixtures import gravity_plant, random_errors_plant

TOL_THETA = 1e-11  # rad
TOL_RATE = 1e-9  # rad/s
TOL_TIP = 1e-9  # mm (a 1.2 m arm: 1e-11 rad × 1,200 mm, and more for the rates)
TOL_TENSION = 1e-7  # N


@pytest.fixture(scope="module", autouse=True)
def _kernels_on():
    if kernels.compiled("plant", "newton") is None:
        pytest.skip(f"the compiled kernels are off: {kernels.status()['reason']}")


def _joint_path(seconds: float, amp: float, seed: int, rate: float = 1e-3):
    """A smooth joint trajectory from the straight pose with its rate: (t, θ, θ̇)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds + 1e-12, rate)
    w = rng.uniform(0.3, 1.2, 24)
    ph = rng.uniform(0, 2 * np.pi, 24)
    a = amp * rng.uniform(0.3, 1.0, 24)
    return t, a * (np.sin(w * t[:, None] + ph) - np.sin(ph)), a * w * np.cos(w * t[:, None] + ph)


def _there_and_back(seconds: float = 2.0):
    t = np.arange(0.0, seconds + 1e-12, 1e-3)
    s = np.sin(np.pi * t / seconds) ** 2
    th = np.zeros((t.size, 24))
    th[:, 0::2] = 0.15 * s[:, None]
    th[:, 3::4] = -0.1 * s[:, None]
    thd = np.gradient(th, t, axis=0)
    return t, th, thd


def _commands(robot, th, thd):
    cm = CableModel.of(robot.geometry, robot.cables)
    return cm.lengths(th) - cm.straight_lengths, np.einsum("mci,mi->mc", cm.jacobian(th), thd)


def _same_motion(robot, plant, t, delta, rate, **kw):
    """Both paths on one input: everything the plant reports agrees; returns the numpy motion."""
    a = plant_motion(robot, plant, t, delta, rate, compiled=False, **kw)
    b = plant_motion(robot, plant, t, delta, rate, compiled=True, **kw)
    assert b.info.get("compiled", True) and not a.info.get("compiled", False)
    np.testing.assert_allclose(b.theta, a.theta, rtol=0, atol=TOL_THETA)
    np.testing.assert_allclose(b.theta_dot, a.theta_dot, rtol=0, atol=TOL_RATE)
    np.testing.assert_allclose(b.tip, a.tip, rtol=0, atol=TOL_TIP)
    np.testing.assert_allclose(b.tip_velocity, a.tip_velocity, rtol=0, atol=TOL_TIP)
    if a.tension is None:
        assert b.tension is None
    else:
        np.testing.assert_allclose(b.tension, a.tension, rtol=0, atol=TOL_TENSION)
    np.testing.assert_array_equal(b.slack, a.slack)
    np.testing.assert_array_equal(b.coarse, a.coarse)
    np.testing.assert_allclose(b.coarse_min_eigenvalue, a.coarse_min_eigenvalue, rtol=1e-9)
    info = lambda mo: {k: v for k, v in mo.info.items() if k != "compiled"}  # noqa: E731
    assert info(b) == info(a)  # the same coarse solves, chord evaluations, fallbacks, checks and repairs
    sa, sb = summarize_plant(a), summarize_plant(b)
    for key in ("slack_events", "slack_samples", "slack_cables", "peak_tension_sample", "peak_tension_cable",
                "min_tension_sample", "min_tension_cable"):
        assert sb.get(key) == sa.get(key), key
    return a


# -- statics ----------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("kind", ["gravity", "friction", "least squares"])
def test_statics_with_the_hessian_are_the_numpy_ones(robot, seed, kind):
    rng = np.random.default_rng(seed)
    plant = random_errors_plant(12, rng)
    if kind == "friction":
        plant = replace(plant, capstan_mu=float(rng.uniform(0.02, 0.15)))
    pm = PlantModel.least_squares_of(robot, plant) if kind == "least squares" else PlantModel.of(robot, plant)
    th = rng.uniform(-0.2, 0.2, (40, 24))
    cm = CableModel.of(robot.geometry, robot.cables)
    delta = cm.lengths(th + rng.normal(0, 0.01, th.shape)) - cm.straight_lengths  # off balance, some slack
    delta[:5, :3] += 3.0  # section 1 paid out: slack cables
    dirs = np.sign(rng.normal(size=delta.shape)) if pm.mu > 0 else None
    rate = rng.normal(0, 2.0, delta.shape)
    a = statics(pm, th, delta, direction=dirs, hessian=True, rate=rate)
    kn = plant_sim._compiled_for(pm, True, th.shape[0])
    b = plant_sim._hessian_statics(pm, kn, th, delta, dirs, rate)
    if kind != "least squares":
        assert np.any(~a.taut)  # the slack case is covered
    np.testing.assert_array_equal(b.taut, a.taut)
    scale = np.abs(a.hessian).max()
    np.testing.assert_allclose(b.tension, a.tension, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.force, a.force, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(b.hessian, a.hessian, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(b.response, a.response, rtol=0, atol=1e-12 * np.abs(a.response).max())


# -- Newton -----------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [3, 4, 5])
@pytest.mark.parametrize("mu", [0.0, 0.1])
def test_newton_solves_are_the_numpy_ones(robot, seed, mu):
    rng = np.random.default_rng(seed)
    pm = PlantModel.of(robot, random_errors_plant(12, rng, capstan_mu=mu))
    cm = CableModel.of(robot.geometry, robot.cables)
    th = rng.uniform(-0.15, 0.15, (12, 24))
    delta = cm.lengths(th) - cm.straight_lengths
    dirs = np.sign(rng.normal(size=delta.shape)) if mu else None
    a = eqm.solve(pm, delta, th, direction=dirs)
    b = eqm.solve(pm, delta, th, direction=dirs, compiled=True)
    assert np.any(a.slack)  # rigidly commanded bent poses: some cables go slack
    np.testing.assert_allclose(b.theta, a.theta, rtol=0, atol=TOL_THETA)
    np.testing.assert_allclose(b.tension, a.tension, rtol=0, atol=TOL_TENSION)
    np.testing.assert_allclose(b.force, a.force, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(b.slack, a.slack)
    np.testing.assert_array_equal(b.iterations, a.iterations)
    np.testing.assert_allclose(b.min_eigenvalue, a.min_eigenvalue, rtol=1e-9)
    np.testing.assert_allclose(b.max_eigenvalue, a.max_eigenvalue, rtol=1e-9)
    np.testing.assert_allclose(b.excursion, a.excursion, rtol=0, atol=TOL_THETA)


def test_newton_failures_are_reported_alike(robot, rng):
    pm = PlantModel.of(robot, random_errors_plant(12, rng))
    cm = CableModel.of(robot.geometry, robot.cables)
    th = rng.uniform(-0.1, 0.1, (3, 24))
    delta = cm.lengths(th) - cm.straight_lengths
    for kwargs, bad in (({"max_iterations": 1}, None), ({}, 1)):
        d = delta.copy()
        if bad is not None:
            d[bad, 4] = np.nan  # non-finite forces
        errors = []
        for compiled in (False, True):
            with pytest.raises(EquilibriumError) as exc:
                eqm.solve(pm, d, th, compiled=compiled, **kwargs)
            errors.append((str(exc.value), exc.value.sample))
        assert errors[0] == errors[1]


# -- whole runs ---------------------------------------------------------------------------------


@pytest.mark.parametrize("seed, amp, path", [(11, 0.25, 3), (12, 0.1, 12), (13, 0.1, 13)])
def test_runs_on_random_plants_are_the_numpy_ones(robot, seed, amp, path):
    """Gravity (horizontal mount), elasticity, pitch / tool / zero-offset errors; on the wide
    motion (0.25 rad) cables go slack, samples fall back to the full Newton method and get their
    own stability checks."""
    plant = random_errors_plant(12, np.random.default_rng(seed))
    t, th, thd = _joint_path(1.2, amp, path)
    delta, rate = _commands(robot, th, thd)
    mo = _same_motion(robot, plant, t, delta, rate, coarse=np.arange(0, t.size, 150))
    if amp > 0.2:
        assert mo.slack.any() and mo.info["fallback_samples"] > 0 and mo.info["slack_change_checks"] > 0


def test_runs_with_friction_and_backlash_are_the_numpy_ones(robot, rng):
    t, th, thd = _there_and_back()
    delta, rate = _commands(robot, th, thd)
    plant = random_errors_plant(12, rng, capstan_mu=0.08, backlash=float(np.radians(0.2)))
    mo = _same_motion(robot, plant, t, delta, rate, coarse=np.arange(0, t.size, 100))
    assert mo.info["model"] == "elastic"


def test_the_rigid_plants_are_the_numpy_ones(robot, rng):
    """Inextensible cables: the rigid inverse (the tip kernel), and with zero offsets the
    least-squares equilibrium of bilateral unit springs."""
    t, th, thd = _joint_path(0.6, 0.1, 5)
    delta, rate = _commands(robot, th, thd)
    assert _same_motion(robot, Plant(), t, delta, rate).info["model"] == "rigid"
    offsets = Plant(zero_offset=tuple(rng.normal(0, 0.05, 36)), pitch_error=tuple(rng.normal(0, 0.2, 11)))
    assert _same_motion(robot, offsets, t, delta, rate, coarse=np.arange(0, t.size, 100)).info["model"] == \
        "rigid (least squares)"


def _buckling(robot, plant, t, delta, rate, **kw) -> list[tuple[str, int | None]]:
    out = []
    for compiled in (False, True):
        with pytest.raises(Buckling) as exc:
            plant_motion(robot, plant, t, delta, rate, compiled=compiled, **kw)
        out.append((str(exc.value), exc.value.sample))
    return out


def test_buckling_is_reported_alike(robot):
    """A soft, over-tensioned plant at the straight pose, and a section whose cables are all paid
    out (slack, collapsed under gravity): the same message, sample and eigenvalue on both paths."""
    t, th, thd = _joint_path(0.5, 0.05, 3)
    delta, rate = _commands(robot, th, thd)
    a, b = _buckling(robot, Plant(stiffness=(30.0,) * 36, pretension=45.0), t, delta, rate)
    assert a == b and a[1] == 0
    t = np.arange(0.0, 1.0 + 1e-12, 1e-3)
    delta = np.zeros((t.size, 36))
    delta[:, :3] = 5.0 * np.clip(t / 0.5, 0, 1)[:, None]
    rate = np.gradient(delta, t, axis=0)
    a, b = _buckling(robot, gravity_plant(12, k=100.0, pretension=20.0), t, delta, rate, coarse=np.arange(0, t.size, 50))
    assert a == b and "slack cables" in a[0]


def test_compiled_true_without_kernels_is_an_error_and_none_falls_back(robot, monkeypatch):
    t, th, thd = _joint_path(0.3, 0.05, 1)
    delta, rate = _commands(robot, th, thd)
    plant = gravity_plant(12)
    monkeypatch.setattr(kernels, "compiled", lambda module, name: None)
    with pytest.raises(RuntimeError, match="kernels are off"):
        plant_motion(robot, plant, t, delta, rate, compiled=True)
    monkeypatch.setattr(kernels, "worth", lambda seconds: True)
    assert plant_motion(robot, plant, t, delta, rate).info["compiled"] is False
