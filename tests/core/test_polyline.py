"""The pruned closest-point search against the brute force it replaces (every point × every segment)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from snakecli.core.evaluation.polyline import BRUTE_SEGMENTS, point_to_polyline, point_to_polyline_brute
from tests.core.test_simulator import square_plan  # noqa: F401 (fixture)


def same(P, V):
    a, b = point_to_polyline(P, V), point_to_polyline_brute(P, V)
    np.testing.assert_array_equal(a.segment, b.segment)
    np.testing.assert_allclose(a.distance, b.distance, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.point, b.point, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.arc_length, b.arc_length, rtol=0, atol=1e-9)
    return a


@settings(max_examples=60, deadline=None)
@given(st.integers(BRUTE_SEGMENTS + 1, 400), st.integers(1, 300), st.integers(0, 2**32 - 1), st.booleans())
def test_the_pruned_search_is_the_brute_force(segments, points, seed, repeat_vertices):
    rng = np.random.default_rng(seed)
    # a random walk with segments of very different lengths, sometimes of none (repeated vertices)
    steps = rng.normal(size=(segments, 3)) * rng.choice([0.01, 1.0, 50.0], size=(segments, 1))
    if repeat_vertices:
        steps[rng.random(segments) < 0.2] = 0.0
    V = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])
    near = V[rng.integers(0, V.shape[0], points)] + rng.normal(scale=rng.choice([0.001, 1.0, 30.0]), size=(points, 3))
    same(near, V)


def test_a_square_with_a_finely_sampled_curved_lead_in():
    s = np.linspace(0.0, 1.0, 1001)
    curve = np.c_[-60 * s ** 1.5, -60 * s, 1235 - 55 * s ** 2]
    square = np.array([[60, -60, 1180], [60, 60, 1180], [-60, 60, 1180], [-60, -60, 1180.0]])
    V = np.vstack([curve, square])
    rng = np.random.default_rng(3)
    on_curve = curve[rng.integers(0, 1001, 3000)] + rng.normal(scale=0.3, size=(3000, 3))
    on_sides = V[1000 + rng.integers(0, 4, 3000)] + rng.normal(scale=20.0, size=(3000, 3))
    a = same(np.vstack([on_curve, on_sides, V]), V)
    np.testing.assert_allclose(a.distance[-V.shape[0]:], 0.0, atol=1e-9)  # the vertices themselves


def bits(a, b):
    """The same closest points bit for bit (segment, distance, point, arc length)."""
    for f in ("segment", "distance", "point", "arc_length"):
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and np.array_equal(x.view(np.uint8), y.view(np.uint8)), f


def kernel_or_skip():
    import pytest

    from snakecli.core import kernels

    pytest.importorskip("numba")
    if kernels.compiled("polyline", "closest") is None:
        pytest.skip(f"kernels off: {kernels.status()['reason']}")


@settings(max_examples=40, deadline=None)
@given(st.integers(BRUTE_SEGMENTS + 1, 300), st.integers(1, 400), st.integers(0, 2**32 - 1), st.booleans(), st.booleans())
def test_the_compiled_search_is_the_brute_force_bit_for_bit(segments, points, seed, repeat_vertices, along):
    """Random walks of very different segment lengths, some of none; the points either follow the
    path (as a simulated tip does: the previous point's segment is the kernel's first guess) or
    are scattered; the numpy pruned search gives the same bits too."""
    kernel_or_skip()
    rng = np.random.default_rng(seed)
    steps = rng.normal(size=(segments, 3)) * rng.choice([0.01, 1.0, 50.0], size=(segments, 1))
    if repeat_vertices:
        steps[rng.random(segments) < 0.2] = 0.0
    V = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])
    at = np.sort(rng.integers(0, V.shape[0], points)) if along else rng.integers(0, V.shape[0], points)
    P = V[at] + rng.normal(scale=rng.choice([0.001, 1.0, 30.0]), size=(points, 3))
    brute = point_to_polyline_brute(P, V)
    bits(point_to_polyline(P, V, compiled=True), brute)
    bits(point_to_polyline(P, V, compiled=False), brute)


def test_the_compiled_search_breaks_ties_and_meets_vertices_as_the_brute_force():
    """Points equally far from several segments (the centre of a square, a diagonal of it) take the
    first of them; points on vertices and on a zero-length segment are at distance 0 (signed zeros
    of the closest point and its arc length as the brute force has them)."""
    kernel_or_skip()
    s = np.linspace(0.0, 1.0, 41)
    V = np.vstack([np.c_[-60 * s, 0 * s, 0 * s][::-1], [[0, 0, 0], [60, -60, 0], [60, 60, 0], [-60, 60, 0],
                                                        [-60, -60, 0], [60, -60, 0.0]]])
    P = np.vstack([[[0, 0, 0.0], [0, 0, 5.0], [30, 30, 0.0], [-0.0, -0.0, -0.0], [60, 0, -0.0]], V, V[::-1],
                   np.random.default_rng(1).normal(scale=70.0, size=(500, 3))])
    brute = point_to_polyline_brute(P, V)
    bits(point_to_polyline(P, V, compiled=True), brute)
    assert brute.segment[0] == 39 and brute.segment[2] == 42  # the first of the equally near segments
    np.testing.assert_array_equal(point_to_polyline(V, V, compiled=True).distance, 0.0)


def test_the_compiled_search_on_the_square_tip_path(square_plan, robot):
    """A simulated square's tip path (1 ms) against its desired polyline with the curved lead-in,
    compiled and numpy, to the bit."""
    from snakecli.core.simulator import simulate

    kernel_or_skip()
    sim = simulate(square_plan, robot, keep_every=(10,))
    tip, polyline = sim.tip, sim.desired_path
    assert polyline.shape[0] > 1000 and tip.shape[0] > 10_000
    bits(point_to_polyline(tip, polyline, compiled=True), point_to_polyline(tip, polyline, compiled=False))
