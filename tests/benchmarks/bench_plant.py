"""Speed benchmark of the physical plant (issue 11, "Speed"): a script, not a test.

    python tests/benchmarks/bench_plant.py              # 3 repeats
    python tests/benchmarks/bench_plant.py --repeats 5
    python tests/benchmarks/bench_plant.py --only commands   # or: kernels, inprocess

Prints medians (wall and process CPU):
  * **the whole commands** (the target): ``snake simulate TRIAL`` and ``snake simulate TRIAL
    --plant PLANT.yaml`` of the square (defaults, 1 ms drive samples; the plant ``plant random
    --seed 7``) as processes in turn (A B A B …, after one warm-up each, the bytecode cache on as
    in an installed package: ``bench_commands.CHILD_ENV``), CPU from the operating system's
    accounting of each child; the median of the pairwise ratios plant / rigid — target ≤ 3;
  * the compiled plant kernels (:mod:`snakecli.core.kernels.plant`): the CPU of a process that
    gets them compiled in a fresh numba cache and loaded from a warm one, against one that loads
    only the kernels every ``simulate`` loads anyway (the cable inverse, the tip);
  * in one process (the plant on the compiled kernels, and once on the numpy path):
  * the rigid simulate of the square at 1 ms (:func:`snakecli.core.simulation.simulate`, the
    baseline), and the plant on the same records (:func:`snakecli.core.plant_sim.simulate_plant`:
    playback, the equilibrium at every drive sample, tip) on a random plant (``plant random --seed
    7``: horizontal mount, elastic, gravity, offsets). ``simulate --plant`` does both (the report
    gives the tip's deviation from the rigid model), so the ratio is (rigid + plant) / rigid —
    target ≤ 3;
  * the compensated tensions and commands of the square's samples
    (:func:`snakecli.core.compensation.compensate`);
  * ``calibrate fit`` on 40 poses (hold averaging + the fit; recordings made from the plant's
    equilibrium and the simulated AT960) — target < 10 s.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SNAKE = [sys.executable, "-m", "snakecli.cli.app"]
#: the kernels every simulate loads, then the plant's (``process CPU`` of each, in a fresh or warm cache)
BASE_KERNELS = ("from snakecli.core import kernels\n"
                "for m, f in (('cable_inverse', 'invert'), ('tip', 'tip_motion')):\n"
                "    assert kernels.compiled(m, f) is not None, kernels.status()\n")
PLANT_KERNELS = ("from snakecli.core.plant_sim import KERNELS\n"
                 "for f in KERNELS:\n"
                 "    assert kernels.compiled('plant', f) is not None, kernels.status()\n")


def _time(fn, repeats: int) -> tuple[float, float, object]:
    wall, cpu, out = [], [], None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu), out


def _child_env() -> dict:
    sys.path.insert(0, str(ROOT / "tests" / "benchmarks"))
    from bench_commands import CHILD_ENV

    return {**CHILD_ENV, "PYTHONPATH": os.pathsep.join([str(ROOT), CHILD_ENV.get("PYTHONPATH", "")]).rstrip(os.pathsep)}


def _run(cmd: list[str], env: dict) -> tuple[float, float]:
    """Wall s and CPU s (user + system, ``os.wait4``) of one process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=ROOT, env=env)
    _pid, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: {p.stderr.read().decode().strip() if p.stderr else ''}")
    return wall, ru.ru_utime + ru.ru_stime


def commands(repeats: int) -> None:
    """``snake simulate`` rigid and with ``--plant``, whole processes in turn (module docstring)."""
    env = _child_env()
    med = statistics.median
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        trial, plant = d / "sq.mcap", d / "plant.yaml"
        _run(SNAKE + ["plan", str(ROOT / "paths" / "square.csv"), "-o", str(trial), "--json"], env)
        _run(SNAKE + ["plant", "random", "--seed", "7", "-o", str(plant)], env)
        rigid = SNAKE + ["simulate", str(trial), "-o", str(d / "r.sim.mcap"), "--json", "--force"]
        with_plant = SNAKE + ["simulate", str(trial), "--plant", str(plant), "-o", str(d / "p.sim.mcap"), "--json",
                              "--force"]
        _run(rigid, env)
        _run(with_plant, env)
        a, b = [], []
        for _ in range(repeats):
            a.append(_run(rigid, env))
            b.append(_run(with_plant, env))
    print(f"whole commands, {repeats} runs in turn (load {os.getloadavg()[0]:.1f}):")
    print(f"  snake simulate TRIAL                     wall {med([x[0] for x in a]):.2f} s, cpu {med([x[1] for x in a]):.2f} s")
    print(f"  snake simulate TRIAL --plant PLANT.yaml  wall {med([x[0] for x in b]):.2f} s, cpu {med([x[1] for x in b]):.2f} s")
    print(f"  --plant / rigid (median of the pairs): wall {med([y[0] / x[0] for x, y in zip(a, b)]):.2f}, "
          f"cpu {med([y[1] / x[1] for x, y in zip(a, b)]):.2f}   (target <= 3)", flush=True)


