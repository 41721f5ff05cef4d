"""Chain.fk_jac (the fast per-call engine) against independent references; a DLS solve converges."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.linalg import expm

from snakecli.core.ik import DLSSolver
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
