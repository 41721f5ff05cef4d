"""Evaluation maths against independent truth: known transforms, offsets and injected errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from snakecli.core.evaluation import (
    Rigid, compare_trials, contour_error, error_stats, estimate_time_offset, evaluate_accuracy, fit_plane, kabsch,
    point_to_polyline, register,
)
from snakecli.core.evaluation.registration import refine, timing_rms
from snakecli.core.evaluation.synthetic import square_reference
from snakecli.core.tracker_sim import TrackerModel, scatter_field, simulate_tracker
from snakecli.errors import EvaluationError

REF = square_reference(start=(0.0, 0.0, 1235.0), z_mm=1180.0)
TEN_UM = TrackerModel(noise_floor_mm=0.010, noise_per_m_mm=0.0)


# -- contour distance ----------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-50, 50)] * 3), min_size=2, max_size=6),
       st.lists(st.tuples(*[st.floats(-80, 80)] * 3), min_size=1, max_size=20))
def test_point_to_polyline_matches_dense_sampling(verts, pts):
    V, P = np.array(verts), np.array(pts)
    c = point_to_polyline(P, V)
    dense = np.vstack([a + np.linspace(0, 1, 2001)[:, None] * (b - a) for a, b in zip(V[:-1], V[1:])])
    brute = np.min(np.linalg.norm(P[:, None] - dense[None], axis=2), axis=1)
    seg_len = np.max(np.linalg.norm(np.diff(V, axis=0), axis=1))
    assert np.all(c.distance <= brute + 1e-9)
    assert np.all(brute - c.distance <= seg_len / 2000 + 1e-9)
    np.testing.assert_allclose(np.linalg.norm(P - c.point, axis=1), c.distance, atol=1e-9)


def test_arc_length_of_closest_points():
    V = np.array([[0.0, 0, 0], [10, 0, 0], [10, 10, 0]])
    c = point_to_polyline(np.array([[3.0, -1, 0], [11, 4, 0], [20, 20, 0]]), V)
    np.testing.assert_allclose(c.arc_length, [3.0, 14.0, 20.0])
    np.testing.assert_array_equal(c.segment, [0, 1, 1])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=2, max_size=6, unique=True),
       st.lists(st.tuples(*[st.floats(-80, 80)] * 3), min_size=1, max_size=20),
       st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.1))
def test_in_plane_error_is_the_distance_within_the_plane(verts, pts, axis):
    """For a path in a plane, the in-plane part of the contour error vector is the 2D distance
    from the point's projection to the path, and the out-of-plane part the distance from the plane."""
    R = Rotation.from_rotvec(np.array(axis)).as_matrix()  # the plane: z = 3 turned by R
    V2 = np.array(verts)
    V = np.c_[V2, np.full(len(V2), 3.0)] @ R.T
    P = np.array(pts)
    n = R[:, 2]
    ce = contour_error(P, V, n)
    local = P @ R  # coordinates along the plane's axes and its normal
    np.testing.assert_allclose(ce.in_plane, point_to_polyline(local[:, :2], V2).distance, atol=1e-9)
    np.testing.assert_allclose(ce.out_of_plane, local[:, 2] - 3.0, atol=1e-9)
    np.testing.assert_allclose(ce.in_plane ** 2 + ce.out_of_plane ** 2, ce.closest.distance ** 2, atol=1e-8)
    np.testing.assert_allclose(ce.vector, P - ce.closest.point)
    assert np.isnan(contour_error(P, V, None).in_plane).all()


# -- statistics ----------------------------------------------------------------------------
def test_stats_definitions():
    e = np.array([0.5, 1.0, 2.0, 4.0])
    s = error_stats(e, dropped=3)
    assert s.rmse == pytest.approx(np.sqrt(np.mean(e ** 2)))
    assert s.vve == pytest.approx(np.mean(e ** 2) - np.mean(e) ** 2)
    assert s.vve == pytest.approx(np.var(e))  # population, not sample, variance
    assert s.rmse ** 2 == pytest.approx(s.mean ** 2 + s.vve)
    assert (s.n, s.dropped, s.median, s.max, s.min) == (4, 3, 1.5, 4.0, 0.5)
    with pytest.raises(EvaluationError):
        error_stats([])


@pytest.mark.parametrize("rmse, vve, mean", [(3.25, 2.16, 2.90), (3.04, 1.75, 2.74), (2.89, 1.68, 2.58)])
def test_paper_table_iv_fits_the_definition(rmse, vve, mean):
    # README, "Tracker", "Statistics": the paper's accuracy numbers fit RMSE² = mean² + VVE
    assert np.sqrt(rmse ** 2 - vve) == pytest.approx(mean, abs=0.006)


