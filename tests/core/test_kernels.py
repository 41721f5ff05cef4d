"""The compiled kernels against the numpy code they replace (the oracle), and the fallback: without
numba, with a compiler that fails, or with SNAKE_NO_NUMBA=1, everything works on numpy."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from snakecli.core import kernels
from snakecli.core.cable_inverse import joints_from_cables
from snakecli.core.cables import CableModel
from snakecli.core.ik import DLSSolver
from snakecli.core.kinematics import forward_kinematics, velocity_jacobian
from snakecli.errors import SimulationError, Unreachable
from tests.core.test_simulator import square_plan  # noqa: F401 (fixture)

numba = pytest.importorskip("numba")
pytestmark = pytest.mark.skipif(os.environ.get(kernels.DISABLE, "") not in ("", "0"), reason="kernels turned off")


@pytest.fixture(scope="module")
def fk_jac():
    fn = kernels.compiled("chain", "fk_jac")
    assert fn is not None, kernels.status()
    return fn


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-0.35, 0.35), min_size=24, max_size=24))
def test_fk_and_jacobian_are_the_numpy_ones(fk_jac, geometry, theta):
    from snakecli.core.kernels.chain import views, work

    th = np.array(theta)
    w = work(12, geometry.base_to_first_joint, geometry.pitch, geometry.tool_offset)
    fk_jac(th, w)
    R, p, J = views(w, 12)
    T = forward_kinematics(th, geometry)
    np.testing.assert_allclose(R, T[:3, :3], atol=1e-14)
    np.testing.assert_allclose(p, T[:3, 3], atol=1e-11)
    np.testing.assert_allclose(J, velocity_jacobian(th, geometry), atol=1e-11)


def pair(robot):
    return DLSSolver(robot.geometry, robot.ik, compiled=True), DLSSolver(robot.geometry, robot.ik, compiled=False)


def test_dls_solves_are_the_numpy_ones(robot, rng):
    """Same iterations, joints, weights, near the limits (clamped and frozen joints) too."""
    fast, oracle = pair(robot)
    g = robot.geometry
    for k in range(150):
        spread = 0.34 if k % 3 else 0.349  # some targets right at the ±20° limits
        target = rng.uniform(-spread, spread, g.dof)
        T = forward_kinematics(target, g)
        start = np.clip(target + rng.normal(0, 0.02, g.dof), -g.joint_limit, g.joint_limit)
        fast.reset(start)
        oracle.reset(start)
        outcome = []
        for s in (fast, oracle):
            try:
                th, stats = s.solve(start, T[:3, 3], T[:3, :3])
                outcome.append((th, stats.iterations, s.last_weights))
            except Unreachable as exc:
                outcome.append((exc.reason, str(exc).split(":")[0]))
        (a, b) = outcome
        assert len(a) == len(b)
        if len(a) == 2:
            assert a == b
            continue
        np.testing.assert_allclose(a[0], b[0], atol=1e-12)
        assert a[1] == b[1]
        np.testing.assert_allclose(a[2], b[2], rtol=1e-12)


def test_an_unreachable_target_is_refused_alike(robot):
    fast, oracle = pair(robot)
    p = np.array([700.0, 0.0, 700.0])  # a bend beyond the ±20° joints
    said = []
    for s in (fast, oracle):
        with pytest.raises(Unreachable) as exc:
            s.solve(np.full(24, 0.05), p, np.eye(3), what="the test point")
        said.append((exc.value.reason, str(exc.value)))
    assert said[0] == said[1] and said[0][1].startswith("the test point: joint limit")


def test_the_cable_inverse_is_the_numpy_one(robot, rng):
    model = CableModel.of(robot.geometry, robot.cables)
    th = rng.uniform(-0.33, 0.33, (500, 24))
    L, Ld = model.lengths_and_rates(th, rng.normal(0, 0.05, th.shape))
    Ldd = rng.normal(0, 0.01, L.shape)
    a = joints_from_cables(model, L, Ld, Ldd, compiled=True)
    b = joints_from_cables(model, L, Ld, Ldd, compiled=False)
    np.testing.assert_allclose(a.angle, th, atol=1e-11)
    for x, y in ((a.angle, b.angle), (a.velocity, b.velocity), (a.acceleration, b.acceleration)):
        np.testing.assert_allclose(x, y, atol=1e-11)
    np.testing.assert_allclose(a.residual, b.residual, atol=1e-12)
    only = joints_from_cables(model, L, compiled=True)
    np.testing.assert_allclose(only.angle, b.angle, atol=1e-11)
    assert not only.velocity.any()
    L[7, 11] += 3.0  # a cable of section 4, 3 mm too long: no pose fits
    for c in (True, False):
        with pytest.raises(SimulationError, match="section 4: the cable lengths at sample 7 fit no joint angles"):
            joints_from_cables(model, L, compiled=c)


def _array_form_inverse():
    """The array form of the cable inverse kernel (``array_cable_inverse``), compiled here."""
    from tests.core import array_cable_inverse as mod

    if not hasattr(mod.invert, "py_func"):
        for name in ("_parts", "_dot9", "_solve2", "invert"):
            setattr(mod, name, numba.njit(cache=False, error_model="numpy")(getattr(mod, name)))
    return mod.invert


def _inverse_outputs(fn, model, L, Ld, Ldd, want_rate, want_acc):
    M, n = L.shape[0], model.geometry.sections
    out = (np.empty((M, 2 * n)), np.zeros((M, 2 * n)), np.zeros((M, 2 * n)), np.zeros(n), np.zeros(n, dtype=np.int64),
           np.zeros(n, dtype=np.bool_))
    WT = np.ascontiguousarray(np.swapaxes(model.crossing_matrices, 1, 2))
    fn(L, Ld, Ldd, WT, model.crossing_constants, model.fixed_lengths, 1e-13, 25, want_rate, want_acc, *out)
    return out


def test_the_cable_inverse_kernel_is_its_array_form_bit_for_bit(robot, square_plan):
    """The kernel keeps its values in registers; its oracle is the same kernel with scratch arrays
    (the form it replaced): every output the same bits, signed zeros included — the square's
    playback at rest at both ends, a trajectory through the straight pose, rates of -0.0, a sample
    of no pose and non-finite lengths, with and without rates and accelerations."""
    from snakecli.core.actuators import cable_from_counts, counts_to_mm
    from snakecli.core.pvt import pvt_playback

    fast, oracle = kernels.compiled("cable_inverse", "invert"), _array_form_inverse()
    assert fast is not None, kernels.status()
    act, model = robot.actuation, CableModel.of(robot.geometry, robot.cables)
    seg = np.asarray(square_plan.segment_ms, dtype=np.int64)
    t_rec = np.concatenate([[0.0], np.cumsum(seg[:-1]) / 1000.0])
    pb = pvt_playback(t_rec, square_plan.motor_position, square_plan.motor_velocity, act.counts_per_turn)
    sq = (cable_from_counts(pb.position, model.straight_lengths, act), counts_to_mm(pb.velocity, act),
          counts_to_mm(pb.acceleration, act))
    assert not sq[1][0].any() and not sq[1][-1].any()  # at rest at both ends
    rng = np.random.default_rng(5)
    th = np.cumsum(rng.normal(0, 0.004, (400, 24)), axis=0)
    th[:40] = 0.0  # the straight pose, exactly
    th -= th[200]  # and through it again
    L, Ld = model.lengths_and_rates(th, np.gradient(th, axis=0) * 1000.0)
    Ld[:40] = -0.0
    Ldd = rng.normal(0, 0.01, L.shape)
    Ldd[:20] = 0.0
    bad = L.copy()
    bad[150, 11] += 3.0  # no pose fits this one
    bad[260, 20] = np.nan
    cases = [sq, (L, Ld, Ldd), (bad, Ld, Ldd)]
    for L_, Ld_, Ldd_ in cases:
        L_, Ld_, Ldd_ = (np.ascontiguousarray(x, dtype=float) for x in (L_, Ld_, Ldd_))
        for want_rate, want_acc in ((True, True), (True, False), (False, False)):
            a = _inverse_outputs(fast, model, L_, Ld_, Ldd_, want_rate, want_acc)
            b = _inverse_outputs(oracle, model, L_, Ld_, Ldd_, want_rate, want_acc)
            for x, y in zip(a, b):  # the same bits; a NaN is a NaN (its sign bit is no result)
                assert x.dtype == y.dtype and np.array_equal(np.isnan(x), np.isnan(y))
                keep = ~np.isnan(x)
                assert np.array_equal(x[keep].view(np.uint8), y[keep].view(np.uint8))
    a = _inverse_outputs(fast, model, *[np.ascontiguousarray(x, dtype=float) for x in cases[2]], True, True)
    assert np.isnan(a[3][6]) and a[4][6] == 260 and a[3][3] > 1.0 and a[4][3] == 150  # the failures are seen


def test_the_tip_motion_is_the_numpy_one(robot, rng):
    from snakecli.core.kinematics import tip_motion

    th = rng.uniform(-0.35, 0.35, (300, 24))
    thd = rng.normal(0, 0.2, th.shape)
    tip, vel = tip_motion(th, thd, robot.geometry, compiled=True)
    tip0, vel0 = tip_motion(th, thd, robot.geometry, compiled=False)
    np.testing.assert_allclose(tip, tip0, atol=1e-10)
    np.testing.assert_allclose(vel, vel0, atol=1e-10)
    # and the independent truth of the numpy one: forward kinematics and J_h·θ̇
    np.testing.assert_allclose(tip, forward_kinematics(th, robot.geometry)[:, :3, 3], atol=1e-9)
    Jv = velocity_jacobian(th, robot.geometry)[:, 3:, :]
    np.testing.assert_allclose(vel, np.einsum("mij,mj->mi", Jv, thd), atol=1e-9)


def test_plans_are_the_numpy_ones(robot, small_path):
    from snakecli.core.two_level import plan_two_level

    fast = plan_two_level(robot, small_path)
    orig = kernels.compiled
    try:
        kernels.compiled = lambda *a: None
        slow = plan_two_level(robot, small_path)
    finally:
        kernels.compiled = orig
    np.testing.assert_allclose(fast.joint_angle, slow.joint_angle, atol=1e-9)
    assert np.abs(fast.motor_position - slow.motor_position).max() <= 1


def run(code: str, env: dict | None = None) -> str:
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                       env={**os.environ, **(env or {})}, timeout=600)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip().splitlines()[-1]


PLAN_AND_STATUS = """
    from snakecli.core import kernels
    from snakecli.core.ik import DLSSolver
    from snakecli.io.profile import load_profile
    r = load_profile("snake24").robot
    s = DLSSolver(r.geometry, r.ik)
    import numpy as np
    th, st = s.solve(np.zeros(24) + 0.01, np.array([10.0, 0.0, 1230.0]), np.eye(3))
    print(s.is_compiled, kernels.status()["enabled"], st.position_error < 1e-6)
