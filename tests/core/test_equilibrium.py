"""Equilibrium of the elastic plant: the design figures, an independent minimiser, buckling."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import minimize

from snakecli.core import equilibrium as eqm
from snakecli.core import plant_kinematics as pk
from snakecli.core.cables import CableModel
from snakecli.core.kinematics import forward_kinematics, joint_centres
from snakecli.core.plant import Plant
from snakecli.core.plant_model import PlantModel
from snakecli.core.so3 import rot_x, rot_y
from snakecli.core.statics import statics
from snakecli.errors import Buckling
from tests.plant_fixtures import HORIZONTAL, gravity_plant, plant_path, small_robot  # noqa: F401 (a fixture)

pytestmark = pytest.mark.usefixtures("plant_path")  # every solve on the numpy path and on the compiled kernel


def _hessian_at_straight(robot, k, t0):
    pm = PlantModel.of(robot, Plant(stiffness=(float(k),) * 36, pretension=float(t0)))
    s = statics(pm, np.zeros((1, 24)), np.zeros((1, 36)))
    return s.force[0], np.linalg.eigvalsh(s.hessian[0])


def _uniform(robot):
    """The robot with joint 1's proximal holes like every other joint's (the design's figures)."""
    return replace(robot, geometry=replace(robot.geometry, first_proximal_hole_offset=None))


def test_design_buckling_figures_of_the_straight_pose(robot):
    """k = 30 N/mm with T₀ = 45 N: eigenvalue ≈ −1,700 N·mm/rad²; k = 60, T₀ = 35: ≈ +4,100 (every
    joint's proximal holes at d₁; the prototype's flange holes of joint 1 soften it further, see
    test_pretension_softens_each_crossing_by_its_concavity)."""
    robot = _uniform(robot)
    F, lam = _hessian_at_straight(robot, 30, 45)
    assert np.abs(F).max() < 1e-8  # the straight pose is an equilibrium by symmetry
    assert lam[0] == pytest.approx(-1700, rel=0.01)
    F, lam = _hessian_at_straight(robot, 60, 35)
    assert lam[0] == pytest.approx(4100, rel=0.01)


def test_pretension_softens_each_crossing_by_its_concavity(robot):
    """ℓ'' = −d₁ᵢd₂/(d₁ᵢ+d₂) at the straight pose: H(T₀) = H(0) − T₀·(d₁ᵢd₂/(d₁ᵢ+d₂))·(crossings of joint i),
    with joint 1's own proximal offset d₁₁ (its holes in the flange)."""
    pm0 = PlantModel.of(robot, Plant(stiffness=(100.0,) * 36, pretension=1.0))
    pm1 = PlantModel.of(robot, Plant(stiffness=(100.0,) * 36, pretension=41.0))
    H0 = statics(pm0, np.zeros((1, 24)), np.zeros((1, 36))).hessian[0]
    H1 = statics(pm1, np.zeros((1, 24)), np.zeros((1, 36))).hessian[0]
    g = robot.geometry
    d1 = np.repeat(g.proximal_offsets, 2)  # per joint angle
    curv = d1 * g.distal_hole_offset / (d1 + g.distal_hole_offset)
    assert curv[2] == pytest.approx(4.5, abs=0.05)
    assert g.proximal_offsets[0] == pytest.approx(13.57)  # the prototype's flange holes
    assert curv[0] == pytest.approx(13.57 / 2, abs=1e-9)
    crossings = 3 * (12 - np.repeat(np.arange(12), 2))  # cables crossing joint i
    np.testing.assert_allclose(np.diag(H1 - H0), -40.0 * curv * crossings, rtol=1e-9)


def test_unstable_straight_pose_is_reported_as_buckling(robot):
    robot = _uniform(robot)
    pm = PlantModel.of(robot, Plant(stiffness=(30.0,) * 36, pretension=45.0))
    eq = eqm.solve(pm, np.zeros((1, 36)), np.zeros((1, 24)))
    with pytest.raises(Buckling, match="buckles at sample 0") as exc:
        eqm.require_stable(eq)
    assert exc.value.eigenvalue == pytest.approx(-1700, rel=0.01)
    stable = eqm.solve(PlantModel.of(robot, Plant(stiffness=(60.0,) * 36, pretension=35.0)), np.zeros((1, 36)), np.zeros((1, 24)))
    eqm.require_stable(stable)


def _linear_sag(robot, k):
    """Closed form: straight pose, linear cable model ∂ℓ/∂α = −r cos δ, ∂ℓ/∂β = r sin δ, horizontal mount."""
    g, r, n = robot.geometry, robot.cables.radius, robot.geometry.sections
    ang = robot.cables.hole_angles(n)
    J = np.zeros((3 * n, 2 * n))
    for c in range(3 * n):
        for i in range(c // 3 + 1):
            J[c, 2 * i], J[c, 2 * i + 1] = -r * np.cos(ang[c]), r * np.sin(ang[c])
    z = g.joint_z
    tip_z = z[-1] + g.tool_offset
    masses = [(0.062, z[i] + 47.7) for i in range(n)] + [(0.05, tip_z)]
    tau = np.zeros(2 * n)
    for i in range(n):
        tau[2 * i + 1] = 9.81 * sum(m * (zz - z[i]) for m, zz in masses if zz > z[i])
    dth = np.linalg.solve(k * J.T @ J, tau)
    return sum(dth[2 * i + 1] * (tip_z - z[i]) for i in range(n))


@pytest.mark.parametrize("k", [200.0, 2000.0])
def test_tip_sag_on_the_horizontal_mount(robot, k):
    """Sag ≈ 909/k mm, the closed form of the linearised model (a rougher estimate said ≈ 830/k)."""
    pm = PlantModel.of(robot, gravity_plant(12, k=k, pretension=45.0))  # every cable stays taut
    eq = eqm.solve(pm, np.zeros((1, 36)), np.zeros((1, 24)))
    eqm.require_stable(eq)
    tip = pk.frames(pm, eq.theta).tool[0]
    sag = -tip[1]
    closed = _linear_sag(robot, k)
    assert closed * k == pytest.approx(908.5, abs=1.0)
    assert np.all(eq.tension > 0)
    assert sag == pytest.approx(closed, rel=0.02 if k < 1000 else 0.005)


def test_force_balance_at_the_equilibrium(robot, rng):
    from tests.plant_fixtures import random_errors_plant

    pm = PlantModel.of(robot, random_errors_plant(12, rng))
    th0 = rng.uniform(-0.2, 0.2, (6, 24))
    cm = CableModel.of(robot.geometry, robot.cables)
    delta = cm.lengths(th0) - cm.straight_lengths
    eq = eqm.solve(pm, delta, th0)
    eqm.require_stable(eq)
    s = statics(pm, eq.theta, delta)
    # the residual is what one more Newton step would remove: below the step tolerance
    step = np.linalg.solve(s.hessian, s.force[:, :, None])[:, :, 0]
    assert np.abs(step).max() < 1e-10
    scale = np.abs(s.tension).max() * robot.cables.radius
    assert np.abs(s.force).max() < 1e-9 * scale


def _energy_by_hand(robot, plant, theta, delta):
    """E(θ) written from the library's cable lengths and forward kinematics (no shared statics code)."""
    g = robot.geometry
    cm = CableModel.of(g, robot.cables)
    k = np.asarray(plant.stiffness)
    x = cm.lengths(theta) - cm.straight_lengths - plant.zero_offsets(g.sections) - delta
    T = np.maximum(0.0, plant.pretension + k * x)
    E = np.sum(T * T / (2 * k))
    if plant.section_mass:
        pts = joint_centres(theta, g)
        R = np.eye(3)
        for i in range(g.sections):
            R = R @ rot_y(theta[2 * i]) @ rot_x(theta[2 * i + 1])
            E -= 1e-3 * plant.section_mass[i] * np.dot(plant.gravity, pts[i] + plant.section_com[i] * R[:, 2])
        E -= 1e-3 * plant.tip_mass * np.dot(plant.gravity, forward_kinematics(theta, g)[:3, 3])
    return E


@pytest.mark.parametrize("sections", [1, 2])
@pytest.mark.parametrize("mount", [HORIZONTAL, (0.0, 0.0, -9810.0)])
def test_equilibrium_matches_a_generic_minimiser(sections, mount, rng):
    robot = small_robot(sections)
    n = sections
    plant = gravity_plant(n, k=40.0, pretension=20.0, g=mount, zero_offset=tuple(rng.normal(0, 0.1, 3 * n)))
    pm = PlantModel.of(robot, plant)
    delta = rng.normal(0, 0.3, 3 * n)
    eq = eqm.solve(pm, delta[None], np.zeros((1, 2 * n)))
    eqm.require_stable(eq)
    res = minimize(lambda x: _energy_by_hand(robot, plant, x, delta), np.zeros(2 * n), method="BFGS",
                   options={"gtol": 1e-10})
    np.testing.assert_allclose(eq.theta[0], res.x, atol=2e-6)
    assert _energy_by_hand(robot, plant, eq.theta[0], delta) <= res.fun + 1e-9


def test_slack_cables_are_counted(robot):
    pm = PlantModel.of(robot, gravity_plant(12, k=200.0, pretension=5.0))
    eq = eqm.solve(pm, np.zeros((1, 36)), np.zeros((1, 24)))
    assert eq.slack[0].sum() > 0  # 5 N cannot carry the horizontal arm on every cable
    assert np.all(eq.tension[0][eq.slack[0]] == 0.0)
