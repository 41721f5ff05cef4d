"""Double-S: time-optimal (ruckig as the oracle), every branch, closed-form sampling."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from snakecli.core.trajectory import DoubleS, grid_duration

ruckig = pytest.importorskip("ruckig")


def ruckig_duration(h, v, a, j):
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [h]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    traj = ruckig.Trajectory(1)
    res = ruckig.Ruckig(1).calculate(inp, traj)
    assert res == ruckig.Result.Working
    return traj.duration


@pytest.mark.parametrize(
    "h,v,a,j,branch",
    [
        (120, 10, 5, 10, "v_max and a_max"),   # the paper's square side
        (120, 10, 2, 10, "v_max and a_max"),   # the paper's trials 5 and 6
        (120, 10, 5, 2, "v_max only"),         # v·j < a²: a_max never reached
        (3, 10, 5, 10, "a_max only"),          # too short for v_max
        (0.1, 10, 5, 10, "neither"),           # too short for either
    ],
)
def test_branches_and_duration_equal_ruckig(h, v, a, j, branch):
    p = DoubleS.plan(h, v, a, j)
    assert p.branch == branch
    assert p.duration == pytest.approx(ruckig_duration(h, v, a, j), rel=1e-9, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.01, 500), st.floats(0.5, 50), st.floats(0.5, 50), st.floats(0.5, 200))
def test_time_optimal_for_any_limits(h, v, a, j):
    p = DoubleS.plan(h, v, a, j)
    assert p.duration == pytest.approx(ruckig_duration(h, v, a, j), rel=1e-7, abs=1e-7)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.01, 500), st.floats(0.5, 50), st.floats(0.5, 50), st.floats(0.5, 200))
def test_limits_respected_and_boundary_conditions(h, v, a, j):
    p = DoubleS.plan(h, v, a, j)
    t = np.linspace(0, p.duration, 4001)
    s, vel, acc, jerk = p.evaluate(t)
    assert s[0] == 0 and s[-1] == h and vel[0] == 0 and vel[-1] == 0
    assert np.all(vel <= v * (1 + 1e-9)) and np.all(np.abs(acc) <= a * (1 + 1e-9)) and np.all(np.abs(jerk) <= j * (1 + 1e-9))
    assert np.all(np.diff(s) >= -1e-12)  # monotone
    # the closed form integrates consistently: s from v by the trapezoid rule
    np.testing.assert_allclose(np.concatenate([[0], np.cumsum(np.diff(t) * (vel[1:] + vel[:-1]) / 2)]), s, atol=1e-3 * max(h, 1))


def test_time_optimal_means_a_limit_is_active_everywhere():
    p = DoubleS.plan(120, 10, 5, 10)
    t = np.linspace(0, p.duration, 20001)[1:-1]
    s, v, a, j = p.evaluate(t)
    active = np.isclose(np.abs(j), 10) | np.isclose(np.abs(a), 5) | np.isclose(v, 10)
    assert active.all()


def test_stretched_profile_keeps_limits_and_distance():
    p = DoubleS.plan(120, 10, 5, 10)
    q = p.scaled(14.55)
    assert q.duration == pytest.approx(14.55)
    s, v, a, j = q.evaluate(np.linspace(0, q.duration, 3001))
    assert s[-1] == 120 and v.max() <= 10 and np.abs(a).max() <= 5 and np.abs(j).max() <= 10
    with pytest.raises(ValueError):
        p.scaled(10.0)


def test_grid_duration():
    assert grid_duration(14.5, 0.15) == 97
    assert grid_duration(0.3, 0.15) == 2
    assert grid_duration(0.0, 0.15) == 0
    assert grid_duration(1e-6, 0.15) == 1
