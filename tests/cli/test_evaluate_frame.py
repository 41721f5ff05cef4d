"""`snake evaluate --frame` and `snake plan --correct` through a known tracker frame.

Independent truth: a plant (known parameters, `simulate --plant`) whose tip is millimetres off the
path in the robot frame — the simulation's own contour error per sample (`/sim/tip` `error_mm`,
its `path_contour_rmse_mm`) — recorded by the simulated AT960 whose pose is in the recording
(`snake.truth`). Through that pose the recording must give the simulation's error to the
tracker's noise; a rigid best fit per recording would hide most of it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from snakecli.cli.app import main
from snakecli.core.evaluation.rigid import Rigid
from snakecli.io.mcapfile import open_mcap
from snakecli.io.profile import load_profile
from tests.cli.test_plan_plant import FAST, PLANT, SQ20, _json


def _true_frame(recording) -> Rigid:
    """robot_from_tracker of a simulated recording: the inverse of its true tracker pose."""
    f = open_mcap(recording, kind="measurement", fields={"/tracker/points": ("t",)})
    tr = json.loads(f.metadata["snake.truth"]["tracker_from_robot"])
    return Rigid(np.array(tr["rotation"]), np.array(tr["translation_mm"])).inverse()


def _block(fr: Rigid) -> dict:
    return {"rotation": fr.rotation.tolist(), "translation_mm": fr.translation.tolist()}


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """sq20 planned on the bare profile, played through a known plant, recorded at the default noise
    (seed 1), and a frame file of the tracker's true pose."""
    d = tmp_path_factory.mktemp("frame")
    (d / "sq20.csv").write_text(SQ20)
    (d / "truth.yaml").write_text(PLANT.format(extra=""))
    assert main(["plan", str(d / "sq20.csv"), "-o", str(d / "p.mcap"), "--no-tf", "--json"]) == 0
    assert main(["simulate", str(d / "p.mcap"), "-o", str(d / "p.sim.mcap"), "--plant", str(d / "truth.yaml"),
                 "--json", *FAST]) == 0
    assert main(["measure", "simulate", str(d / "p.sim.mcap"), "-o", str(d / "r.mcap"), "--seed", "1"]) == 0
    (d / "frame.yaml").write_text(yaml.safe_dump({"robot_from_tracker": _block(_true_frame(d / "r.mcap"))}))
    return d


