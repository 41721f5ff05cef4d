"""`snake simulate TRIAL --plant PLANT.yaml`: the motors played through a physical plant.

Independent truths: the rigid model's own simulation (a plant with stiff cables and no gravity
or errors must give its tip), the straight pose's symmetry (with the motors at zero every cable
carries exactly the pretension), and the force balance Σ T_c ∂L_c/∂θ = 0 written from the rigid
cable model's lengths by central differences (not the statics kernels). Each test runs on the
plant's numpy path and on its compiled kernels (``plant_path``).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from snakecli.cli.app import main
from snakecli.io.mcapfile import open_mcap
from tests.plant_fixtures import plant_path  # noqa: F401 (a fixture)

pytestmark = pytest.mark.usefixtures("plant_path")

SQ20 = "x,y,z\n-10,-10,1225\n10,-10,1225\n10,10,1225\n-10,10,1225\n-10,-10,1225\n"
FAST = ["--rate-ms", "5", "--record-ms", "5", "--extras-ms", "5"]


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    d = tmp_path_factory.mktemp("simplant")
    (d / "sq20.csv").write_text(SQ20)
    out = d / "sq20.plan.mcap"
    assert main(["plan", str(d / "sq20.csv"), "-o", str(out), "--no-tf", "--json"]) == 0
    return d, out


def _run(capsys, args: list[str]) -> dict:
    capsys.readouterr()
    assert main(args) == 0
    return json.loads(capsys.readouterr().out)


def _tips(path) -> np.ndarray:
    f = open_mcap(path, kind="simulation", fields={"/sim/tip": ("t", "position")})
    t = np.array(f.column("/sim/tip", "t"))
    return np.array(f.column("/sim/tip", "position"))[np.argsort(t, kind="stable")]


def test_stiff_cables_give_the_rigid_result(trial, capsys):
    """Stiff cables, no gravity, no errors: the plant's tip is the rigid model's.

    The motor records are whole encoder counts (1/33,000 mm of cable), so the commanded lengths
    of a section's three cables never fit one pose exactly; stiff cables then need a pretension
    above k × that misfit to stay taut (else they go slack and the plant buckles, as it should).
    With T₀/k fixed the tip moves by ≈ 4.8 × T₀/k (the pretension is not in balance at a bent
    pose); two pretensions extrapolate that away (Richardson, linear in T₀/k) to the encoder's
    quantum: what is left is the misfit of the counts, weighed by the springs of the whole chain
    instead of the rigid inverse's section by section."""
    d, plan = trial
    rig = _run(capsys, ["simulate", str(plan), "-o", str(d / "rigid.sim.mcap"), "--json", *FAST])
    devs, tips = [], []
    for t0 in (100000, 200000):
        (d / f"stiff{t0}.yaml").write_text(f"plant:\n  name: stiff\n  cables:\n    stiffness_n_per_mm: 1000000000.0\n"
                                           f"    pretension_n: {t0}\n")
        pl = _run(capsys, ["simulate", str(plan), "--plant", str(d / f"stiff{t0}.yaml"), "-o",
                           str(d / f"stiff{t0}.sim.mcap"), "--json", *FAST])
        s = pl["trials"][0]["summary"]
        assert s["plant"]["plant_model"] == "elastic" and s["plant"]["slack_samples"] == 0
        devs.append(s["plant"]["tip_deviation_from_rigid_max_mm"])
        tips.append(_tips(d / f"stiff{t0}.sim.mcap"))
    rigid = _tips(d / "rigid.sim.mcap")
    assert devs[0] <= 1e-3 and devs[1] == pytest.approx(2 * devs[0], rel=0.1)  # linear in T₀/k
    assert np.max(np.abs(2 * (tips[0] - rigid) - (tips[1] - rigid))) <= 1e-4  # T₀/k → 0: the count quantum
    assert abs(s["contour_rmse_mm"] - rig["trials"][0]["summary"]["contour_rmse_mm"]) <= 2e-3


def test_exact_commands_on_stiff_cables_give_the_rigid_tip():
    """Commands that fit the poses exactly (the plan's cable lengths, not its counts): the plant with
    stiff cables and a small pretension gives the rigid tip to ≤ 1e-6 mm."""
    from snakecli.core.kinematics import tip_motion
    from snakecli.core.plant import Plant
    from snakecli.core.plant_sim import plant_motion
    from snakecli.core.two_level import plan_two_level
    from snakecli.io.paths import parse_path
    from snakecli.io.profile import load_profile

    robot = load_profile("snake24").robot
    plan = plan_two_level(robot, parse_path(SQ20, "sq20.csv"))
    from snakecli.core.cables import CableModel

    delta = plan.cable_length - CableModel.of(robot.geometry, robot.cables).straight_lengths
    mo = plant_motion(robot, Plant(stiffness=(1e9,) * 36, pretension=40.0), plan.t, delta, plan.cable_velocity)
    tip, _v = tip_motion(plan.joint_angle, plan.joint_velocity, robot.geometry)
    assert np.max(np.linalg.norm(mo.tip - tip, axis=1)) <= 1e-6


def test_tension_in_the_file_and_the_force_balance(trial, capsys):
    from snakecli.core.cables import CableModel
    from snakecli.io.trial import read_plan

    d, plan = trial
    (d / "soft.yaml").write_text("plant:\n  cables:\n    stiffness_n_per_mm: 150\n    pretension_n: 45\n")
    out = d / "soft.sim.mcap"
    rep = _run(capsys, ["simulate", str(plan), "--plant", str(d / "soft.yaml"), "-o", str(out), "--json", *FAST])
    s = rep["trials"][0]["summary"]["plant"]
    f = open_mcap(out, kind="simulation", fields={"/sim/cables": ("t", "tension"), "/sim/joints": ("t", "angle")})
    assert f.snake["plant_file"] == "soft.yaml" and len(f.snake["plant_sha256"]) == 64
    T = np.array(f.column("/sim/cables", "tension"))
    th = np.array(f.column("/sim/joints", "angle"))
    assert T.shape == (th.shape[0], 36) and np.all(T >= 0)
    # motors at zero, straight pose, no load: every cable at exactly the pretension
    np.testing.assert_allclose(T[0], 45.0, atol=1e-6)
    assert s["peak_tension_n"] == pytest.approx(T.max(), abs=1e-5)
    assert s["min_tension_n"] == pytest.approx(T.min(), abs=1e-5)
    # the force balance at a bent sample, from the rigid cable model's lengths alone
    cm = CableModel.of(read_plan(plan).profile.robot.geometry, read_plan(plan).profile.robot.cables)
    k = int(np.argmax(np.abs(th).sum(axis=1)))
    h = 1e-6
    J = np.stack([(cm.lengths(th[k] + h * e) - cm.lengths(th[k] - h * e)) / (2 * h) for e in np.eye(th.shape[1])], axis=1)
    tau = J.T @ T[k]
    assert np.max(np.abs(tau)) <= 1e-3 * np.max(np.abs(J)) * T[k].max()


def test_a_plant_of_the_wrong_size_is_one_line(trial, capsys):
    d, plan = trial
    (d / "bad.yaml").write_text("plant:\n  cables:\n    stiffness_n_per_mm: [100, 200]\n")
    capsys.readouterr()
    assert main(["simulate", str(plan), "--plant", str(d / "bad.yaml"), "--no-write", *FAST]) == 3
    err = capsys.readouterr().err
    assert "stiffness_n_per_mm" in err and "Traceback" not in err