# -- planes and Kabsch ---------------------------------------------------------------------
def test_plane_and_kabsch_recover_truth():
    rng = np.random.default_rng(0)
    P = np.c_[rng.uniform(-60, 60, (200, 2)), np.zeros(200)]
    T = Rigid(Rotation.from_euler("xyz", [20, -35, 110], degrees=True).as_matrix(), np.array([100.0, -5, 1700]))
    Q = T.apply(P)
    pl = fit_plane(Q)
    assert abs(abs(pl.normal @ T.rotation[:, 2]) - 1) < 1e-12 and pl.rms < 1e-9
    est = kabsch(P, Q)
    assert est.angle_to(T) < 1e-9
    np.testing.assert_allclose(est.translation, T.translation, atol=1e-8)


@pytest.mark.parametrize("planar", [False, True])
def test_kabsch_equals_scipys_align_vectors(planar):
    """Weighted, noisy pairs: the same rotation as scipy's Wahba solver on the centred points."""
    rng = np.random.default_rng(7)
    P = rng.uniform(-60, 60, (40, 3))
    if planar:
        P[:, 2] = 0.0  # coplanar: the reflection must still be excluded
    R = Rotation.random(random_state=rng)
    Q = R.apply(P) + [10.0, -4.0, 900.0] + rng.normal(0, 0.05, P.shape)
    w = rng.uniform(0.2, 2.0, len(P))
    est = kabsch(P, Q, w)
    cp, cq = w @ P / w.sum(), w @ Q / w.sum()
    oracle, _ = Rotation.align_vectors(Q - cq, P - cp, weights=w)
    np.testing.assert_allclose(est.rotation, oracle.as_matrix(), atol=1e-10)
    np.testing.assert_allclose(est.translation, cq - oracle.apply(cp), atol=1e-8)
    assert np.linalg.det(est.rotation) == pytest.approx(1.0)


# -- time alignment ------------------------------------------------------------------------
@pytest.mark.parametrize("offset", [-1.3, 0.0, 4.77])
def test_time_offset_from_speed_profile(offset):
    sim = simulate_tracker(REF.t, REF.position, seed=5, model=TEN_UM)
    fit = estimate_time_offset(sim.t + offset, sim.position, REF.t, REF.position)
    assert fit.offset_s == pytest.approx(offset, abs=0.005)
    onset = estimate_time_offset(sim.t + offset, sim.position, REF.t, REF.position, method="onset")
    assert onset.offset_s == pytest.approx(offset, abs=0.07)


# -- registration and accuracy -------------------------------------------------------------
def _inject(p_robot: np.ndarray, outward_mm: float, saddle_mm: float) -> np.ndarray:
    """Push square points outward by ``outward_mm`` and add a saddle z = A (x² − y²)/h²: neither
    can be absorbed by a rigid motion (they keep the square's symmetry)."""
    c = REF.waypoints[:4].mean(axis=0)
    d = p_robot - c
    h = 60.0
    out = np.zeros_like(d)
    ax = np.abs(d[:, :2]).argmax(axis=1)
    out[np.arange(len(d)), ax] = np.sign(d[np.arange(len(d)), ax])
    q = p_robot + outward_mm * out
    q[:, 2] += saddle_mm * (d[:, 0] ** 2 - d[:, 1] ** 2) / h ** 2
    return q


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_registration_recovers_the_transform_and_the_injected_error(seed):
    sim = simulate_tracker(REF.t, REF.position, seed=seed, model=TEN_UM)
    on_path = REF.on_path(sim.t)
    truth_robot = np.where(on_path[:, None], _inject(sim.true_position, 0.8, 1.2), sim.true_position)
    rng = np.random.default_rng(seed)
    meas = sim.tracker_from_robot.apply(truth_robot) + rng.normal(scale=0.010, size=truth_robot.shape)
    offset = 2.345
    res = evaluate_accuracy(sim.t + offset, meas, REF)
    truth = sim.tracker_from_robot.inverse()
    assert np.degrees(truth.angle_to(res.transform)) < 0.1
    centre = REF.waypoints[:4].mean(axis=0)
    moved = res.transform.apply(sim.tracker_from_robot.apply(REF.dense_path()))
    assert np.max(np.linalg.norm(moved - REF.dense_path(), axis=1)) < 0.1
    assert np.linalg.norm(res.transform.apply(sim.tracker_from_robot.apply(centre)) - centre) < 0.1
    assert res.time_offset_s == pytest.approx(offset, abs=0.01)
    true_err = point_to_polyline(truth_robot[on_path], REF.waypoints).distance
    got, want = res.stats("contour"), error_stats(true_err)
    assert got.rmse == pytest.approx(want.rmse, rel=0.02)
    assert got.vve == pytest.approx(want.vve, rel=0.02)
    assert got.mean == pytest.approx(want.mean, rel=0.02)
    # the parts: out-of-plane is the saddle, in-plane the outward push
    assert res.stats("in_plane").median == pytest.approx(0.8, abs=0.05)
    np.testing.assert_allclose(res.contour ** 2, res.in_plane ** 2 + res.out_of_plane ** 2, atol=1e-6)