def test_a_known_frame_gives_the_simulations_robot_frame_error(rig, capsys):
    d = rig
    sim = open_mcap(d / "p.sim.mcap", kind="simulation", fields={"/sim/tip": ("t", "error_mm", "segment")})
    summary = {k: json.loads(v) for k, v in sim.metadata["snake.summary"].items()}
    truth_rmse = summary["path_contour_rmse_mm"]
    assert truth_rmse > 2.0  # the plant sags millimetres off the path
    doc = _json(capsys, ["evaluate", str(d / "r.mcap"), "--frame", str(d / "frame.yaml"), "--json",
                         "--csv", str(d / "pts.csv")])
    (t,) = doc["trials"]
    assert t["frame"]["kind"] == "file" and t["frame"]["file"] == str(d / "frame.yaml") and not t["registered"]
    np.testing.assert_allclose(np.array(t["robot_from_tracker"]["rotation"]), _true_frame(d / "r.mcap").rotation, atol=1e-12)
    rmse = t["contour_error"]["rmse_mm"]
    assert rmse == pytest.approx(truth_rmse, abs=0.03)  # the simulation's error, to the tracker's noise
    # point by point: each recorded point's contour error is the simulation's at that time, ± the
    # noise (σ ≈ 0.019 mm per axis at 1.7 m)
    rows = np.genfromtxt(d / "pts.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    ts, err, seg = (np.array(sim.column("/sim/tip", k), dtype=float) for k in ("t", "error_mm", "segment"))
    want = np.interp(rows["t_s"], ts, err)
    diff = rows["contour_mm"] - want
    assert 0.005 < np.sqrt(np.mean(diff ** 2)) < 0.03 and np.abs(diff).max() < 0.1
    # registered onto the desired path instead, most of it is taken up by the rigid best fit
    reg = _json(capsys, ["evaluate", str(d / "r.mcap"), "--json"])["trials"][0]
    assert reg["frame"]["kind"] == "registered" and reg["contour_error"]["rmse_mm"] < 0.3 * rmse
    # the table says which frame
    capsys.readouterr()
    assert main(["evaluate", str(d / "r.mcap"), "--frame", str(d / "frame.yaml")]) == 0
    assert "frame file" in " ".join(capsys.readouterr().out.split())


def test_a_calibrated_profile_gives_its_frame_to_evaluate_and_correct(rig, capsys):
    """A profile whose calibration: record holds the tracker's pose: evaluate --frame reads it;
    plan --correct with that profile learns the error in that frame (as evaluate --frame has it),
    --register or --frame override it, and the summary says which frame."""
    d = rig
    cal = {"tracker_frames": [{"recording": "r.mcap", "robot_from_tracker": _block(_true_frame(d / "r.mcap"))}]}
    prof = load_profile("snake24").text.rstrip() + "\n" + yaml.safe_dump({"calibration": cal})
    (d / "cal.yaml").write_text(prof)
    by_frame = _json(capsys, ["evaluate", str(d / "r.mcap"), "--frame", str(d / "frame.yaml"), "--json"])["trials"][0]
    by_cal = _json(capsys, ["evaluate", str(d / "r.mcap"), "--frame", str(d / "cal.yaml"), "--json"])["trials"][0]
    assert by_cal["frame"]["kind"] == "calibration" and by_cal["frame"]["recording"] == "r.mcap"
    assert by_cal["contour_error"]["rmse_mm"] == pytest.approx(by_frame["contour_error"]["rmse_mm"], rel=1e-9)
    learnt = {}
    for name, extra in (("cal", []), ("reg", ["--register"]), ("file", ["--frame", str(d / "frame.yaml")])):
        s = _json(capsys, ["plan", str(d / "sq20.csv"), "-p", str(d / "cal.yaml"), "--correct", str(d / "r.mcap"),
                           "-o", str(d / f"c_{name}.mcap"), "--no-tf", "--json", *extra])
        learnt[name] = s["correction"]
    assert "calibration frame of" in learnt["cal"]["frame"] and "frame file" in learnt["file"]["frame"]
    assert learnt["reg"]["frame"].startswith("registered")
    # in the known frame the learnt error is the plant's millimetres; registered, the rigid best fit
    # takes up most of it (what is left is mostly the lead-in from the sagging start pose)
    assert learnt["cal"]["learnt_error_rms_mm"] == pytest.approx(learnt["file"]["learnt_error_rms_mm"], rel=1e-9)
    assert learnt["cal"]["learnt_error_rms_mm"] > 2.0 and learnt["cal"]["learnt_error_rms_mm"] > 3 * learnt["reg"]["learnt_error_rms_mm"]
    capsys.readouterr()
    assert main(["plan", str(d / "sq20.csv"), "-p", str(d / "cal.yaml"), "--correct", str(d / "r.mcap"),
                 "-o", str(d / "x.mcap"), "--register", "--frame", str(d / "frame.yaml")]) == 3
    assert "exclude each other" in capsys.readouterr().err and not (d / "x.mcap").exists()


@pytest.mark.parametrize("content, message", [
    ("name: x\n", "no calibration: record and no robot_from_tracker"),
    ("calibration: {date: today}\n", "calibration: has no tracker_frames"),
    ("robot_from_tracker: {rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}\n", "robot_from_tracker.translation_mm: missing"),
    ("robot_from_tracker: {rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], translation_mm: [1, 2]}\n",
     "robot_from_tracker.translation_mm: must be a list of 3 numbers"),
    ("robot_from_tracker: {rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 1.1]], translation_mm: [1, 2, 3]}\n",
     "robot_from_tracker.rotation: not orthonormal"),
    ("robot_from_tracker: {rotation: [[1, 0, 0], [0, 1, 0], [0, 0, -1]], translation_mm: [1, 2, 3]}\n",
     "robot_from_tracker.rotation: a reflection"),
    ("robot_from_tracker: {rotation: [[1, 0, 0], [0, 1, 0]], translation_mm: [1, 2, 3]}\n",
     "robot_from_tracker.rotation: must be a 3×3 matrix"),
    ("robot_from_tracker: {quaternion_xyzw: [0, 0, 0, 2], translation_mm: [1, 2, 3]}\n",
     "robot_from_tracker.quaternion_xyzw: not a unit quaternion"),
    ("robot_from_tracker: {rotation: [[1, 0, 0], [0, 1, 0], [0, 0, .nan]], translation_mm: [1, 2, 3]}\n",
     "must hold finite numbers"),
    ("calibration:\n  tracker_frames:\n  - robot_from_tracker: {rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], scale: 2, "
     "translation_mm: [0, 0, 0]}\n", "calibration.tracker_frames[0].robot_from_tracker: unknown key 'scale'"),
    ("[1, 2]\n", "not a calibrated profile nor a frame file"),
    ("a: [\n", "not valid YAML"),
])
def test_a_bad_frame_is_one_line_exit_3_and_writes_nothing(rig, capsys, tmp_path, content, message):
    bad = tmp_path / "bad.yaml"
    bad.write_text(content)
    capsys.readouterr()
    assert main(["evaluate", str(rig / "r.mcap"), "--frame", str(bad), "--csv", str(tmp_path / "e.csv")]) == 3
    err = capsys.readouterr().err
    assert message in err and str(bad) in err and err.count("\n") == 1, err
    assert not (tmp_path / "e.csv").exists()


def test_frame_options_that_exclude_each_other(rig, capsys, tmp_path):
    d = rig
    for args, message in (
        (["evaluate", str(d / "r.mcap"), "--frame", str(d / "frame.yaml"), "--no-register"], "exclude each other"),
        (["evaluate", "--repeatability", str(d / "r.mcap"), str(d / "r.mcap"), "--frame", str(d / "frame.yaml")],
         "--frame applies to accuracy"),
        (["evaluate", str(d / "r.mcap"), "--frame", str(tmp_path / "none.yaml")], "no such file"),
        (["plan", str(d / "sq20.csv"), "--frame", str(d / "frame.yaml"), "-o", str(tmp_path / "p.mcap")],
         "apply to --correct only"),
    ):
        capsys.readouterr()
        assert main(args) == 3, args
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "p.mcap").exists()


def test_the_path_figure_names_the_frame(rig, capsys, monkeypatch, tmp_path):
    import snakecli.cli.figures as figures

    got: dict[str, object] = {}

    def keep(fig, path, dpi):
        got[Path(path).name] = fig
        return Path(path)

    monkeypatch.setattr(figures, "save", keep)
    for extra, words in ((["--frame", str(rig / "frame.yaml")], "robot frame: frame file"),
                         ([], "robot frame: registered onto the desired path")):
        got.clear()
        assert main(["evaluate", str(rig / "r.mcap"), "--plot", str(tmp_path), *extra]) == 0
        assert words in got["r_path.png"]._suptitle.get_text()
