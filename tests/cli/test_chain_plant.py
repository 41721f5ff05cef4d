"""The chain on a random plant, end to end through the CLI (README, "The chain on a random plant").

`snake plant random` draws the hidden rig (horizontal mount, elastic cables, gravity, pitch, tool
and zero-offset errors; no friction); the paper's square is planned on the bare profile, played
through that plant (`simulate --plant`), recorded by the simulated AT960 at its default noise and
judged by `snake evaluate`; then `calibrate plan` → the plant → `calibrate fit`, the square planned
for the calibrated profile, and two `plan --correct` iterations. Independent truth: the plant
file (never seen by the planner or the fit), the desired path, and the tracker's own floor (the
same plan through a perfect robot, measured the same way). The seed is not one the code or the
README's table was tuned on; the drive rate is 10 ms (the script runs at 1 ms) to keep it quick.
The issue's targets are judged in the calibration's frame (``evaluate --frame calibrated.yaml``:
the tracker-to-robot frame ``calibrate fit`` identified; no rigid best fit per recording), the
floor the same way through the tracker's true pose; the registered figures are checked too.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _chain():
    spec = importlib.util.spec_from_file_location("chain_script", ROOT / "tests" / "benchmarks" / "chain.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_chain_reaches_the_trackers_floor(tmp_path):
    chain = _chain()
    out = chain.run_chain(2027, tmp_path, rate_ms=10, poses=30, iterations=2, repeatability=False, in_process=True,
                          gain=chain.GAIN)
    floor, floor_reg = out["floor_mm"], out["floor_registered_mm"]
    uncal, cal, c1, c2 = (r["calibrated_frame_rmse_mm"] for r in out["rows"])
    reg = [r["rmse_mm"] for r in out["rows"]]
    plant = [r["robot_frame_rmse_mm"] for r in out["rows"]]
    assert 0.015 < floor < 0.045 and 0.015 < floor_reg < 0.045  # the AT960's default noise, judged as evaluate does
    # the targets in the calibration's frame
    assert uncal >= 2.0  # uncalibrated: millimetres off the path, like the paper
    assert cal <= 0.2 * uncal  # calibrated: ≤ 20 % of it
    assert c2 <= 2.0 * floor  # two learning steps: ≤ 2 × the tracker's floor
    assert c2 <= c1 <= cal
    # the frame is the robot's to the calibration's accuracy: the plant's own error agrees
    assert abs(uncal - plant[0]) <= 0.05 * plant[0] and plant[1] <= 0.2 * plant[0]
    # registered onto the desired path, most of the uncalibrated error is taken up by the best fit
    assert 5 * floor_reg < reg[0] < 0.2 * uncal
    assert reg[1] <= 0.2 * reg[0] and reg[-1] <= 2.0 * floor_reg
