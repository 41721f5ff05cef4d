"""The chain on a random plant (issue 11, README "The chain on a random plant"): a script, not a test.

    python tests/benchmarks/chain.py --seed 11                 # the square, every step a real `snake` command
    python tests/benchmarks/chain.py --seed 11 --friction      # the same plant drawn with capstan friction
    python tests/benchmarks/chain.py --seed 11 --friction --approach-deg 0.5   # … its calibration holds approached from one side
    python tests/benchmarks/chain.py --seed 11 --rate-ms 10 --poses 24 --keep /tmp/chain   # quicker

Runs, as separate `snake` processes in a scratch folder (``--keep`` keeps it):

1. ``snake plant random --seed S -o truth.yaml --known-profile lab.yaml`` (horizontal mount,
   elastic, gravity, offsets; ``--friction`` adds capstan friction) — the hidden rig;
2. uncalibrated: ``snake plan paths/square.csv`` with the bundled profile (the paper's rigid
   plan), ``snake simulate --plant truth.yaml``, ``snake measure simulate`` (AT960, default noise),
   ``snake evaluate``;
3. the tracker's own floor: the same plan simulated without a plant (the rigid model: a perfect
   robot) and measured with the same seed;
4. ``snake calibrate plan -p lab.yaml``, simulated through the plant and measured, ``snake
   calibrate fit`` → ``calibrated.yaml``; the square planned for it, simulated, measured, evaluated;
5. two ``snake plan --correct`` iterations, each from the recording of the one before;
6. the repeatability: ``snake evaluate --repeatability`` of a second recording (another noise
   seed) of every trial's simulation against its first.

Every recording is judged twice by ``snake evaluate``: registered onto the desired path (a rigid
best fit per recording, the default) and in the calibration's frame (``--frame calibrated.yaml``:
the tracker-to-robot frame ``calibrate fit`` identified with the plant; the tracker did not move,
``measure simulate``'s one ``--frame-seed``); the learning steps (``plan --correct`` with the
calibrated profile) work in that frame. The floor is the perfect robot's recording evaluated both
ways too; in a known frame it is judged through the tracker's true pose (``snake.truth`` of the
recording, written as a frame file: a perfect robot seen by a perfectly registered tracker), and
through the calibration's frame (what is left of that frame's own error). "robot frame" is the
plant's tip on the path proper (``snake simulate``'s ``path_contour_rmse_mm``: the lead-in left
out, as ``evaluate`` leaves it out).

Prints one table (``--json``: the figures as JSON) and the targets, in the calibration's frame:
uncalibrated several mm, calibrated ≤ 20 % of it, after two corrections ≤ 2 × the floor (without
friction) or the repeatability (with friction).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SNAKE = [sys.executable, "-c", "import sys; from snakecli.cli.app import main; sys.argv[0] = 'snake'; main()"]
SQUARE = ROOT / "paths" / "square.csv"
#: The calibration trial's moves (the profile's paper limits, 10 mm/s and 5 mm/s², make 40 poses a
#: 40-minute trial; a lab moves between static poses faster).
CAL_MOVES = ["--v-max", "50", "--a-max", "25", "--j-max", "50"]
#: The learning gain of the chain's ``plan --correct`` steps. In the calibration's frame the
#: calibrated robot starts 10–20 × the tracker's floor off (what the calibration's model does not
#: carry over from its holds to the square, nearly a rigid offset, and the frame's own error); the
#: learning leaves (1 − gain) of a repeated error a step, so two steps reach 2 × the floor from
#: there only with (1 − gain)² ≤ 0.1–0.2, gain ≥ 0.55–0.7. ``snake plan``'s default stays 0.5
#: (README, "The chain on a random plant").
GAIN = 0.8


class Chain:
    """Runs the commands in ``work``; records the wall time of each step."""

    def __init__(self, work: Path, verbose: bool = False, in_process: bool = False):
        self.work = work
        self.verbose = verbose
        self.in_process = in_process  # call snakecli.cli.app.main (a test) instead of a process each
        self.times: dict[str, float] = {}
        self.robot_frame: dict[str, float] = {}  # the tip's contour RMSE in the robot frame (simulate's report)

    def snake(self, step: str, *args: str) -> str:
        t0 = time.perf_counter()
        cmd = [*SNAKE, *[str(a) for a in args]]
        if self.verbose:
            print("$ snake " + " ".join(str(a) for a in args), file=sys.stderr, flush=True)
        if self.in_process:
            p = _main_in(self.work, [str(a) for a in args])
        else:
            p = subprocess.run(cmd, cwd=self.work, capture_output=True, text=True, env=_env())
        self.times[step] = self.times.get(step, 0.0) + time.perf_counter() - t0
        if p.returncode != 0:
            raise RuntimeError(f"snake {' '.join(map(str, args))}: exit {p.returncode}: {p.stderr.strip() or p.stdout[-2000:]}")
        return p.stdout

    def trial(self, name: str, plan_args: list[str], plant: str | None, seed: int, rate_ms: int) -> tuple[str, str]:
        """plan → simulate (through ``plant``) → measure: returns (plan file, recording)."""
        self.snake(f"plan {name}", "plan", SQUARE, "-o", f"{name}.plan.mcap", "--no-tf", *plan_args)
        sim = ["simulate", f"{name}.plan.mcap", "-o", f"{name}.sim.mcap", "--rate-ms", str(rate_ms),
               "--record-ms", str(max(10, rate_ms)), "--extras-ms", "0"]
        out = json.loads(self.snake(f"simulate {name}", *sim, "--json", *(["--plant", plant] if plant else [])))
        self.robot_frame[name] = float(out["trials"][0]["summary"]["path_contour_rmse_mm"])
        self.snake(f"measure {name}", "measure", "simulate", f"{name}.sim.mcap", "-o", f"{name}.rec.mcap", "--seed", str(seed))
        return f"{name}.plan.mcap", f"{name}.rec.mcap"

    def rmse(self, recording: str, frame: str | None = None) -> float:
        """``snake evaluate``'s contour RMSE: registered, or through the known ``frame`` file."""
        out = json.loads(self.snake("evaluate", "evaluate", recording, "--json", *(["--frame", frame] if frame else [])))
        t = out["trials"][0]
        assert (frame is None) == (t["frame"]["kind"] == "registered"), t["frame"]
        return float(t["contour_error"]["rmse_mm"])

    def repeatability(self, name: str, seed: int) -> float:
        """A second recording of ``name``'s simulation (noise seed ``seed``) against the first."""
        self.snake(f"measure {name}", "measure", "simulate", f"{name}.sim.mcap", "-o", f"{name}.rep.mcap", "--seed", str(seed))
        out = json.loads(self.snake("evaluate", "evaluate", "--repeatability", f"{name}.rep.mcap",
                                    "--reference", f"{name}.rec.mcap", "--json"))
        return float(out["trials"][0]["error"]["rmse_mm"])


