"""The iterative Jacobian baseline (§III.A) on a 20 mm square: its defining behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from snakecli.core.iterative import plan_iterative, speed_step
from snakecli.core.kinematics import forward_kinematics
from snakecli.errors import Unreachable
from snakecli.io.paths import parse_path

SQ20 = "x,y,z\n-10,-10,1225\n10,-10,1225\n10,10,1225\n-10,10,1225\n-10,-10,1225\n"


@pytest.fixture(scope="module")
def sq20():
    return parse_path(SQ20, name="sq20.csv")


@pytest.fixture(scope="module", params=[2.5, 0.6])
def iplan(request, robot, sq20):
    return request.param, plan_iterative(robot, sq20, tolerance=request.param)


def test_method_info_and_tolerance_at_targets(iplan):
    tol, plan = iplan
    assert plan.method == "iterative" and plan.info["tolerance_mm"] == tol
    errs = np.array(plan.info["target_errors_mm"])
    assert errs.shape == (5,) and np.all(errs <= tol)
    # the tolerance, not the planner, decides where the robot stops: errors of its order
    assert errs.max() > 0.3 * tol


def test_joint_update_is_theta_plus_rate_times_T(iplan, robot):
    _tol, plan = iplan
    T = plan.control_period
    step7 = plan.joint_angle[:-1] + plan.joint_velocity[:-1] * T
    assert np.allclose(plan.joint_angle[1:], step7, atol=1e-12)
    assert np.all(plan.joint_velocity[-1] == 0)
    tip = forward_kinematics(plan.joint_angle, robot.geometry)[:, :3, 3]
    assert np.allclose(tip, plan.position, atol=1e-9)


def test_speed_ramps_at_a_max_and_resets_at_targets(iplan, robot):
    """Fig. 7: ramps of k₁ = a_max·T per period up to v_max, then a drop to the initial value at a target."""
    _tol, plan = iplan
    lim = robot.limits
    speed = np.linalg.norm(plan.velocity, axis=1)
    assert speed.max() <= lim.v_max * 1.01 and speed.max() > 0.95 * lim.v_max
    on_path = plan.segment[1:] >= 1  # the lead-in leaves the singular straight pose (DLS damps there)
    rise = np.diff(speed)[on_path]
    assert rise.max() <= speed_step(0.75, lim.a_max, lim.control_period) * 1.05 + 1e-9
    reached = plan.info["target_periods"][:-1]
    assert all(speed[k] <= 0.8 for k in reached)  # restart from the initial value after a target
    assert max(speed[k - 1] for k in reached) > 5.0  # ... arriving at speed: no deceleration
    assert np.abs(np.diff(speed)).max() > 5.0  # the velocity jump the two-level method avoids


def test_orientation_is_held(iplan):
    _tol, plan = iplan
    q = plan.orientation
    assert np.abs(q[:, :3]).max() < 0.01  # within ~1 degree of the start orientation


def test_lead_in_is_segment_zero(iplan):
    _tol, plan = iplan
    assert plan.lead_in and plan.segment[0] == 0 and plan.segment.max() == 4
    assert np.all(np.diff(plan.segment) >= 0)


def test_speed_step_is_capped_by_a_max():
    assert speed_step(0.75, 5.0, 0.15) == pytest.approx(0.75)
    assert speed_step(0.75, 2.0, 0.15) == pytest.approx(0.3)


def test_unreachable_within_cap(robot, sq20):
    with pytest.raises(Unreachable, match="not reached within 5 control periods"):
        plan_iterative(robot, sq20, tolerance=0.6, max_periods=5)


def test_bad_parameters(robot, sq20):
    with pytest.raises(ValueError):
        plan_iterative(robot, sq20, tolerance=0.0)