def _process_cpu(code: str, env: dict) -> float:
    out = subprocess.run([sys.executable, "-c", "import os\n" + code + "t = os.times(); print(t.user + t.system)"],
                         capture_output=True, text=True, env=env, cwd=ROOT, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def kernel_costs(repeats: int) -> None:
    """First-call compile and cached load of the plant kernels, whole processes (module docstring)."""
    med = statistics.median
    with tempfile.TemporaryDirectory() as cache:
        env = {**_child_env(), "NUMBA_CACHE_DIR": cache}
        _process_cpu(BASE_KERNELS, env)  # the simulate kernels compiled into this cache first
        base = [_process_cpu(BASE_KERNELS, env) for _ in range(repeats)]
        first = _process_cpu(BASE_KERNELS + PLANT_KERNELS, env)
        cached = [_process_cpu(BASE_KERNELS + PLANT_KERNELS, env) for _ in range(repeats)]
    b = med(base)
    print(f"plant kernels, process CPU: numba + the simulate kernels (cached) {b:.2f} s; + the plant kernels "
          f"compiled in a fresh cache {first:.2f} s (+{first - b:.2f} s, once per installation); + loaded from the "
          f"cache {med(cached):.2f} s (+{med(cached) - b:.2f} s)", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--only", default="commands,kernels,inprocess")
    args = ap.parse_args(argv)
    only = set(args.only.split(","))
    sys.path.insert(0, str(ROOT))
    if "commands" in only:
        commands(args.repeats)
    if "kernels" in only:
        kernel_costs(args.repeats)
    if "inprocess" not in only:
        return 0
    from dataclasses import replace

    from snakecli.core.calibration_fit import fit_plant, hold_means
    from snakecli.core.calibration_plan import calibration_plan, choose_poses
    from snakecli.core.compensation import compensate
    from snakecli.core.plant_random import random_plant
    from snakecli.core.plant_sim import cable_displacements, simulate_plant, summarize_plant
    from snakecli.core.simulator import simulate
    from snakecli.core.tracker_sim import simulate_tracker
    from snakecli.core.two_level import plan_two_level
    from snakecli.io.paths import read_path
    from snakecli.io.profile import load_profile
    from tests.plant_fixtures import hold_tip_path

    print(f"numpy {np.__version__}, {args.repeats} repeats, medians")
    robot = load_profile("snake24").robot
    spec, _ = read_path(ROOT / "paths" / "square.csv")
    plan = plan_two_level(robot, spec)
    drawn = random_plant(robot, 7)
    simulate(plan, robot)  # warm (imports)
    w_r, c_r, sim = _time(lambda: simulate(plan, robot), args.repeats)
    w_p, c_p, mo = _time(lambda: simulate_plant(plan, robot, drawn.truth), args.repeats)
    w_n, c_n, _mn = _time(lambda: simulate_plant(plan, robot, drawn.truth, compiled=False), 1)
    s = summarize_plant(mo, sim.tip)
    w_s, c_s, _ps = _time(lambda: simulate(plan, robot, plant=drawn.truth), args.repeats)
    print(f"square, {sim.t.size} drive samples x 36 cables")
    print(f"  rigid simulate          wall {w_r:.3f} s, cpu {c_r:.3f} s")
    print(f"  plant (equilibria)      wall {w_p:.3f} s, cpu {c_p:.3f} s   (coarse {s['coarse_samples']}, "
          f"chord evaluations {s['chord_evaluations']}, fallback {s['fallback_samples']})")
    print(f"  plant, numpy path (the kernels' oracle) wall {w_n:.3f} s, cpu {c_n:.3f} s (one run)")
    print(f"  simulate --plant / rigid = (rigid + plant) / rigid: wall {(w_r + w_p) / w_r:.2f}, "
          f"cpu {(c_r + c_p) / c_r:.2f}   (target <= 3)")
    print(f"  simulate(plant=...) (what `snake simulate --plant` runs) wall {w_s:.3f} s, cpu {c_s:.3f} s: "
          f"ratio to rigid wall {w_s / w_r:.2f}, cpu {c_s / c_r:.2f}   (target <= 3)")
    print(f"  tip deviation from rigid: max {s['tip_deviation_from_rigid_max_mm']:.3f} mm; tension "
          f"{s['min_tension_n']:.1f}..{s['peak_tension_n']:.1f} N, {s['slack_events']} slack events")
    w_c, c_c, comp = _time(lambda: compensate(robot, drawn.known, plan.joint_angle, plan.joint_velocity), args.repeats)
    print(f"compensate {plan.samples} samples    wall {w_c:.3f} s, cpu {c_c:.3f} s   ({comp.summary()['bounded_samples']} "
          f"with the tension floor active)")
    fast = replace(robot, limits=replace(robot.limits, v_max=50.0, a_max=25.0, j_max=50.0))
    ps = choose_poses(fast, drawn.known, 40, 1)
    cplan, holds = calibration_plan(fast, ps.poses, 2.0)
    t, tip = hold_tip_path(cplan, holds, fast, drawn.truth)
    rec = simulate_tracker(t, tip, seed=1)
    idx = np.searchsorted(cplan.t, [a + 1e-9 for a, _b in holds])
    delta = cable_displacements(cplan.motor_position[idx], robot.actuation)

    def fit():
        hm = hold_means(rec.t, rec.position, np.ones(rec.t.size, bool), holds)
        return fit_plant(robot, drawn.known, delta, [hm])

    w_f, c_f, res = _time(fit, args.repeats)
    print(f"calibrate fit, 40 poses   wall {w_f:.3f} s, cpu {c_f:.3f} s   (target < 10 s; {res.iterations} "
          f"evaluations, residual {np.sqrt(np.mean(res.residual_before ** 2)):.3f} -> "
          f"{np.sqrt(np.mean(res.residual_after ** 2)) * 1000:.1f} um)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
