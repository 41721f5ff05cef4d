"""Whole simulated trials through the actuator space, checked against independent truth."""

from __future__ import annotations

import numpy as np
import pytest

from snakecli.core.simulator import path_plane_normal


def test_plane_normal():
    sq = np.array([[0, 0, 5.0], [1, 0, 5], [1, 1, 5], [0, 1, 5]])
    assert np.allclose(np.abs(path_plane_normal(sq)), [0, 0, 1])
    assert path_plane_normal(np.array([[0, 0, 0.0], [1, 1, 1], [2, 2, 2]])) is None


# --- whole trials -----------------------------------------------------------------------------
def test_two_level_tracks_within_a_hundredth_of_a_mm(sims):
    s = sims["two-level"]
    assert s.contour_error.max() < 0.01  # the paper: < 0.005 mm in Z
    assert np.nanmax(np.abs(s.out_of_plane_error)) < 0.005
    assert s.via_errors.max() < 0.002 and s.via_closest.max() < 0.002  # no error at via points
    assert s.t[1] - s.t[0] == pytest.approx(1e-3)


@pytest.mark.parametrize("key,tol", [("it2.5", 2.5), ("it0.6", 0.6)])
def test_iterative_via_point_errors_are_of_the_order_of_the_tolerance(sims, key, tol):
    s = sims[key]
    assert np.all(s.via_errors <= tol + 0.01)
    assert s.via_errors.mean() > 0.3 * tol
    assert s.contour_error.max() > 0.3 * tol
    assert s.contour_error.max() > 50 * sims["two-level"].contour_error.max()


# --- per-axis rows kept at the recorded samples only (simulate's keep_every) --------------------
@pytest.fixture(scope="module")
def square_plan(robot):
    from snakecli.core.two_level import plan_two_level
    from snakecli.io.paths import parse_path
    from tests.conftest import SQ20

    return plan_two_level(robot, parse_path(SQ20, name="sq20.csv"))


def test_axis_rows_are_the_samples_every_writes():
    from snakecli.core.simulator import axis_rows
    from snakecli.io.mcapfile import every

    for m, ks in [(1, (10,)), (2, (10,)), (95, (10,)), (101, (10, 7)), (1000, (1,)), (33, (40, 3))]:
        want = np.unique(np.concatenate([every(m, k) for k in ks]))
        assert np.array_equal(axis_rows(m, ks), want)


def test_thinned_simulation_is_the_full_one_at_its_rows(square_plan, robot, tmp_path):
    """The oracle is the simulation that keeps every sample: the same summary bit for bit (its
    figures taken at the full rate before the rows are dropped), the same full-rate tip and
    errors, the per-axis arrays equal to the full ones at the kept rows, and the same file."""
    from dataclasses import fields

    from mcap.reader import make_reader

    from snakecli.core.simulator import simulate
    from snakecli.io.simulation import write_simulation

    full = simulate(square_plan, robot)
    thin = simulate(square_plan, robot, keep_every=(10, 7))
    rows = thin.axis_index
    assert full.axis_index is None and rows[0] == 0 and rows[-1] == full.t.size - 1 and rows.size < full.t.size / 3
    assert thin.summary == full.summary
    per_axis = {"motor_position", "motor_velocity_rpm", "motor_acceleration_deg_s2", "cable_length", "cable_velocity",
                "cable_acceleration", "joint_angle", "joint_velocity", "joint_acceleration", "cable_tension"}
    for f in fields(full):
        a, b = getattr(full, f.name), getattr(thin, f.name)
        if f.name in ("summary", "axis_index") or a is None or not isinstance(a, np.ndarray):
            continue
        want = a[rows] if f.name in per_axis else a
        assert np.array_equal(b, want, equal_nan=True), f.name
    assert np.array_equal(thin.axis_t, full.t[rows])

    def messages(path):
        with open(path, "rb") as fh:
            return [(c.topic, m.log_time, m.data) for _s, c, m in make_reader(fh).iter_messages(log_time_order=False)]

    kw = dict(source=tmp_path / "sq20.plan.mcap", record_every=10, extras_every=7)
    (tmp_path / "sq20.plan.mcap").write_bytes(b"trial")
    a = write_simulation(full, tmp_path / "full.sim.mcap", **kw)
    b = write_simulation(thin, tmp_path / "thin.sim.mcap", **kw)
    assert messages(a) == messages(b) and len(messages(a)) > 100
    with pytest.raises(ValueError, match="kept no motor"):  # rows it does not hold: refused, not shifted
        write_simulation(thin, tmp_path / "bad.sim.mcap", source=kw["source"], record_every=3)
    with pytest.raises(ValueError, match="full-rate figures"):
        from snakecli.core.metrics import summarize_simulation

        summarize_simulation(thin, square_plan)


# --- a calibration trial: joint-space moves between held poses --------------------------------
def test_a_calibration_trial_is_judged_on_its_planned_tip_path_and_held_poses(robot):
    """A calibration trial's tip moves in joint space, off the chords between its poses: the
    rigid simulation must follow the planned tip path and reach every pose, by forward kinematics
    of the poses themselves (not the waypoints the plan derived from them), at the end of its hold."""
    from dataclasses import replace

    from snakecli.core.calibration_plan import calibration_plan, choose_poses
    from snakecli.core.kinematics import forward_kinematics
    from snakecli.core.simulator import simulate

    fast = replace(robot, limits=replace(robot.limits, v_max=50.0, a_max=25.0, j_max=50.0))
    poses = choose_poses(fast, None, 5, 3).poses
    plan, holds = calibration_plan(fast, poses, 0.5)
    sim = simulate(plan, fast, rate=1e-3)
    truth = forward_kinematics(poses, robot.geometry)[:, :3, 3]
    assert sim.via_errors.shape == (5,)
    for k, (a, b) in enumerate(holds):
        i = int(np.searchsorted(sim.t, b - 1e-9))
        assert np.linalg.norm(sim.tip[i] - truth[k]) < 1e-3
        assert sim.via_times[k] == pytest.approx(b, abs=2e-3)  # the end of the hold
    assert sim.via_errors.max() < 1e-3 and sim.via_closest.max() < 1e-3
    # the chords between the poses are far from where a joint-space move goes; the planned path is not
    chord = np.linalg.norm(np.diff(truth, axis=0), axis=1).max()
    assert chord > 50
    assert sim.contour_error.max() < 0.05