def test_rotated_and_mirrored_copies_fit_the_shape_but_not_the_timing():
    sim = simulate_tracker(REF.t, REF.position, seed=11, model=TEN_UM)
    sel = REF.on_path(sim.t)
    reg = register(sim.t, sim.position, REF)
    truth = sim.tracker_from_robot.inverse()
    assert np.degrees(truth.angle_to(reg.robot_from_tracker)) < 0.1
    labels = {c.label for c in reg.candidates}
    assert {"turn 90°", "turn 180°", "turn 270°", "flip + turn 0°"} <= labels
    best = reg.candidates[0]
    for c in reg.candidates[1:]:
        # a symmetric copy fits the bare square about as well ...
        assert c.contour_rms_mm < best.contour_rms_mm + 0.05
        # ... but not the trial's timing
        assert c.timing_rms_mm > 20 * max(best.timing_rms_mm, 1.0)
    # starting the refinement from a 90°-turned copy does not come back as the answer
    turned = Rigid(Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix(), np.zeros(3))
    c = REF.waypoints[:4].mean(axis=0)
    turned = Rigid(turned.rotation, c - turned.rotation @ c).compose(truth)
    alt = refine(sim.position[sel], REF.waypoints, turned)
    assert np.degrees(truth.angle_to(alt)) > 80
    assert timing_rms(alt.apply(sim.position[sel]), sim.t[sel], REF) > 20


def test_a_square_maps_onto_itself_only_under_its_own_symmetries():
    from snakecli.core.evaluation.polyline import PreparedPolyline
    from snakecli.core.evaluation.registration import maps_onto_itself, symmetry_frame
    from snakecli.core.evaluation.rigid import rotation_about

    sq = PreparedPolyline(REF.waypoints)
    plane = REF.path_plane()
    centre, axis = symmetry_frame(REF.waypoints, plane)
    np.testing.assert_allclose(centre, REF.waypoints[:4].mean(axis=0), atol=1e-9)  # the square's centre
    for k in range(1, 4):
        assert maps_onto_itself(sq, rotation_about(plane.normal, k * np.pi / 2, centre))
        assert not maps_onto_itself(sq, rotation_about(plane.normal, k * np.pi / 2, centre + [0.01, 0, 0]))
    assert maps_onto_itself(sq, rotation_about(axis, np.pi, centre))  # a mirror line of the square
    assert not maps_onto_itself(sq, rotation_about(plane.normal, np.pi / 4, centre))
    rect = REF.waypoints * np.array([1.5, 1.0, 1.0])
    c_rect, _ = symmetry_frame(rect, plane)
    assert not maps_onto_itself(PreparedPolyline(rect), rotation_about(plane.normal, np.pi / 2, c_rect))
    assert maps_onto_itself(PreparedPolyline(rect), rotation_about(plane.normal, np.pi, c_rect))


@pytest.mark.parametrize("seed", [5, 6])
def test_copies_by_the_paths_own_symmetries_are_what_refining_them_gives(seed, monkeypatch):
    """The copies a symmetry of the path maps the solution to are not refined again: refining them
    (forced here) gives the same registration, candidates and figures."""
    from snakecli.core.evaluation import registration as reg_mod

    sim = simulate_tracker(REF.t, REF.position, seed=seed, model=TEN_UM)
    skipped = register(sim.t, sim.position, REF)
    monkeypatch.setattr(reg_mod, "maps_onto_itself", lambda path, sym, tol_mm=1e-6: False)
    refined = register(sim.t, sim.position, REF)
    assert [c.label for c in skipped.candidates] == [c.label for c in refined.candidates]
    for a, b in zip(skipped.candidates, refined.candidates):
        assert a.contour_rms_mm == pytest.approx(b.contour_rms_mm, abs=1e-6)
        assert a.timing_rms_mm == pytest.approx(b.timing_rms_mm, abs=1e-3)
    a, b = skipped.robot_from_tracker, refined.robot_from_tracker
    assert np.abs(a.rotation - b.rotation).max() < 1e-9 and np.abs(a.translation - b.translation).max() < 1e-6
    assert skipped.time_offset_s == pytest.approx(refined.time_offset_s, abs=1e-9)


def test_a_mirrored_recording_is_not_a_good_fit():
    sim = simulate_tracker(REF.t, REF.position, seed=4, model=TEN_UM)
    mirrored = sim.position * np.array([-1.0, 1.0, 1.0])
    good = register(sim.t, sim.position, REF)
    bad = register(sim.t, mirrored, REF)
    assert good.timing_rms_mm < 0.1
    assert bad.timing_rms_mm > 10.0