def truth_frame(work: Path, recording: str, out: str) -> dict:
    """The tracker's true pose (``snake.truth`` of a simulated recording) as a frame file ``out``
    (robot_from_tracker), for judging a recording through an exactly known frame. Returns it."""
    import numpy as np
    import yaml

    from snakecli.core.evaluation.rigid import Rigid
    from snakecli.io.mcapfile import open_mcap

    f = open_mcap(work / recording, kind="measurement", fields={"/tracker/points": ("t",)})
    tr = json.loads(f.metadata["snake.truth"]["tracker_from_robot"])
    inv = Rigid(np.array(tr["rotation"]), np.array(tr["translation_mm"])).inverse()
    block = {"rotation": inv.rotation.tolist(), "translation_mm": inv.translation.tolist()}
    (work / out).write_text(yaml.safe_dump({"robot_from_tracker": block}))
    return {"tracker_from_robot": tr, "robot_from_tracker": block}


def frame_error(work: Path, calibrated: str, truth: dict) -> dict:
    """How far the calibration's frame is from the tracker's true pose: the angle (mrad), and how
    far it moves the robot-frame point of the square's centre (mm)."""
    import numpy as np

    from snakecli.core.evaluation.rigid import Rigid
    from snakecli.io.frame import read_frame

    cal = read_frame(work / calibrated).robot_from_tracker
    b = truth["robot_from_tracker"]
    true = Rigid(np.array(b["rotation"]), np.array(b["translation_mm"]))
    centre = np.array([0.0, 0.0, 1180.0])
    moved = cal.apply(true.inverse().apply(centre)) - centre
    return {"angle_mrad": 1e3 * cal.angle_to(true), "at_square_centre_mm": float(np.linalg.norm(moved))}


