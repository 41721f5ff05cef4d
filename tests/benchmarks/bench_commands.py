"""Whole commands against the reference run, in turn (README, "Speed"). A script, not a test.

    python tests/benchmarks/bench_commands.py [--runs 5] [--only plan10,simulate,...]

Each command runs as its own process alternately with ``tests/benchmarks/reference.py`` (A B A B …,
after one warm-up each); the operating system's accounting of each finished child gives its CPU
seconds and peak memory (``os.wait4``), a monotonic clock its wall time. Printed: the medians and
the median of the pairwise ratios A/B (pairs keep the ratio meaningful while a shared machine's
speed drifts). The cases and the targets of the README:

* ``plan10``: ``snake plan paths/square.csv --control-period 0.01`` (≤ 1.5 × the reference);
* ``simulate``: ``snake simulate`` of the square planned with the defaults (≤ 3 ×, ≤ 300 MiB);
* ``measure``: ``snake measure simulate`` of that simulation (≤ 1.5 ×);
* ``plan1``: ``snake plan … --control-period 0.001`` (peak ≤ 400 MiB), and in this process the
  time ``write_plan`` takes for that trial (the file written at ≥ 50 MB/s; its CPU counts the
  child process that encodes the cables and /tf);
* ``evaluate``: ``snake evaluate`` of 96 simulated recordings against one of 1 (≤ 40 ms per recording
  beyond the first).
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

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
SNAKE = [PY, "-m", "snakecli.cli.app"]
REFERENCE = [PY, str(ROOT / "tests" / "benchmarks" / "reference.py")]


#: The children's environment: Python's bytecode cache on, as in an installed package (pip writes
#: the .pyc files when it installs). A shell with PYTHONDONTWRITEBYTECODE set (this machine's is)
#: would otherwise compile every one of our modules from source in every run: 0.06-0.08 s a
#: command that no installed copy pays. The warm-up run of each command writes the cache.
CHILD_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def run_once(cmd: list[str]) -> tuple[float, float, float]:
    """Wall s, CPU s (user + system) and peak RSS MiB of one process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=ROOT, env=CHILD_ENV)
    _pid, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    err = p.stderr.read().decode() if p.stderr else ""
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}): {err.strip()}")
    return wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0


def in_turn(cmd: list[str], runs: int) -> dict[str, float]:
    run_once(cmd)
    run_once(REFERENCE)
    a, b = [], []
    for _ in range(runs):
        a.append(run_once(cmd))
        b.append(run_once(REFERENCE))
    med = lambda xs: statistics.median(xs)  # noqa: E731
    return {"wall": med([x[0] for x in a]), "cpu": med([x[1] for x in a]), "peak": med([x[2] for x in a]),
            "ref_wall": med([y[0] for y in b]), "ref_cpu": med([y[1] for y in b]),
            "ratio_wall": med([x[0] / y[0] for x, y in zip(a, b)]), "ratio_cpu": med([x[1] / y[1] for x, y in zip(a, b)])}


def show(name: str, target: str, r: dict[str, float]) -> None:
    print(f"{name:9s} wall {r['wall']:6.2f} s  cpu {r['cpu']:6.2f} s  peak {r['peak']:6.0f} MiB | reference wall "
          f"{r['ref_wall']:.2f} s cpu {r['ref_cpu']:.2f} s | ratio wall {r['ratio_wall']:.2f}, cpu {r['ratio_cpu']:.2f}"
          f"  (target {target})", flush=True)


