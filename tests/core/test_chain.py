"""Chain.fk_jac (the fast per-call engine) against independent references; a DLS solve converges."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.linalg import expm

from dataclasses import replace

from snakecli.core.ik import DLSSolver, rotation_error
from snakecli.core.kinematics import (Chain, forward_kinematics, joint_twists, spatial_jacobian, twist_matrix,
                                      velocity_jacobian, velocity_jacobian_from_spatial)
from snakecli.core.model import Geometry, IKSettings

GEOM = Geometry(12, 99.21, 13.57, 130.12, 6.64, 13.57, np.radians(20.0))
LIM = GEOM.joint_limit
thetas = arrays(np.float64, GEOM.dof, elements=st.floats(-LIM, LIM, allow_nan=False))


def _poe(theta: np.ndarray) -> np.ndarray:
    """tip_from_base by eq. (2) with scipy's expm: Π expm(ξ̂ₖθₖ) · M."""
    g = np.eye(4)
    for xi, a in zip(joint_twists(GEOM), theta):
        g = g @ expm(twist_matrix(xi) * a)
    M = np.eye(4)
    M[2, 3] = GEOM.straight_length
    return g @ M


@settings(max_examples=60, deadline=None)
@given(thetas)
def test_fk_jac_equals_reference_functions(theta):
    R, p, J = Chain(GEOM).fk_jac(theta)
    T = forward_kinematics(theta, GEOM)
    np.testing.assert_allclose(R, T[:3, :3], atol=1e-12)
    np.testing.assert_allclose(p, T[:3, 3], atol=1e-9)
    np.testing.assert_allclose(J, velocity_jacobian(theta, GEOM), atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(thetas)
def test_fk_jac_equals_product_of_exponentials(theta):
    R, p, J = Chain(GEOM).fk_jac(theta)
    g = _poe(theta)
    np.testing.assert_allclose(R, g[:3, :3], atol=1e-10)
    np.testing.assert_allclose(p, g[:3, 3], atol=1e-8)
    Jh = velocity_jacobian_from_spatial(spatial_jacobian(theta, GEOM), g[:3, 3])
    np.testing.assert_allclose(J, Jh, atol=1e-8)


def test_chain_reused_buffers_give_fresh_results():
    chain = Chain(GEOM)
    rng = np.random.default_rng(3)
    a, b = rng.uniform(-LIM, LIM, (2, GEOM.dof))
    chain.fk_jac(a)
    R, p, J = chain.fk_jac(b)
    np.testing.assert_allclose(J, velocity_jacobian(b, GEOM), atol=1e-9)
    np.testing.assert_allclose(p, forward_kinematics(b, GEOM)[:3, 3], atol=1e-9)


def test_straight_pose():
    R, p, J = Chain(GEOM).fk_jac(np.zeros(GEOM.dof))
    np.testing.assert_allclose(R, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(p, [0, 0, 1235.0], atol=1e-9)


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


def test_split_update_matches_fk_jac():
    """update_fk + update_jac (the IK's split evaluation) give fk_jac's numbers; rotation() is a copy."""
    chain = Chain(GEOM)
    rng = np.random.default_rng(7)
    a, b = rng.uniform(-LIM, LIM, (2, GEOM.dof))
    chain.fk_jac(a)
    chain.update_fk(b)
    np.testing.assert_allclose(chain.tip, forward_kinematics(b, GEOM)[:3, 3], atol=1e-9)
    R = chain.rotation()
    np.testing.assert_allclose(R, forward_kinematics(b, GEOM)[:3, :3], atol=1e-12)
    chain.update_jac()
    np.testing.assert_allclose(chain.J, velocity_jacobian(b, GEOM), atol=1e-9)
    chain.update(a)
    assert not np.allclose(R, chain.rotation())  # R did not alias the buffers


def test_tip_axes_and_tip_block():
    """tip_axes (rows x, z, y; cyclic columns) and the flat tip block hold the tip frame."""
    chain = Chain(GEOM)
    th = np.random.default_rng(11).uniform(-LIM, LIM, GEOM.dof)
    R, p, _J = chain.fk_jac(th)
    np.testing.assert_array_equal(chain.tip_axes[:, 2:5], R.T[[0, 2, 1]])
    np.testing.assert_array_equal(chain.tip_axes[:, 0:2], chain.tip_axes[:, 3:5])
    ns, rows = chain.tip_block_stride, chain.tip_block_rows
    blk = chain.tip_block
    for i in range(3):
        assert blk[rows["position"] + i * ns] == p[i]
        for j, a in enumerate("xyz"):
            assert blk[rows[a] + i * ns] == R[i, j]


def test_dls_error_map_equals_rotation_and_position_error():
    """The solver's affine error e = K·tip_block + (0; p_t) is (rotation_error; p_t − p)."""
    solver = DLSSolver(GEOM, IKSettings())
    rng = np.random.default_rng(5)
    Rt, pt = (x.copy() for x in solver.chain.fk_jac(rng.uniform(-LIM, LIM, GEOM.dof))[:2])
    # one iteration on an unreachable tolerance fills K for this target; then evaluate e anywhere
    ik = replace(IKSettings(), position_tolerance=0.0, orientation_tolerance=0.0, max_iterations=0,
                 accept_tolerance=1e9)
    solver = DLSSolver(GEOM, ik)
    solver.solve(np.zeros(GEOM.dof), pt, Rt)
    for th in rng.uniform(-LIM, LIM, (5, GEOM.dof)):
        R, p, _J = solver.chain.fk_jac(th)
        e = solver._K @ solver.chain.tip_block + solver._e0
        np.testing.assert_allclose(e[0:3], rotation_error(Rt, R), atol=1e-14)
        np.testing.assert_allclose(e[3:6], pt - p, atol=1e-12)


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