"""


def test_snake_no_numba_forces_the_numpy_path():
    assert run(PLAN_AND_STATUS, {kernels.DISABLE: "1"}) == "False False True"


def test_without_numba_the_numpy_path_takes_over():
    assert run("import sys; sys.modules['numba'] = None\n" + textwrap.dedent(PLAN_AND_STATUS)) == "False False True"


def test_a_failing_compiler_falls_back_to_numpy():
    code = textwrap.dedent("""
        import numba
        def broken(*a, **k):
            raise RuntimeError("no LLVM here")
        numba.njit = broken
    """) + textwrap.dedent(PLAN_AND_STATUS)
    assert run(code) == "False False True"


def test_the_cache_lives_outside_the_package_and_is_used_again(tmp_path):
    """XDG_CACHE_HOME/snakecli/numba, not the (maybe read-only) package; a second process loads
    the machine code from it instead of compiling."""
    code = """
        from snakecli.core import kernels
        before = kernels.cached("chain", "fk_jac")
        fn = kernels.compiled("chain", "fk_jac")
        print(kernels.status()["cache_dir"], sum(fn.stats.cache_hits.values()), sum(fn.stats.cache_misses.values()),
              before, kernels.cached("chain", "fk_jac"), kernels.cached("plant", "newton"))
    """
    env = {"XDG_CACHE_HOME": str(tmp_path), "NUMBA_CACHE_DIR": ""}
    first = run(code, env).split()
    # (kernels.cached: whether a caller may expect the cache to serve it; the plant's not compiled here)
    assert first[0] == str(tmp_path / "snakecli" / "numba") and first[1:] == ["0", "1", "False", "True", "False"]
    assert any((tmp_path / "snakecli" / "numba").rglob("*.nbi"))
    assert run(code, env).split()[1:] == ["1", "0", "True", "True", "False"]