def recordings(d: Path, sim: Path, count: int) -> list[Path]:
    """``count`` simulated AT960 recordings of one simulation (in this process: quick)."""
    import numpy as np

    from snakecli.core.tracker_sim import RobotErrorModel, simulate_tracker
    from snakecli.io.measurement import load_tip_source, write_measurement

    t, p, _kind = load_tip_source(sim)
    out = []
    for k in range(count):
        s = simulate_tracker(t, p, seed=k, frame_seed=0, errors=RobotErrorModel(scatter_mm=0.9, bias_mm=2.5))
        meta = {"source_file": str(sim), "format": "simulated-at960", "units": "mm", "time_offset_s": "0.0",
                "rate_hz": "15.0", "points": str(s.t.size), "dropped": "0", "time_alignment": "truth"}
        f = d / f"rec_{k:03d}.mcap"
        write_measurement(f, s.t, s.position, ["ok"] * s.t.size, [f"{c:.6f}" for c in s.clock], meta)
        out.append(f)
    _ = np
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--only", default="plan10,simulate,measure,plan1,evaluate")
    args = ap.parse_args(argv)
    only = set(args.only.split(","))
    sys.path.insert(0, str(ROOT))
    from snakecli.core import kernels

    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; kernels {kernels.status()}")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        square = str(ROOT / "paths" / "square.csv")
        if "plan10" in only:
            show("plan10", "<= 1.5", in_turn(SNAKE + ["plan", square, "-o", str(d / "p10.mcap"), "--control-period", "0.01",
                                                     "--json"], args.runs))
        trial, sim = d / "sq.mcap", d / "sq.sim.mcap"
        if only & {"simulate", "measure", "evaluate"}:
            run_once(SNAKE + ["plan", square, "-o", str(trial), "--json"])
            run_once(SNAKE + ["simulate", str(trial), "-o", str(sim), "--json"])
        if "simulate" in only:
            show("simulate", "<= 3, <= 300 MiB", in_turn(SNAKE + ["simulate", str(trial), "-o", str(d / "s2.sim.mcap"),
                                                                 "--json"], args.runs))
            print(f"{'':9s} simulation file {sim.stat().st_size / 1e6:.1f} MB (records every 10 ms)")
        if "measure" in only:
            show("measure", "<= 1.5", in_turn(SNAKE + ["measure", "simulate", str(sim), "-o", str(d / "rec.mcap"),
                                                      "--seed", "1", "--force"], args.runs))
        if "plan1" in only:
            r = in_turn(SNAKE + ["plan", square, "-o", str(d / "p1.mcap"), "--control-period", "0.001", "--json"],
                        max(1, args.runs // 2))
            show("plan1", "peak <= 400 MiB", r)
            write_speed(d, square)
        if "evaluate" in only:
            recs = recordings(d, sim, 96)
            one = in_turn(SNAKE + ["evaluate", str(recs[0]), "--trial", str(trial), "--json"], args.runs)
            many = in_turn(SNAKE + ["evaluate", *map(str, recs), "--trial", str(trial), "--json"], args.runs)
            show("eval 1", "-", one)
            show("eval 96", "-", many)
            print(f"{'':9s} per recording beyond the first: wall {(many['wall'] - one['wall']) / 95 * 1000:.1f} ms, "
                  f"cpu {(many['cpu'] - one['cpu']) / 95 * 1000:.1f} ms  (target <= 40 ms)")
    return 0


def write_speed(d: Path, square: str) -> None:
    """``write_plan`` of the T = 1 ms square in this process: MB/s of the file (median of 3)."""
    from snakecli.core.two_level import plan_two_level
    from snakecli.io.paths import read_path
    from snakecli.io.profile import load_profile, with_limits
    from snakecli.io.trial import write_plan

    prof = with_limits(load_profile("snake24"), control_period=0.001)
    spec, text = read_path(square)
    plan = plan_two_level(prof.robot, spec)
    times, cpus = [], []

    def cpu() -> float:  # this process and its finished children (write_plan's child process: snakecli.io.mcapfork)
        t = os.times()
        return t.user + t.system + t.children_user + t.children_system

    for _ in range(3):
        t0, c0 = time.perf_counter(), cpu()
        write_plan(plan, prof, text, square, d / "w1.mcap")
        times.append(time.perf_counter() - t0)
        cpus.append(cpu() - c0)
    size = (d / "w1.mcap").stat().st_size / 1e6
    w, c = statistics.median(times), statistics.median(cpus)
    print(f"{'':9s} write_plan at T = 1 ms: {plan.samples} samples, {size:.1f} MB in {w:.2f} s wall ({size / w:.0f} MB/s), "
          f"{c:.2f} s cpu ({size / c:.0f} MB/s of CPU)  (target >= 50 MB/s)")


if __name__ == "__main__":
    raise SystemExit(main())