def _main_in(work: Path, args: list[str]) -> subprocess.CompletedProcess:
    """``snake ARGS`` in this process, in ``work``: its exit code, stdout and stderr."""
    import contextlib
    import io
    import os

    from snakecli.cli.app import main

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    try:
        os.chdir(work)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(args)
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def _env() -> dict[str, str]:
    import os

    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("MPLBACKEND", "Agg")
    return env


def run_chain(seed: int, work: Path, *, friction: bool = False, rate_ms: int = 1, poses: int = 40, hold: float = 2.0,
              gain: float = GAIN, iterations: int = 2, repeatability: bool = True, verbose: bool = False,
              in_process: bool = False, approach_deg: float = 0.0) -> dict:
    """The whole chain in ``work`` (see the module docstring); returns the figures."""
    c = Chain(work, verbose, in_process)
    c.snake("plant random", "plant", "random", "--seed", str(seed), "-o", "truth.yaml", "--known-profile", "lab.yaml",
            *(["--friction"] if friction else []))
    rows: list[dict] = []
    # the uncalibrated robot: the paper's rigid plan through the plant; and the tracker's floor
    _plan0, rec0 = c.trial("uncal", [], "truth.yaml", 101, rate_ms)
    rows.append({"step": "uncalibrated (rigid profile)", "rmse_mm": c.rmse(rec0), "trial": "uncal", "recording": rec0})
    c.snake("simulate floor", "simulate", "uncal.plan.mcap", "-o", "floor.sim.mcap", "--rate-ms", str(rate_ms),
            "--record-ms", str(max(10, rate_ms)), "--extras-ms", "0")
    c.snake("measure floor", "measure", "simulate", "floor.sim.mcap", "-o", "floor.rec.mcap", "--seed", "101")
    floor = c.rmse("floor.rec.mcap")
    truth = truth_frame(work, "floor.rec.mcap", "truth-frame.yaml")
    floor_known = c.rmse("floor.rec.mcap", "truth-frame.yaml")
    # calibration
    c.snake("calibrate plan", "calibrate", "plan", "-p", "lab.yaml", "--poses", str(poses), "--hold", str(hold),
            "--seed", "0", "-o", "cal.mcap", *CAL_MOVES, "--approach-deg", str(approach_deg))
    c.snake("simulate cal", "simulate", "cal.mcap", "--plant", "truth.yaml", "-o", "cal.sim.mcap", "--rate-ms", str(rate_ms),
            "--record-ms", str(max(10, rate_ms)), "--extras-ms", "0")
    c.snake("measure cal", "measure", "simulate", "cal.sim.mcap", "-o", "cal.rec.mcap", "--seed", "7")
    fit = json.loads(c.snake("calibrate fit", "calibrate", "fit", "cal.rec.mcap", "--trial", "cal.mcap",
                             "-o", "calibrated.yaml", "--json"))
    _p, rec = c.trial("cal0", ["-p", "calibrated.yaml"], "truth.yaml", 102, rate_ms)
    rows.append({"step": "after calibrate", "rmse_mm": c.rmse(rec), "trial": "cal0", "recording": rec})
    for k in range(1, iterations + 1):
        _p, rec = c.trial(f"cal{k}", ["-p", "calibrated.yaml", "--correct", rec, "--gain", str(gain)], "truth.yaml",
                          102 + k, rate_ms)
        rows.append({"step": f"after --correct #{k}", "rmse_mm": c.rmse(rec), "trial": f"cal{k}", "recording": rec})
    for r in rows:  # the same recordings in the calibration's frame (the tracker did not move)
        r["calibrated_frame_rmse_mm"] = c.rmse(r["recording"], "calibrated.yaml")
    floor_cal = c.rmse("floor.rec.mcap", "calibrated.yaml")
    if repeatability:
        for r in (rows[0], rows[-1]):
            r["repeatability_mm"] = c.repeatability(r["trial"], 201)
    for r in rows:
        r["robot_frame_rmse_mm"] = c.robot_frame[r["trial"]]
    u, cal, last = (rows[i]["calibrated_frame_rmse_mm"] for i in (0, 1, -1))
    out = {
        "seed": seed, "friction": friction, "rate_ms": rate_ms, "poses": poses, "gain": gain, "approach_deg": approach_deg,
        "floor_mm": floor_known, "floor_registered_mm": floor, "floor_calibrated_frame_mm": floor_cal,
        "rows": rows,
        "calibration": {k: fit.get(k) for k in ("residual_rms_before_mm", "residual_rms_after_mm", "chi2_reduced",
                                                "condition_number") if k in fit},
        "calibration_frame_error": frame_error(work, "calibrated.yaml", truth),
        "targets": {
            "uncalibrated_several_mm": u >= 2.0,
            "calibrated_le_20_percent": cal <= 0.2 * u,
            "corrected_le_2x_floor": last <= 2.0 * floor_known,
            "registered_calibrated_le_20_percent": rows[1]["rmse_mm"] <= 0.2 * rows[0]["rmse_mm"],
            "registered_corrected_le_2x_floor": rows[-1]["rmse_mm"] <= 2.0 * floor,
        },
        "seconds": c.times,
    }
    if friction and repeatability:
        out["targets"]["corrected_le_repeatability"] = last <= rows[-1]["repeatability_mm"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--friction", action="store_true")
    ap.add_argument("--rate-ms", type=int, default=1)
    ap.add_argument("--poses", type=int, default=40)
    ap.add_argument("--hold", type=float, default=2.0)
    ap.add_argument("--gain", type=float, default=GAIN)
    ap.add_argument("--iterations", type=int, default=2)
    ap.add_argument("--approach-deg", type=float, default=0.0, help="calibrate plan --approach-deg (one-sided holds)")
    ap.add_argument("--keep", type=Path, help="work in this folder and keep it")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    kw = dict(friction=args.friction, rate_ms=args.rate_ms, poses=args.poses, hold=args.hold, gain=args.gain,
              iterations=args.iterations, verbose=args.verbose, approach_deg=args.approach_deg)
    if args.keep:
        args.keep.mkdir(parents=True, exist_ok=True)
        out = run_chain(args.seed, args.keep, **kw)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            out = run_chain(args.seed, Path(tmp), **kw)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"seed {out['seed']}, friction {out['friction']}, drive rate {out['rate_ms']} ms, {out['poses']} poses, gain {out['gain']}")
    print(f"tracker floor (the same plan, a perfect robot): {out['floor_mm']:.4f} mm through the tracker's true pose, "
          f"{out['floor_registered_mm']:.4f} mm registered, {out['floor_calibrated_frame_mm']:.4f} mm through the "
          f"calibration's frame")
    fe = out["calibration_frame_error"]
    print(f"the calibration's frame against the tracker's true pose: {fe['angle_mrad']:.3f} mrad, "
          f"{fe['at_square_centre_mm']:.4f} mm at the square's centre")
    for r in out["rows"]:
        rep = f"   repeatability {r['repeatability_mm']:.4f} mm" if "repeatability_mm" in r else ""
        print(f"{r['step']:<30} accuracy RMSE {r['rmse_mm']:.4f} mm registered, {r['calibrated_frame_rmse_mm']:.4f} mm "
              f"in the calibration's frame;  the plant in the robot frame {r['robot_frame_rmse_mm']:.4f} mm{rep}")
    print("targets:", ", ".join(f"{k} {'met' if v else 'MISSED'}" for k, v in out["targets"].items()))
    print("seconds:", ", ".join(f"{k} {v:.1f}" for k, v in out["seconds"].items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
