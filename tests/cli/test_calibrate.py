"""`snake calibrate plan` and `snake calibrate fit` end to end (recordings from the plant's
equilibrium and the simulated AT960, not from `simulate --plant`)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from snakecli.cli.app import main
from snakecli.io.plant import load_plant_file
from snakecli.io.profile import load_profile
from snakecli.io.trial import read_plan
from tests.plant_fixtures import hold_tip_path, write_recording

FAST = ["--v-max", "50", "--a-max", "25", "--j-max", "50"]


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    d = tmp_path_factory.mktemp("lab")
    assert main(["plant", "random", "--seed", "2718", "-o", str(d / "truth.yaml"), "--known-profile", str(d / "lab.yaml")]) == 0
    return d


def _record(d, trial, seed=1, tracker=None):
    """A recording of the plant's holds; ``tracker`` (a dict) gets the simulated tracker's true pose."""
    lp = read_plan(trial)
    holds = [tuple(h) for h in lp.plan.info["calibration"]["holds_s"]]
    truth = load_plant_file(d / "truth.yaml").plant
    t, tip = hold_tip_path(lp.plan, holds, lp.profile.robot, truth)
    rec = d / f"rec{seed}.mcap"
    sim = write_recording(rec, trial, t, tip, seed=seed)
    if tracker is not None:
        tracker["frame"] = sim.tracker_from_robot
    return rec


def test_plan_then_fit_writes_a_calibrated_profile(lab, capsys):
    trial = lab / "cal.mcap"
    assert main(["calibrate", "plan", "-p", str(lab / "lab.yaml"), "--poses", "28", "--seed", "4", "-o", str(trial),
                 "--json", *FAST]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["poses"] == 28 and s["condition_number"] > 1 and s["peak_tip_speed_mm_s"] <= 50.0 + 1e-6
    lp = read_plan(trial)  # an ordinary plan trial
    cal = lp.plan.info["calibration"]
    assert len(cal["holds_s"]) == 28 and all(b - a == pytest.approx(2.0, abs=0.15) for a, b in cal["holds_s"])  # whole periods
    lim = np.degrees(lp.profile.robot.geometry.joint_limit)
    assert np.degrees(np.abs(lp.plan.joint_angle).max()) <= lim
    tracker: dict = {}
    rec = _record(lab, trial, tracker=tracker)
    out = lab / "calibrated.yaml"
    assert main(["calibrate", "fit", str(rec), "--trial", str(trial), "-o", str(out), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    # the table prints the blind combinations with their parameters' names (not eaten as markup)
    from snakecli.cli.calibrate import _render

    _render(r)
    text = capsys.readouterr().out
    for b in r["unobservable"]:
        assert f"{b['singular_value']:.2g}" in text
    import re

    names = {n for b in r["unobservable"] for n in re.findall(r"\[([^\]]+)\]", b["combination"])}
    assert names  # the record names them
    flat = " ".join(text.split())
    for name in names:
        assert f"[{name}]" in flat, name
    assert r["holds_used"] == 28 and r["residual_rms_after_mm"] < 0.02 < 0.5 < r["residual_rms_before_mm"]  # ≈ 0.9 mm before
    prof = load_profile(str(out))
    truth = load_plant_file(lab / "truth.yaml").plant
    assert prof.plant.elastic and prof.plant.gravity == truth.gravity
    np.testing.assert_allclose(prof.plant.stiffness, truth.stiffness, rtol=0.05)
    assert prof.calibration["trial"]["sha256"] == r["trial"]["sha256"]
    assert prof.calibration["recordings"][0]["file"] == str(rec)
    assert len(prof.calibration["residual_per_pose_after_mm"]) == 28
    assert yaml.safe_load(out.read_text())["name"] == "snake24"
    # the tracker-to-robot frame, written with the recording it belongs to, is the simulated
    # tracker's true pose within its reported 1σ (3σ a component), and its robot_from_tracker is
    # the fitted tracker_from_robot's inverse (what evaluate --frame reads)
    from scipy.spatial.transform import Rotation

    from snakecli.io.frame import read_frame
    from tests.core.test_calibration import assert_frame_within_sigma

    (fr,) = prof.calibration["tracker_frames"]
    assert fr["recording"] == str(rec) and fr["sha256"] == prof.calibration["recordings"][0]["sha256"]
    assert fr["tracker"]["format"] == "simulated-at960"
    tfr = fr["tracker_from_robot"]
    fitted = (Rotation.from_rotvec(tfr["rotation_vector_rad"]).as_matrix(), np.array(tfr["translation_mm"]))
    assert_frame_within_sigma(fitted, tracker["frame"], tfr["rotation_vector_sigma_rad"], tfr["translation_sigma_mm"])
    known = read_frame(out)
    assert known.kind == "calibration" and known.recording == str(rec)
    p = np.array([[0.0, 0.0, 1235.0], [50.0, -40.0, 1150.0]])
    np.testing.assert_allclose(known.robot_from_tracker.apply(p @ fitted[0].T + fitted[1]), p, atol=1e-6)
    # the calibrated profile plans like any other
    assert main(["calibrate", "plan", "-p", str(out), "--poses", "3", "-o", str(lab / "again.mcap"), *FAST]) == 0


def test_bad_inputs_are_one_line_exit_3(lab, capsys, tmp_path):
    few = tmp_path / "few.mcap"
    assert main(["calibrate", "plan", "-p", str(lab / "lab.yaml"), "--poses", "6", "-o", str(few), *FAST]) == 0
    rec = _record(lab, few, seed=2)
    capsys.readouterr()
    assert main(["calibrate", "fit", str(rec), "--trial", str(few), "-o", str(tmp_path / "x.yaml")]) == 3
    err = capsys.readouterr().err
    assert "only 6 usable holds" in err and err.count("\n") == 1
    assert not (tmp_path / "x.yaml").exists()
    # a recording of another trial
    other = tmp_path / "other.mcap"
    assert main(["calibrate", "plan", "-p", str(lab / "lab.yaml"), "--poses", "6", "--seed", "9", "-o", str(other), *FAST]) == 0
    capsys.readouterr()
    assert main(["calibrate", "fit", str(rec), "--trial", str(other), "-o", str(tmp_path / "x.yaml")]) == 3
    assert "a recording of another trial" in capsys.readouterr().err
    # a plan trial that is not a calibration trial
    small = tmp_path / "small.csv"
    small.write_text("x,y,z\n10,0,1230\n20,0,1230\n")
    assert main(["plan", str(small), "-o", str(tmp_path / "p.mcap")]) == 0
    capsys.readouterr()
    assert main(["calibrate", "fit", str(rec), "--trial", str(tmp_path / "p.mcap"), "-o", str(tmp_path / "x.yaml")]) == 3
    assert "not a calibration trial" in capsys.readouterr().err
    assert main(["calibrate", "plan", "--poses", "0", "-o", str(tmp_path / "z.mcap")]) == 3