def test_no_register_when_already_in_the_robot_frame():
    sim = simulate_tracker(REF.t, REF.position, seed=6, model=TEN_UM, tracker_from_robot=Rigid.identity())
    res = evaluate_accuracy(sim.t, sim.position, REF, register_frames=False)
    assert res.stats("contour").rmse < 0.03 and res.stats("tracking").rmse < 0.05
    assert not res.registered and res.registration is None


def test_too_few_points_is_a_named_error():
    with pytest.raises(EvaluationError):
        evaluate_accuracy(REF.t[:5], REF.position[:5], REF)


# -- repeatability -------------------------------------------------------------------------
def _recording(seed: int, scatter: float, dt_phase: float, time_scale: float = 1.0, z_offset: float = 0.0):
    rng = np.random.default_rng(seed)
    t = np.arange(-2.0 + dt_phase, REF.t[-1] * time_scale + 1.0, 1 / 15)
    base = REF.position_at(t / time_scale)
    dev = scatter_field(t, scatter, rng)
    return t, base + dev + np.array([0, 0, z_offset]), dev


def test_repeatability_by_time_matches_the_injected_scatter():
    t1, p1, d1 = _recording(1, 0.5, 0.01)
    t2, p2, d2 = _recording(2, 0.5, 0.04)
    res = compare_trials(t2, p2, t1, p1, match="time", shift_s=0.0)
    # truth: the scatter difference at the trial's times (the reference's scatter interpolated)
    d1_at = np.stack([np.interp(t2, t1, d1[:, k]) for k in range(3)], axis=1)
    truth = np.linalg.norm(d2 - d1_at, axis=1)[res.index]
    got, want = res.stats(), error_stats(truth)
    assert got.rmse == pytest.approx(want.rmse, rel=0.02)
    assert got.vve == pytest.approx(want.vve, rel=0.05)
    assert res.shift_s == 0.0 and not res.registered


def test_repeatability_estimates_the_shift_between_recordings():
    t1, p1, _ = _recording(1, 0.0, 0.01)
    t2, p2, _ = _recording(2, 0.0, 0.04)
    rng = np.random.default_rng(0)
    res = compare_trials(t2 + 3.3, p2 + rng.normal(scale=0.01, size=p2.shape), t1, p1)
    assert res.shift_s == pytest.approx(3.3, abs=0.005)
    assert res.stats().rmse < 0.05


def test_repeatability_by_arc_length_ignores_timing():
    t1, p1, _ = _recording(1, 0.0, 0.0)
    t2, p2, _ = _recording(2, 0.0, 0.03, time_scale=1.1, z_offset=0.5)
    by_arc = compare_trials(t2, p2, t1, p1, match="arclength")
    by_time = compare_trials(t2, p2, t1, p1, match="time")
    assert by_arc.stats().median == pytest.approx(0.5, abs=0.05)
    assert by_time.stats().rmse > 3 * by_arc.stats().rmse


def test_repeatability_never_interpolates_across_a_gap():
    t1, p1, _ = _recording(1, 0.2, 0.0)
    t2, p2, _ = _recording(2, 0.2, 0.02)
    gap = (t1 > 30) & (t1 < 33)
    res = compare_trials(t2, p2, t1[~gap], p1[~gap])
    tt = t2[res.index] - res.shift_s
    assert not np.any((tt > 30.1) & (tt < 32.9))
    assert res.unmatched >= 40
    with pytest.raises(ValueError):
        compare_trials(t2, p2, t1, p1, match="nearest")


def test_reference_from_plan_leaves_the_lead_in_start_out_of_the_path():
    from types import SimpleNamespace

    wp = np.vstack([REF.position[:1], REF.waypoints])  # how `snake plan` stores them
    plan = SimpleNamespace(t=REF.t, position=REF.position, waypoints=wp, segment=REF.segment, lead_in=True)
    from snakecli.core.evaluation import Reference

    np.testing.assert_array_equal(Reference.from_plan(plan).waypoints, REF.waypoints)
    assert REF.path_start > 0 and not REF.on_path(np.array([0.0]))[0]


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 300), st.integers(1, 300), st.integers(0, 2**32 - 1))
def test_fft_correlation_is_scipys(n, m, seed):
    from scipy.signal import correlate

    from snakecli.core.evaluation.timing import correlate_full

    rng = np.random.default_rng(seed)
    u, v = rng.normal(size=n), rng.normal(size=m)
    np.testing.assert_allclose(correlate_full(u, v), correlate(u, v, mode="full", method="direct"), atol=1e-9)
