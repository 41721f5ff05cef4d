"""DLS inverse kinematics (eq. 11): solves reach the tolerance, one fast iteration is the reference
step from the batched kinematics, the velocity-level inverse is batched consistently."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from snakecli.core.ik import DLSSolver, rotation_error
from snakecli.core.kinematics import forward_kinematics, velocity_jacobian
from snakecli.core.model import Geometry, IKSettings

GEOM = Geometry(12, 99.21, 13.57, 130.12, 6.64, 13.57, np.radians(20.0))
LIM = GEOM.joint_limit


@pytest.mark.parametrize("seed", range(5))
def test_dls_solve_reaches_tolerance(seed):
    ik = IKSettings()
    solver = DLSSolver(GEOM, ik)
    rng = np.random.default_rng(seed)
    th0 = rng.uniform(-0.5 * LIM, 0.5 * LIM, GEOM.dof)
    T = forward_kinematics(th0 + rng.normal(0.0, 0.02, GEOM.dof), GEOM)
    solver.reset(th0)
    th, stats = solver.solve(th0, T[:3, 3], T[:3, :3])
    Tr = forward_kinematics(th, GEOM)
    assert np.linalg.norm(Tr[:3, 3] - T[:3, 3]) <= ik.position_tolerance
    assert stats.position_error <= ik.position_tolerance
    assert stats.orientation_error <= ik.orientation_tolerance


def test_batched_joint_velocities_equal_per_sample():
    solver = DLSSolver(GEOM, IKSettings())
    rng = np.random.default_rng(7)
    th = rng.uniform(-LIM, LIM, (5, GEOM.dof))
    om, v = rng.normal(size=(5, 3)) * 0.01, rng.normal(size=(5, 3))
    batch = solver.joint_velocities(th, om, v)
    for k in range(5):
        np.testing.assert_allclose(batch[k], solver.joint_velocity(th[k], om[k], v[k]), rtol=1e-9, atol=1e-12)


def test_dls_error_map_equals_rotation_and_position_error():
    """The solver's affine error e = K·tip_block + (0; p_t) is (rotation_error; p_t − p)."""
    solver = DLSSolver(GEOM, IKSettings())
    rng = np.random.default_rng(5)
    Rt, pt = (x.copy() for x in solver.chain.fk_jac(rng.uniform(-LIM, LIM, GEOM.dof))[:2])
    for th in rng.uniform(-LIM, LIM, (5, GEOM.dof)):
        e = solver.error(th, pt, Rt)
        T = forward_kinematics(th, GEOM)
        np.testing.assert_allclose(e[0:3], rotation_error(Rt, T[:3, :3]), atol=1e-14)
        np.testing.assert_allclose(e[3:6], pt - T[:3, 3], atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_one_dls_iteration_is_the_reference_step(seed):
    """One iteration of the fast loop = θ + eq. (11) on the scaled task, from the reference functions."""
    rng = np.random.default_rng(seed)
    th0 = rng.uniform(-0.5 * LIM, 0.5 * LIM, GEOM.dof)
    T = forward_kinematics(th0 + rng.normal(0.0, 0.02, GEOM.dof), GEOM)
    ik = replace(IKSettings(), position_tolerance=0.0, orientation_tolerance=0.0, max_iterations=1,
                 accept_tolerance=1e9)
    solver = DLSSolver(GEOM, ik)
    solver.reset(th0)
    th1, stats = solver.solve(th0, T[:3, 3], T[:3, :3])
    assert stats.iterations == 1
    ref = DLSSolver(GEOM, ik)
    ref.reset(th0)
    w = ref.weights(th0)
    np.testing.assert_array_equal(solver.last_weights, w)
    T0 = forward_kinematics(th0, GEOM)
    S = np.array([ik.orientation_scale] * 3 + [1.0] * 3)
    e = np.concatenate([rotation_error(T[:3, :3], T0[:3, :3]), T[:3, 3] - T0[:3, 3]])
    J = velocity_jacobian(th0, GEOM)
    np.testing.assert_allclose(th1, th0 + ref.step(th0, S * e, S[:, None] * J, w), rtol=1e-9, atol=1e-13)


def _solve_each(solver, theta0, targets, rotations, c):
    """The per-sample loop ``track`` replaces (the planner's before it): one ``solve`` a sample from
    θₖ₋₁ + c·(θₖ₋₁ − θₖ₋₂) clipped to the limits."""
    N, lim = targets.shape[0], solver.limit
    thetas, weights = np.empty((N, GEOM.dof)), np.empty((N, GEOM.dof))
    residual, iters = np.empty(N), np.empty(N, dtype=np.int64)
    theta = np.array(theta0, dtype=float)
    for k in range(N):
        start = theta if k < 2 else np.clip((theta - thetas[k - 2]) * c + theta, -lim, lim)
        theta, st = solver.solve(start, targets[k], rotations[k])
        thetas[k], weights[k], residual[k], iters[k] = theta, solver.last_weights, st.position_error, st.iterations
    return thetas, weights, residual, iters


@pytest.mark.parametrize("tight", [False, True])
def test_track_is_one_solve_a_sample_bit_for_bit(tight):
    """``track`` (the numpy loop with its set-up hoisted) gives the very numbers of one ``solve`` per
    sample, also where joints reach a tight limit and are frozen."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 300)[:, None]
    amp = np.full(GEOM.dof, 0.3 * LIM)
    amp[[9, 16]] = 0.8 * LIM  # two joints beyond the tight limit: the others take over
    path = amp * np.sin(2 * np.pi * (t * rng.uniform(0.5, 1.5, GEOM.dof) + rng.uniform(0, 1, GEOM.dof)))
    Ts = np.stack([forward_kinematics(th, GEOM) for th in path])
    targets, rotations = Ts[:, :3, 3].copy(), Ts[:, :3, :3].copy()
    lim = 0.65 * LIM if tight else LIM
    a, b = (DLSSolver(GEOM, IKSettings(), limit=lim, compiled=False) for _ in range(2))
    th0 = np.clip(path[0], -lim, lim)
    a.reset(th0)
    b.reset(th0)
    want = _solve_each(a, th0, targets, rotations, 0.8)
    got = b.track(th0, targets, rotations, extrapolation=0.8, what=lambda k: f"sample {k}")
    for x, y, name in zip(got, want, ("theta", "weights", "residual", "iterations")):
        assert x.dtype == y.dtype and np.array_equal(x, y) and np.array_equal(np.signbit(x), np.signbit(y)), name
    if tight:  # joints held at the limit: the frozen path ran
        assert (np.abs(got[0]) >= lim * (1 - 1e-12)).any()
    np.testing.assert_array_equal(b.last_weights, a.last_weights)
    np.testing.assert_array_equal(b._prev_grad, a._prev_grad)
