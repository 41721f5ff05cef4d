"""Shared helpers of the plant tests: small robots and typical plants (not a test module)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from snakecli.core.plant import Plant
from snakecli.io.profile import BUNDLED_DIR, parse_profile

#: CASPR's SJTUSnake link: 0.061973305 kg, centre of mass 47.7162 mm along the link.
SECTION_MASS = 0.062
SECTION_COM = 47.7
TIP_MASS = 0.05
HORIZONTAL = (0.0, -9810.0, 0.0)


def profile_text(sections: int = 12) -> str:
    text = (BUNDLED_DIR / "snake24.yaml").read_text()
    return re.sub(r"sections: 12", f"sections: {sections}", text)


def small_robot(sections: int):
    return parse_profile(profile_text(sections), source=f"snake{2 * sections}.yaml").robot


def gravity_plant(n: int, k: float = 220.0, pretension: float = 45.0, g=HORIZONTAL, **extra) -> Plant:
    return Plant(stiffness=(float(k),) * (3 * n), pretension=pretension, gravity=tuple(g),
                 section_mass=(SECTION_MASS,) * n, section_com=(SECTION_COM,) * n, tip_mass=TIP_MASS, **extra)


def random_errors_plant(n: int, rng: np.random.Generator, **extra) -> Plant:
    """Elastic, gravity and every geometric error, sizes for n sections."""
    return gravity_plant(
        n, k=float(rng.uniform(150, 300)), pretension=float(rng.uniform(35, 50)),
        pitch_error=tuple(rng.normal(0, 0.2, n - 1)), tool_offset_error=tuple(rng.normal(0, 0.5, 3)),
        zero_offset=tuple(rng.normal(0, 0.05, 3 * n)), **extra)


ROOT_PATHS = BUNDLED_DIR.parent / "paths"


def plant_tip_of_plan(plan, robot, truth: Plant):
    """The plant's tool point at the plan's records (its quasi-static equilibria), (t, tip)."""
    from snakecli.core.plant_sim import cable_displacements, plant_motion

    act = robot.actuation
    delta = cable_displacements(plan.motor_position, act)
    rate = cable_displacements(plan.motor_velocity.astype(float) * act.counts_per_turn / 60.0, act)
    mo = plant_motion(robot, truth, plan.t, delta, rate, coarse=np.arange(plan.samples))
    return plan.t, mo.tip


def write_recording(path, trial_path, t, tip, *, seed: int, frame_seed: int = 0, noise_mm: float = 0.010):
    """A simulated AT960 recording of the tip (t, tip) written as a measurement file of trial_path."""
    from snakecli.core.tracker_sim import TrackerModel, simulate_tracker
    from snakecli.io import lineage
    from snakecli.io.measurement import write_measurement

    sim = simulate_tracker(t, tip, seed=seed, frame_seed=frame_seed, model=TrackerModel(noise_floor_mm=noise_mm))
    keys = lineage.metadata(lineage.of_plan(trial_path), trial_path, path)
    meta = {"source_file": str(trial_path), "format": "simulated-at960", "units": "mm", "time_offset_s": "0.0",
            "rate_hz": "15.0", "points": str(sim.t.size), "dropped": "0", "time_alignment": "truth", **keys}
    write_measurement(path, sim.t, sim.position, ["ok"] * sim.t.size, None, meta, lineage=keys)
    return sim


def hold_tip_path(plan, holds, robot, truth: Plant):
    """A tip trajectory for a simulated tracker: the plant's equilibrium during each hold (the only
    part a calibration uses), the planned tip while moving. Returns (t, tip) at the records."""
    from snakecli.core import equilibrium as eqm
    from snakecli.core import plant_kinematics as pk
    from snakecli.core.plant_model import PlantModel
    from snakecli.core.plant_sim import cable_displacements

    idx = np.array([int(np.searchsorted(plan.t, a + 1e-9)) for a, _b in holds])
    delta = cable_displacements(plan.motor_position[idx], robot.actuation)
    pm = PlantModel.of(robot, truth) if truth.elastic else PlantModel.least_squares_of(robot, truth)
    eq = eqm.solve(pm, delta, plan.joint_angle[idx])
    eqm.require_stable(eq)
    tips = pk.frames(pm, eq.theta).tool
    tip = plan.position.copy()
    for (a, b), p in zip(holds, tips):
        tip[(plan.t >= a - 1e-9) & (plan.t <= b + 1e-9)] = p
    return plan.t, tip


@pytest.fixture(params=["numpy", "compiled"])
def plant_path(request, monkeypatch):
    """Run a test on the plant's numpy path and on its compiled kernels (``kernels.plant``): the
    choice that ``plant_motion(compiled=None)`` and ``kernels.worth`` make is forced, and so is
    ``equilibrium.solve``'s default. Use with ``pytestmark = pytest.mark.usefixtures("plant_path")``
    after importing this fixture into the test module."""
    from functools import partial

    from snakecli.core import equilibrium as eqm
    from snakecli.core import kernels

    compiled = request.param == "compiled"
    if compiled and kernels.compiled("plant", "newton") is None:
        pytest.skip(f"the compiled kernels are off: {kernels.status()['reason']}")
    monkeypatch.setattr(kernels, "worth", lambda seconds: compiled)
    monkeypatch.setattr(eqm, "solve", partial(eqm.solve, compiled=compiled))
    return request.param
